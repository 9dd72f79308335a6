"""Layout ``"lattice"``: the explicit input law as a max-min of its distinct affine pieces.

A continuous piecewise-affine function with pieces ``l_1 .. l_M`` on regions ``P_i`` (``f =
l_{law(i)}`` on ``P_i``) is represented as (the lattice PWA representation: Tarela and Martínez
1999, "Region configurations for realizability of lattice piecewise-linear models", Math.
Comput. Modelling 30:17-27; for explicit MPC Wen, Ma and Ydstie 2009, "Analytical expression of
explicit MPC solution via lattice piecewise-affine function", Automatica 45:910-917, and Bayat,
Johansen and Jokic 2011, IEEE TCST 20:632-640)::

    f(x) = max_i  min_{j in I_i} l_j(x),    I_i = { j : l_j >= l_{law(i)} on P_i }.

The representation theorem is stated for regions in which the order of all pieces is fixed;
critical regions need not be such regions, so nothing is assumed here and both inequalities
are *certified* on every region (:func:`_certify`):

* ``lattice >= f - tol`` by construction: an affine function is >= 0 on a polytope iff it is at
  its vertices, so ``I_i`` is decided exactly from the region's vertices, with a tolerance
  (``CODEGEN_LATTICE_TOL`` times the size of the terms) that only ever *adds* pieces, each
  below ``l_{law(i)}`` by at most the tolerance on P_i;
* ``lattice <= f + tol``: every term's minimum must be below region i's law on P_i. A term
  holding a law below it at every vertex is (affine); every other (term, region) pair gets
  one LP (max over P_i of the term's min minus l_i). Its largest value is recorded
  (``certified_excess``); above the tolerance the export fails with :class:`CodegenError`
  naming the stage, term, region and excess (measured: the two-mass law at horizon 4 is not
  representable by these terms, 0.56 above a region's law inside it; case-1.1 tracking and
  two-mass N = 3 need no LP at all).

Terms whose set contains another's are dropped (their minimum is never larger; the region that
gave the superset keeps its lower bound through the subset), and equal sets are stored once:
on the case-1.1 tracking law (1,450 regions, 435 distinct laws) 197 terms remain, 2.5 KB of
bit sets. Only one input (``nu = 1``): the max-min of a vector law would need one lattice per
component.

The firmware (``tmpc_locate`` of layout "lattice", :mod:`tubempc.codegen._c_lattice`) checks
the stage's convex domain (as layout "domain" does), computes the stage's distinct laws once,
then the max of the terms' minima over their bit sets, leaving a term as soon as its running
minimum cannot beat the best so far; it returns the law attaining the max, which ``tmpc_law``
evaluates with the same arithmetic. There is no tree: flash holds the laws, one bit per (term,
law) pair and the domain's facets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubempc.errors import CodegenError
from tubempc.tolerances import CODEGEN_LATTICE_TOL

__all__ = ["LatticeTables", "lattice_tables", "lattice_value"]


@dataclass(frozen=True)
class LatticeTables:
    """Per stage ``s``: the global law indices ``law[law_start[s]:law_start[s + 1]]`` (local
    law ``j`` of the stage is ``law[law_start[s] + j]``) and the terms
    ``term_start[s] .. term_start[s + 1] - 1``, term ``t`` being the bit set
    ``bits[bits_start[s] + (t - term_start[s]) * w_s : ... + w_s]`` (bit ``j``: byte ``j >> 3``,
    bit ``j & 7``) with ``w_s = ceil(n_laws_s / 8)`` bytes."""

    law_start: np.ndarray
    law: np.ndarray
    term_start: np.ndarray
    bits_start: np.ndarray
    bits: np.ndarray  # uint8
    #: the largest excess of a term over a region's law found by the certificate LPs,
    #: relative to the terms' size (<= CODEGEN_LATTICE_TOL; -inf: no LP was needed)
    certified_excess: float = -np.inf
    #: certificate LPs solved (the other (region, term) pairs were decided at the vertices)
    n_lp: int = 0

    @property
    def max_laws(self) -> int:
        """The most distinct laws of a stage (the firmware's work array)."""
        return int(np.max(np.diff(self.law_start), initial=1))

    def terms(self, s: int) -> list[np.ndarray]:
        """The local law indices of every term of stage ``s`` (decoded bit sets)."""
        nl = int(self.law_start[s + 1] - self.law_start[s])
        w = (nl + 7) // 8
        out = []
        for k in range(int(self.term_start[s + 1] - self.term_start[s])):
            b = self.bits[self.bits_start[s] + k * w: self.bits_start[s] + (k + 1) * w]
            out.append(np.flatnonzero(np.unpackbits(b, bitorder="little")[:nl]))
        return out


def lattice_value(values: np.ndarray, terms: list[np.ndarray]) -> np.ndarray:
    """max over terms of the min over its laws of ``values (points, laws)``, per point."""
    return np.max(np.stack([values[:, t].min(axis=1) for t in terms], axis=1), axis=1)


def _scale(V: np.ndarray, F: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Size of the terms of every law at every vertex, sum_k |F_jk v_k| + |f_j| (vertices,
    laws): the laws of thin regions have gains ~1e4, so their values at a vertex cancel from
    terms that large and are only known relative to them."""
    return np.abs(V) @ np.abs(F).T + np.abs(f)


def _stage_terms(V: list[np.ndarray], own: np.ndarray, F: np.ndarray, f: np.ndarray
                 ) -> list[np.ndarray]:
    """Irredundant terms (local law indices) of one stage: the sets I_i, decided at the
    vertices with the tolerance (which only adds laws), equal sets once, supersets dropped.

    Ordered by the size of the regions each term serves (the sum of their vertex boxes'
    volumes, largest first): the firmware leaves a term once its running minimum is not above
    the best so far, so the term that wins at most points should come first."""
    region_sets: list[frozenset[int]] = []
    for Vr, j in zip(V, own, strict=True):
        Lv = Vr @ F.T + f  # (vertices, laws)
        T = _scale(Vr, F, f)
        tol = CODEGEN_LATTICE_TOL * np.maximum(1.0, np.maximum(T, T[:, [j]]))
        region_sets.append(
            frozenset(np.flatnonzero(np.all(Lv - Lv[:, [j]] >= -tol, axis=0)).tolist()))
    keep: list[frozenset[int]] = []
    for S in sorted(set(region_sets), key=lambda s: (len(s), sorted(s))):
        if not any(K <= S for K in keep):
            keep.append(S)
    weight = np.zeros(len(keep))
    for Vr, S in zip(V, region_sets, strict=True):
        k = next(i for i, K in enumerate(keep) if K <= S)  # the term that gives l_i on P_i
        weight[k] += float(np.prod(np.ptp(Vr, axis=0)))
    order = sorted(range(len(keep)), key=lambda i: (-weight[i], len(keep[i]), sorted(keep[i])))
    return [np.array(sorted(keep[i]), dtype=np.int64) for i in order]


def _certify(V: list[np.ndarray], H: list[np.ndarray], h: list[np.ndarray], own: np.ndarray,
             F: np.ndarray, f: np.ndarray, terms: list[np.ndarray], stage: int
             ) -> tuple[float, int]:
    """Certify ``lattice <= f`` on every region: every term's minimum is below the region's law
    on the region, ``max_{x in P_i} min_{j in S_k} (l_j - l_i)(x) <= tol``. A term with one law
    below ``l_i`` at every vertex of P_i is below it on P_i (affine); the others get one LP
    each (HiGHS, in (x, s): max s, s <= (l_j - l_i)(x), H_i x <= h_i). ``lattice >= f - tol``
    holds by construction (region i's own set, or a subset of it, is a term). Returns (the
    largest excess over the law found, relative to the tolerance's scale, and the LPs solved).

    Raises
    ------
    CodegenError
        A term exceeds a region's law by more than the tolerance (the law is not continuous
        across its regions, so the lattice does not represent it).
    """
    from scipy.optimize import linprog

    from tubempc.tolerances import LP_FEAS_TOL

    member = np.zeros((len(terms), F.shape[0]), dtype=bool)
    for k, t in enumerate(terms):
        member[k, t] = True
    worst, n_lp = -np.inf, 0
    for r, (Vr, j) in enumerate(zip(V, own, strict=True)):
        Lv = Vr @ F.T + f
        T = _scale(Vr, F, f)
        scale = max(1.0, float(np.max(T)))
        tol = CODEGEN_LATTICE_TOL * scale
        below = np.all(Lv - Lv[:, [j]] <= tol, axis=0)  # (laws,) l_m <= l_i on P_i
        for k in np.flatnonzero(~np.any(member & below, axis=1)):
            D, d = F[terms[k]] - F[j], f[terms[k]] - f[j]
            nth = F.shape[1]
            A_ub = np.block([[-D, np.ones((D.shape[0], 1))],
                             [H[r], np.zeros((H[r].shape[0], 1))]])
            res = linprog(np.r_[np.zeros(nth), -1.0], A_ub=A_ub, b_ub=np.r_[d, h[r]],
                          bounds=[(None, None)] * (nth + 1), method="highs",
                          options={"primal_feasibility_tolerance": LP_FEAS_TOL,
                                   "dual_feasibility_tolerance": LP_FEAS_TOL})
            n_lp += 1
            if res.status != 0:
                raise CodegenError(f"layout 'lattice', stage {stage + 1}: the certificate LP "
                                   f"of region {r} and term {k} failed ({res.message})")
            excess = -float(res.fun)
            worst = max(worst, excess / scale)
            if excess > tol:
                raise CodegenError(
                    f"layout 'lattice', stage {stage + 1}: term {k} of the max-min exceeds "
                    f"region {r}'s law by {excess:.3g} (> {tol:.3g}) inside the region: the "
                    "law is not continuous across its regions (or not representable this "
                    "way); use layout 'domain' or 'regions'")
    return worst, n_lp


def lattice_tables(law_F: np.ndarray, law_f: np.ndarray, region_law: np.ndarray,
                   regions_per_stage: tuple[int, ...], vertices: list[np.ndarray],
                   region_H: list[np.ndarray], region_h: list[np.ndarray]) -> LatticeTables:
    """The certified lattice of every stage from the distinct laws (``law_F (laws, 1, np)``,
    ``law_f (laws, 1)``), each region's law index, vertices and H-representation (global
    region order).

    Raises
    ------
    CodegenError
        More than one input, or a stage law that the lattice does not represent (not
        continuous): see :func:`_certify`.
    """
    if law_F.ndim != 3 or law_F.shape[1] != 1:
        raise CodegenError(f"layout 'lattice' needs a single input (nu = 1); the laws have "
                           f"shape {law_F.shape} (laws, nu, np): use layout 'domain'")
    reg0 = np.concatenate([[0], np.cumsum(regions_per_stage)]).astype(np.int64)
    law_start, laws, term_start, bits_start, bits = [0], [], [0], [0], []
    worst, n_lp = -np.inf, 0
    for s in range(len(regions_per_stage)):
        regs = np.arange(reg0[s], reg0[s + 1])
        stage_laws = np.unique(region_law[regs])
        local = np.searchsorted(stage_laws, region_law[regs])
        V = [np.asarray(vertices[r], float) for r in regs]
        F, f = law_F[stage_laws, 0], law_f[stage_laws, 0]
        terms = _stage_terms(V, local, F, f)
        w, k = _certify(V, [region_H[r] for r in regs], [region_h[r] for r in regs], local,
                        F, f, terms, s)
        worst, n_lp = max(worst, w), n_lp + k
        nl = stage_laws.size
        for t in terms:
            row = np.zeros(8 * ((nl + 7) // 8), dtype=np.uint8)
            row[t] = 1
            bits.append(np.packbits(row, bitorder="little"))
        laws.extend(int(g) for g in stage_laws)
        law_start.append(len(laws))
        term_start.append(term_start[-1] + len(terms))
        bits_start.append(bits_start[-1] + len(terms) * ((nl + 7) // 8))
    return LatticeTables(np.array(law_start, np.int64), np.array(laws, np.int64),
                         np.array(term_start, np.int64), np.array(bits_start, np.int64),
                         np.concatenate(bits) if bits else np.zeros(0, np.uint8),
                         float(worst), int(n_lp))
