"""Estimation-error tubes of the scheduled family: the stationary multi-vertex RPI set and the
transient tubes that grow from X0_err to it (docs/theory.md, "Scheduled tubes").

The error obeys xt+ = sum_j lam_j [(A_j - L_j C_j) xt - L_j v] + w (affine in lam when C is
common or L is, see :func:`tubempc.scheduled.design`), so a set S' contains every successor of
S iff it contains the vertex images (A_j - L_j C_j) S ⊕ W ⊕ (-L_j V) for all j.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tubempc.sets import Polytope, inclusion_margin, rpi_outer_multi
from tubempc.tolerances import CERTIFICATE_MARGIN, SET_INFLATION

__all__ = ["stationary_tube", "transient_tubes", "innovation_terms", "inflated"]


def _closed_loops(system: Any, L: Sequence[np.ndarray]) -> list[np.ndarray]:
    return [np.asarray(A, dtype=float) - Lj @ np.asarray(C, dtype=float)
            for A, C, Lj in zip(system.A, system.C, L, strict=True)]


def stationary_tube(system: Any, L: Sequence[np.ndarray],
                    padding: Polytope | None = None, method: str = "auto") -> Polytope:
    """St: (A_j - L_j C_j) St ⊕ W ⊕ (-L_j V) ⊆ St for every j, certified by
    :func:`tubempc.sets.rpi_outer_multi` (Raković et al. 2005, extended to vertex matrices).

    With ``padding`` P (containing 0) the set is computed for the disturbance W ⊕ P: it is
    then RPI for W too, with every margin larger by the support of P, and contains P. The
    synthesis uses P = X0_err when the noise is so small that the plain set cannot be certified
    with the absolute CERTIFICATE_MARGIN (or is smaller than X0_err). ``method`` is that of
    :func:`tubempc.sets.rpi_outer_multi`."""
    extra = [] if padding is None else [padding]
    return rpi_outer_multi(_closed_loops(system, L),
                           [[system.W, *extra, (-Lj, system.V)] for Lj in L],
                           method=method).set


def inflated(P: Polytope) -> Polytope:
    """P scaled about the origin (an interior point) by 1 + delta with
    delta = max(SET_INFLATION, 2 CERTIFICATE_MARGIN / min_row h_P): the inclusion that defined
    P then holds with margin >= 2 CERTIFICATE_MARGIN on every row (docs/theory.md)."""
    _, b = P.normalised
    delta = max(SET_INFLATION, 2.0 * CERTIFICATE_MARGIN / float(np.min(b)))
    return (1.0 + delta) * P


def transient_tubes(system: Any, L: Sequence[np.ndarray], initial_error: Polytope,
                    stationary: Polytope, count: int) -> list[Polytope]:
    """St_1..St_count: St_1 = X0_err inflated; St_{i+1} = H, the convex hull of the vertex
    images of St_i inflated (exact vertex operations), unless H does not fit in the stationary
    St while the images do (with margin 2 CERTIFICATE_MARGIN): then St itself. So the tubes
    grow into St from a small X0_err and shrink towards it from a large one; the hand-over to
    St after the last one is the certificate's E1."""
    out: list[Polytope] = []
    if count <= 0:
        return out
    S = inflated(initial_error)
    loops = _closed_loops(system, L)
    for _ in range(int(count)):
        out.append(S)
        if S is stationary:
            continue
        terms = [[(M, S), system.W, (-Lj, system.V)] for M, Lj in zip(loops, L, strict=True)]
        images = [M @ S + system.W + (-Lj) @ system.V for M, Lj in zip(loops, L, strict=True)]
        H = inflated(Polytope.from_vertices(np.vstack([P.vertices for P in images])))
        fits = min(inclusion_margin(stationary, t) for t in terms) >= 2 * CERTIFICATE_MARGIN
        S = stationary if (fits and inclusion_margin(stationary, [H]) < 0) else H
    return out


def innovation_terms(system: Any, L: Sequence[np.ndarray], S: Polytope
                     ) -> list[list[tuple[np.ndarray, Polytope]]]:
    """The terms of L_j N, N = conv_k(C_k S) ⊕ V the innovation set, for each vertex j."""
    Cs: list[np.ndarray] = []
    for c in system.C:
        c = np.asarray(c, dtype=float)
        if not any(np.array_equal(c, d) for d in Cs):
            Cs.append(c)
    if len(Cs) == 1:
        return [[(Lj @ Cs[0], S), (Lj, system.V)] for Lj in L]
    hull = Polytope.from_vertices(np.vstack([(c @ S.vertices.T).T for c in Cs]))
    return [[(Lj, hull), (Lj, system.V)] for Lj in L]
