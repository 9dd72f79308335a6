"""Synthesis of the observer gains and the transient length of the scheduled family.

:meth:`tubempc.scheduled.ScheduledTubeMPC.design` with ``observer_gains=None`` (or
``transient=None``) lands here. The conditions of docs/theory.md ("Scheduled tubes") are kept
as they are: this module only chooses the free parameters, and every choice is certified by
the same :func:`tubempc.scheduled.certificate.certify_scheduled` as a hand-given one, so a
candidate can be as heuristic as it likes without weakening the guarantee.

Candidates (per-vertex gains L_j only where C is the same at every vertex):

* **invariant-ellipsoid LMI** (``lmi-vertex``, ``lmi-common``): P, G_j = P L_j such that the
  ellipsoid E = {e : e' P e <= 1} is robust positively invariant for
  e+ = (A_j - L_j C) e + w - L_j v at every vertex, with w, v in ellipsoids containing the
  boxes of W and V (S-procedure with a contraction a; Boyd, El Ghaoui, Feron, Balakrishnan,
  *Linear Matrix Inequalities in System and Control Theory*, SIAM 1994, sec. 6.1.3 and
  ch. 5; the common Lyapunov matrix of the report's eq. 3.4), minimising the sum over the
  coordinates of (support of E / half-width of X)^2: the tightening X ⊖ St in proportion to
  X. One LMI per a in ``_CONTRACTIONS``; ``lmi-common`` forces G_j = G (one gain L);
* **Kalman** (``kalman``): the steady-state gain of the nominal model
  (:func:`tubempc.synthesis.kalman_observer_gain`), and ``kalman-vertex``: each vertex's own;
* **open loop** (``zero``): L_j = 0 (the estimate runs open loop; sound when every A_j
  contracts, refused by the certificate's F0 when D_N then misses the origin).

Each candidate is also tried with its gains halved, ``beta L``, beta = 1, 1/2, 1/4, ...: a small
gain feeds less of the innovation L_j (C St ⊕ V) into the sets (condition S1) at the price of a
larger St; the halving stops when the merit grows by less than ``_TRANSIENT_GAIN``, after a
gain whose error dynamics do not contract (E2), or after ``_HALVINGS`` steps.

The stationary tube St of a candidate is the multi-vertex RPI set of
:func:`tubempc.scheduled.estimation.stationary_tube`. Where no transient length hands over to
it (St smaller than X0_err), it is scaled to contain X0_err (c St is RPI for c >= 1 since 0
lies in the disturbance set); where it cannot be certified with the absolute
CERTIFICATE_MARGIN (tiny noise), it is computed for W ⊕ X0_err (RPI for W too, with larger
margins). Both are sound for the same reason as everything here: the certificate re-checks
E0-E2 on the final tubes.

For fixed gains the transient length M is chosen among ``_TRANSIENTS`` (those whose hand-over
to St holds, E0 / E1): the smallest M after which the next one grows D_1 by less than
``_TRANSIENT_GAIN`` (each stage costs one explicit law). The merit, lexicographic: with
``starts`` the smallest start margin while it is negative, then the volume of D_1. The sets are
computed for every candidate (cheap); the explicit laws and the certificate only for the best,
then the next best if a law-stage condition fails. No randomness is used.

When no candidate certifies, :class:`~tubempc.errors.InfeasibleDesignError` names the
condition (stage, vertex, margin) of the candidate that got furthest and ``feasible_scale``: the
largest factor on W and V for which this synthesis certifies (bisection on log c, re-running
the synthesis until its first certified candidate).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
from scipy.linalg import solve_discrete_are

from tubempc._validation import as_matrix, as_vector
from tubempc.errors import InfeasibleDesignError, NotConvergedError, SolverError
from tubempc.scheduled.design import (
    ScheduledDesign,
    ScheduledSets,
    design_from_sets,
    scheduled_sets,
)
from tubempc.scheduled.estimation import inflated, stationary_tube, transient_tubes
from tubempc.sets import Polytope, inclusion_margin
from tubempc.synthesis import kalman_observer_gain
from tubempc.tolerances import CERTIFICATE_MARGIN, LMI_STRICTNESS
from tubempc.tubes.noise_scale import NOISE_MIN, largest_noise_scale, noise_scaled

__all__ = ["search_scheduled", "gain_candidates", "invariant_ellipsoid_gains"]

#: S-procedure contractions a of the invariant-ellipsoid LMI (e'Pe <= 1 maps into
#: (1 - a) e'Pe + (noise terms) <= 1); small a: slow, gentle observers; large a: fast ones.
_CONTRACTIONS = (0.1, 0.5)
#: halvings of every candidate gain (beta = 1, 1/2, ..., 2^-_HALVINGS).
_HALVINGS = 5
#: iterations of the maximal RCI set of one candidate (where it converges it takes 3-15 on
#: the 2-state library systems, 57 for the Kalman gain of the 3-state one; a slower one
#: counts as a failure of the candidate, "RCI").
_RCI_MAX_ITER = 100
#: halvings in the diagnosis (it asks only whether some candidate certifies).
_DIAGNOSIS_HALVINGS = 2
#: transient lengths M tried (for fixed gains), in increasing order.
_TRANSIENTS = (0, 1, 2, 4, 8, 12)
#: relative growth of vol(D_1) that justifies the next transient length (one law more), or
#: the next halving of a gain.
_TRANSIENT_GAIN = 0.01
#: the transient length the gain candidates are compared at (the smallest valid one >= it).
_SCREEN_TRANSIENT = 4
#: candidates whose transient length is chosen before the best of them gets its laws.
_FINALISTS = 3
#: offset that ranks every candidate whose starts are feasible above every one whose are not.
_LEX = 1e6
#: how far along the design a failure got (the diagnosis reports the furthest).
_DEPTH = {"E2": 0, "LMI": 0, "E0": 1, "E1": 1, "T1-X": 2, "RCI": 3, "F0": 4, "S1": 5}
_LAW_DEPTH = 6


def _half_widths(P: Polytope, k: int) -> np.ndarray:
    E = np.eye(k)
    return np.maximum(0.5 * (P.support(E) + P.support(-E)), 1e-9)


def invariant_ellipsoid_gains(system: Any, X: Polytope, contraction: float,
                              common: bool) -> np.ndarray:
    """L_j (J, n, p) from the invariant-ellipsoid LMI of the module notes.

    With G_j = P L_j, S_w = I / (n h_w^2) and S_v = I / (p h_v^2) (ellipsoids containing the
    boxes of W and V, half-widths h), the S-procedure condition for every vertex j is

        [[(1-a) P, 0, 0, (P A_j - G_j C_j)'], [0, b_j S_w, 0, P], [0, 0, c_j S_v, -G_j'],
         [P A_j - G_j C_j, P, -G_j, P]] >= 0,   b_j + c_j <= a,

    so E = {e : e' P e <= 1} is robust positively invariant for every lam (the matrix is affine
    in the vertex data). Objective: sum_i e_i' P^-1 e_i / h_X,i^2 (Schur complements).

    Raises
    ------
    InfeasibleDesignError
        ``condition="LMI"`` when the solver finds no solution.
    """
    A = [np.asarray(a, dtype=float) for a in system.A]
    C = [np.asarray(c, dtype=float) for c in system.C]
    n, p, J = system.nx, system.ny, len(A)
    Sw = np.diag(1.0 / (n * _half_widths(system.W, n) ** 2))
    Sv = np.diag(1.0 / (p * _half_widths(system.V, p) ** 2))
    hx = _half_widths(X, n)
    P = cp.Variable((n, n), symmetric=True)
    G = [cp.Variable((n, p))] * J if common else [cp.Variable((n, p)) for _ in range(J)]
    b, c = cp.Variable(J, nonneg=True), cp.Variable(J, nonneg=True)
    t = cp.Variable(n)
    a = float(contraction)
    Znn, Znp = np.zeros((n, n)), np.zeros((n, p))
    cons = []
    for j in range(J):
        M = P @ A[j] - G[j] @ C[j]
        blk = cp.bmat([[(1 - a) * P, Znn, Znp, M.T],
                       [Znn, b[j] * Sw, Znp, P],
                       [Znp.T, Znp.T, c[j] * Sv, -G[j].T],
                       [M, P, -G[j], P]])
        cons += [0.5 * (blk + blk.T) >> LMI_STRICTNESS * np.eye(3 * n + p), b[j] + c[j] <= a]
    for i in range(n):
        e = np.zeros((n, 1))
        e[i, 0] = 1.0 / hx[i]
        cons.append(cp.bmat([[cp.reshape(t[i], (1, 1), order="C"), e.T], [e, P]]) >> 0)
    prob = cp.Problem(cp.Minimize(cp.sum(t)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise InfeasibleDesignError(f"invariant-ellipsoid LMI (a = {a}): solver failed "
                                    f"({exc})", condition="LMI") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or P.value is None:
        raise InfeasibleDesignError(f"invariant-ellipsoid LMI (a = {a}) infeasible (status "
                                    f"{prob.status!r})", condition="LMI")
    Pv = 0.5 * (P.value + P.value.T)
    return np.array([np.linalg.solve(Pv, Gj.value) for Gj in G])


def _kalman(A: np.ndarray, C: np.ndarray, system: Any) -> np.ndarray:
    n, p = A.shape[0], C.shape[0]
    Wc = np.diag(_half_widths(system.W, n) ** 2 / 3.0)
    Vc = np.diag(_half_widths(system.V, p) ** 2 / 3.0)
    S = solve_discrete_are(A.T, C.T, Wc, Vc)
    return A @ S @ C.T @ np.linalg.inv(C @ S @ C.T + Vc)


def gain_candidates(system: Any, X: Polytope) -> list[tuple[str, np.ndarray]]:
    """(label, L (J, n, p)) of the module notes, in the order they are tried; candidates whose
    LMI or Riccati equation has no solution are left out."""
    J, n, p = system.n_vertices, system.nx, system.ny
    C = [np.asarray(c, dtype=float) for c in system.C]
    per_vertex = all(np.array_equal(c, C[0]) for c in C[1:])
    out: list[tuple[str, np.ndarray]] = []
    for a in _CONTRACTIONS:
        # per-vertex gains contain the common ones (G_j = G): the common LMI only without them
        for common in ((False,) if per_vertex else (True,)):
            try:
                out.append((f"lmi-{'common' if common else 'vertex'} a={a}",
                            invariant_ellipsoid_gains(system, X, a, common)))
            except InfeasibleDesignError:
                continue
    try:
        out.append(("kalman", np.broadcast_to(kalman_observer_gain(system), (J, n, p)).copy()))
    except (np.linalg.LinAlgError, ValueError):
        pass
    if per_vertex and J > 1:
        try:
            out.append(("kalman-vertex", np.array([_kalman(np.asarray(A, dtype=float), C[0],
                                                           system) for A in system.A])))
        except (np.linalg.LinAlgError, ValueError):
            pass
    out.append(("zero", np.zeros((J, n, p))))
    return out


@dataclass
class _Scored:
    """One gain candidate after the set computations: its merit and sets, or its failure."""

    label: str
    L: np.ndarray
    merit: float = -math.inf
    built: ScheduledSets | None = None
    volume: float = 0.0
    start_margin: float | None = None
    failure: InfeasibleDesignError | None = None
    depth: int = -1
    St: Polytope | None = None
    tubes: list[Polytope] = field(default_factory=list)
    rci: Any = None
    valid: list[int] = field(default_factory=list)
    refined: bool = False


def _fail(s: _Scored, exc: Exception, condition: str | None = None) -> _Scored:
    if isinstance(exc, InfeasibleDesignError):
        err = exc
    else:  # the multi-vertex RPI iteration did not converge, or a solver failed
        err = InfeasibleDesignError(f"the stationary tube St: {exc}", condition="E2")
    if condition is not None:
        err.condition = condition
    s.failure, s.depth = err, _DEPTH.get(err.condition or "", _LAW_DEPTH)
    return s


class _Scorer:
    """Computes the sets of a gain candidate and its merit (module notes)."""

    def __init__(self, system, X0, X, terminal_region, horizon, transient, starts):
        self.s, self.X0, self.X = system, X0, X
        self.terminal_region, self.horizon = terminal_region, horizon
        self.transient, self.starts = transient, starts

    def _handover(self, L: np.ndarray, St: Polytope, S: Polytope) -> float:
        """Margin of (A_j - L_j C_j) S ⊕ W ⊕ (-L_j V) ⊆ St, worst vertex (E1 at hand-over)."""
        s, n = self.s, self.s.nx
        return min(inclusion_margin(St, [(np.asarray(A, dtype=float) - Lj @ np.asarray(C),
                                          S), (np.eye(n), s.W), (-Lj, s.V)])
                   for A, C, Lj in zip(s.A, s.C, L, strict=True))

    def _merit(self, D1: Polytope) -> tuple[float, float, float | None]:
        vol = float(D1.volume)
        if self.starts is None:
            return vol, vol, None
        An, bn = D1.normalised
        m0 = float(np.min(bn[None, :] - self.starts @ An.T))
        return (m0 - _LEX if m0 < 0.0 else vol), vol, m0

    def score(self, label: str, L: np.ndarray) -> _Scored:
        """St, the valid transient lengths and the sets at the screening length (module
        notes); :meth:`refine` then chooses M for the candidates that are kept."""
        out = _Scored(label, L)
        # exact vertex iterations in the plane; beyond it their vertex count explodes
        # (6,374 vertices, 71 s for one candidate of the 3-state library system), so
        # support functions on a fixed template
        method = "vertex" if self.s.nx <= 2 else "template"
        try:
            out.St = stationary_tube(self.s, L, method=method)
        except (NotConvergedError, SolverError) as exc:
            try:  # too small to certify with the absolute margin: padded by X0_err
                out.St = stationary_tube(self.s, L, padding=self.X0, method=method)
            except (InfeasibleDesignError, NotConvergedError, SolverError):
                return _fail(out, exc, "E2")
        except InfeasibleDesignError as exc:  # an A_j - L_j C_j is not Schur stable
            return _fail(out, exc, "E2")
        counts = _TRANSIENTS if self.transient is None else (int(self.transient),)
        worst = self._handovers(out, counts)
        if not out.valid:
            # c St is robust positively invariant too for c >= 1 (c (M St) ⊕ D ⊆ c (M St ⊕ D)
            # when 0 ∈ D): with St scaled to contain X0_err, E0 holds and the transient tubes
            # have a larger set to hand over to (a small noise makes St smaller than X0_err)
            H, h = out.St.normalised
            c = float(np.max(self.X0.support(H) / h))
            if c > 1.0:
                out.St = inflated(c * out.St)
                self._handovers(out, counts)
        if not out.valid:
            return _fail(out, worst)
        screen = [M for M in out.valid if M >= _SCREEN_TRANSIENT][:1] or out.valid[-1:]
        return self._evaluate(out, screen)

    def _handovers(self, out: _Scored, counts: tuple[int, ...]
                   ) -> InfeasibleDesignError | None:
        """The transient tubes into out.St and the lengths M whose hand-over holds
        (``out.valid``); returns the failure of the first one that does not."""
        L = out.L
        out.tubes = transient_tubes(self.s, L, self.X0, out.St, max(counts))
        out.valid = []
        worst = None
        for M in counts:
            m = (inclusion_margin(out.St, [(np.eye(self.s.nx), self.X0)]) if M == 0
                 else self._handover(L, out.St, out.tubes[M - 1]))
            if m >= CERTIFICATE_MARGIN:
                out.valid.append(M)
            elif worst is None:
                worst = InfeasibleDesignError(
                    f"the estimation tube does not hand over to St after M = {M} transient "
                    f"stages (margin {m:.3g})", condition="E0" if M == 0 else "E1",
                    margin=m, stage=max(M, 1))
        return worst

    def refine(self, out: _Scored) -> _Scored:
        """The transient length of ``out``: every valid M in turn, until D_1 stops growing by
        ``_TRANSIENT_GAIN`` (the merit may not fall)."""
        if len(out.valid) > 1 and not out.refined:
            self._evaluate(out, out.valid)
        out.refined = True
        return out

    def _evaluate(self, out: _Scored, counts: list[int]) -> _Scored:
        prev_vol = None
        for M in counts:
            if out.built is not None and len(out.built.tubes) == M + self.horizon + 1:
                prev_vol = out.volume  # already evaluated (the screening length)
                continue
            try:
                built = scheduled_sets(self.s, out.L, self.X0, self.X, self.terminal_region,
                                       self.horizon, M, stationary=out.St, rci=out.rci,
                                       tubes=out.tubes, rci_max_iter=_RCI_MAX_ITER)
            except InfeasibleDesignError as exc:
                if out.built is None:
                    _fail(out, exc)
                if exc.condition in ("T1-X", "RCI"):
                    break  # these do not depend on M
                continue
            out.rci = built.rci
            f0 = inclusion_margin(built.sets[-1], [np.zeros(self.s.nx)])
            if f0 < CERTIFICATE_MARGIN:
                return _fail(out, InfeasibleDesignError(
                    f"0 is not in the terminal set D_N (margin {f0:.3g})", condition="F0",
                    margin=f0, stage=len(built.sets)))
            merit, vol, m0 = self._merit(built.sets[0])
            if prev_vol is not None and vol <= prev_vol * (1.0 + _TRANSIENT_GAIN) \
                    and merit <= out.merit:
                break  # D_1 has stopped growing with M
            if merit > out.merit:
                out.merit, out.built, out.volume, out.start_margin = merit, built, vol, m0
                out.failure, out.depth = None, _LAW_DEPTH
            prev_vol = vol
        return out


def _improves(new: float, old: float) -> bool:
    """Is merit ``new`` better than ``old`` by the relative _TRANSIENT_GAIN? (Start margins
    below -_LEX / 2 and volumes are compared each on their own scale.)"""
    if not math.isfinite(old):
        return True
    if new >= 0.0 > old:
        return True
    base = _LEX if old < -0.5 * _LEX else 0.0  # the start margin itself, not m0 - _LEX
    return (new + base) > (old + base) + _TRANSIENT_GAIN * abs(old + base)


def _as_starts(starts: Any, n: int) -> np.ndarray | None:
    if starts is None:
        return None
    arr = np.asarray(starts, dtype=float)
    return as_vector(arr, "starts", n)[None, :] if arr.ndim == 1 else \
        as_matrix(arr, "starts", (None, n))


def search_scheduled(system: Any, Q: np.ndarray, R: np.ndarray, initial_error: Polytope,
                     X: Polytope, *, observer_gains: np.ndarray | None = None,
                     terminal_region: Polytope | None = None, horizon: int = 0,
                     transient: int | None = None, safe_input: Any = None,
                     starts: Any = None, progress: Callable[[str], None] | None = None,
                     diagnose: bool = True, first_certified: bool = False
                     ) -> ScheduledDesign:
    """Choose the observer gains and the transient length (module notes), then certify.

    Called by :meth:`tubempc.scheduled.ScheduledTubeMPC.design` (which validates the inputs;
    ``X`` is the compact X ∩ state_bounds). ``observer_gains`` (J, n, p) fixes the gains (only
    M is chosen); ``first_certified`` returns the first candidate that certifies instead of the
    best (the diagnosis only asks whether a design exists).

    Returns
    -------
    ScheduledDesign
        Certified; ``info`` records ``observer`` (the label), ``gain_scale`` (beta),
        ``transient``, ``D1_volume``, ``candidates`` (how many were scored) and, with
        ``starts``, ``start_feasible``.

    Raises
    ------
    InfeasibleDesignError
        When no candidate certifies: the condition of the candidate that got furthest, and
        ``feasible_scale`` (None when none was found even with W, V scaled by 2^-10).
    """
    t0 = time.perf_counter()
    say = progress if progress is not None else (lambda _text: None)
    st = _as_starts(starts, system.nx)
    scorer = _Scorer(system, initial_error, X, terminal_region, int(horizon), transient, st)
    bases = [("given", np.asarray(observer_gains, dtype=float))] \
        if observer_gains is not None else gain_candidates(system, X)
    say(f"scheduled synthesis: {len(bases)} gain candidate(s), {system.nx} states, "
        f"{system.n_vertices} vertices")
    scored: list[tuple[_Scored, float]] = []
    tried: list[_Scored] = []

    def finish(s: _Scored, beta: float) -> ScheduledDesign | None:
        """The laws and certificate of ``s`` (None, recorded, when a law condition fails)."""
        try:
            d = design_from_sets(system, Q, R, initial_error, s.L, s.built, int(horizon),
                                 safe_input)
        except InfeasibleDesignError as exc:
            _fail(s, exc)
            s.depth = _LAW_DEPTH
            say(f"scheduled synthesis: {s.label} x{beta:g}: laws fail {exc.condition}")
            return None
        d.info.update(observer=s.label, gain_scale=beta, D1_volume=s.volume,
                      candidates=len(tried), seconds=time.perf_counter() - t0)
        if st is not None:
            d.info["start_feasible"] = bool(s.start_margin is not None and
                                            s.start_margin >= 0.0)
        say(f"scheduled synthesis: certified ({s.label} x{beta:g}, M = "
            f"{d.info['transient']}, {len(tried)} candidates, "
            f"{time.perf_counter() - t0:.1f} s)")
        return d

    for k, (label, L0) in enumerate(bases, start=1):
        best_here = -math.inf
        halvings = 0 if label in ("zero", "given") else \
            _DIAGNOSIS_HALVINGS if first_certified else _HALVINGS
        for h in range(halvings + 1):
            beta = 2.0 ** -h
            s = scorer.score(label, beta * L0)
            tried.append(s)
            say(f"scheduled synthesis: candidate {k}/{len(bases)} {label} x{beta:g}: " + (
                f"fails {s.failure.condition}" if s.built is None else
                f"vol(D_1) {s.volume:.4g} at M = {len(s.built.tubes) - int(horizon) - 1}"
                + ("" if s.start_margin is None else f", start margin {s.start_margin:.3g}")))
            if s.built is None and h > 0 and s.failure.condition == "E2":
                break  # a weaker gain of an observer that does not contract: no use
            if s.built is not None:
                if first_certified:
                    d = finish(scorer.refine(s), beta)
                    if d is not None:
                        return d
                scored.append((s, beta))
                if not _improves(s.merit, best_here):
                    break  # halving has stopped paying
            best_here = max(best_here, s.merit)
    if not first_certified:
        # the ranking at the screening length need not hold at the chosen ones: the best
        # _FINALISTS are refined before the laws are built for the best of them
        ranked = sorted(scored, key=lambda sb: -sb[0].merit)
        finalists = sorted(((scorer.refine(s), beta) for s, beta in ranked[:_FINALISTS]),
                           key=lambda sb: -sb[0].merit)
        for s, beta in finalists + ranked[_FINALISTS:]:
            d = finish(scorer.refine(s), beta)
            if d is not None:
                return d
    raise _no_design(tried, system, Q, R, initial_error, X, dict(
        observer_gains=observer_gains, terminal_region=terminal_region, horizon=horizon,
        transient=transient, safe_input=safe_input), diagnose, say)


def _no_design(tried: list[_Scored], system: Any, Q: np.ndarray, R: np.ndarray,
               X0: Polytope, X: Polytope, options: dict, diagnose: bool,
               say: Callable[[str], None]) -> InfeasibleDesignError:
    """The error of a failed synthesis: the failure that got furthest (ties: the largest
    margin), and the largest noise scale for which the synthesis certifies."""
    fails = [s for s in tried if s.failure is not None]
    if not fails:
        return InfeasibleDesignError("no certified scheduled design: no candidate gains",
                                     condition="search")
    worst = max(fails, key=lambda s: (s.depth, -math.inf if s.failure.margin is None
                                      else s.failure.margin))
    f = worst.failure
    scale = _feasible_scale(system, Q, R, X0, X, options, say) if diagnose else None
    where = f"{f.condition}" + (f" fails at stage {f.stage}" if f.stage else " fails") + (
        f", vertex {f.vertex}" if f.vertex is not None else "") + (
        f" by {abs(f.margin):.3g}" if f.margin is not None and np.isfinite(f.margin) else "")
    tail = ("" if not diagnose else
            f"; a design exists with W and V scaled by {scale:.3g}" if scale is not None else
            f"; no design was found even with W and V scaled by {NOISE_MIN:.3g}: the "
            "constraints, the initial error or the parameter box forbid it (try a smaller "
            "initial error, state_bounds, or a narrower parameter box)")
    return InfeasibleDesignError(
        f"no certified scheduled design: {where} (best candidate {worst.label}; "
        f"{len(tried)} candidates; {f})" + tail, condition=f.condition, stage=f.stage,
        vertex=f.vertex, margin=f.margin, feasible_scale=scale)


def _feasible_scale(system: Any, Q: np.ndarray, R: np.ndarray, X0: Polytope, X: Polytope,
                    options: dict, say: Callable[[str], None]) -> float | None:
    """Largest c (bisection on log c over [NOISE_MIN, 1]) for which the synthesis on the
    system with W and V scaled by c certifies a candidate (the same candidates: the result is
    reproducible by designing at that scale)."""
    def ok(c: float) -> bool:
        say(f"scheduled synthesis diagnosis: trying W and V scaled by {c:.3g}")
        try:
            search_scheduled(noise_scaled(system, c), Q, R, X0, X, diagnose=False,
                             first_certified=True, **options)
            return True
        except (InfeasibleDesignError, NotConvergedError):
            return False

    return largest_noise_scale(ok)
