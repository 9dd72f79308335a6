"""Campaigns of tracking designs: random piecewise-constant references, vectorised over runs.

A tracking design (:mod:`tubempc.tracking`, docs/theory.md "Tracking") evaluates its stage law
at the parameter p = (xhat, r). Here every run draws its own reference signal
(:func:`sample_references`): levels uniform in the design's reference range, a set fraction of
them drawn among the *unreachable* references of the range (those whose closest admissible
steady state theta_s(r) = argmin_{theta in Theta_s} |G theta - r|_T has G theta_s != r), held for
geometric times of a given mean. At step k (stage i = min(k + 1, N), the same for every run)

    (xbar_0, ubar_0, theta) = kappa_i(xhat_r, r_rk)   (one vectorised point location, R runs)
    u_r = ubar_0 + K_i (xhat_r - xbar_0)              (the safe input where infeasible)

and the plant, the observer and the flags of Theorem 1 (x in X, u in U, x - xhat in St_i,
xhat - xbar_0 in Sb_i, feasibility) are those of :func:`~tubempc.sim.campaign.simulate_batch`
(the same :class:`~tubempc.sim.campaign.vectorized._Tally`). The tracking theorem adds:

* ``value_decrease`` (proven at every step, docs/theory.md "Proof of (c)"): when
  r_{k+1} = r_k, V*_{k+1} <= V*_k - l_k with l_k = 1/2 |xbar_0 - Mx theta|_Q^2 +
  1/2 |ubar_0 - Mu theta|_R^2, V* the full stage value (the mpQP value plus 1/2 r'Tr). A
  violation is a relative excess above ``CAMPAIGN_VALUE_DECREASE_TOL``. It counts with the
  Theorem 1 flags.
* ``tracking`` (measured, *not* a finite-time claim): (c) proves only that
  dist(x_k, Mx theta_s ⊕ Sb_N ⊕ St_N) -> 0 while r is held. At the last step of every
  segment held at least ``settle`` steps (and at stage N), the normalised depth of
  x_k - Mx theta_s(r) in Sb_N ⊕ St_N and |theta_k - theta_s(r)|_inf are recorded; a segment
  whose depth exceeds ``SIM_FLAG_TOL`` is counted as *unsettled*. The theory gives no bound
  on the time to settle, so an unsettled segment says the hold was too short for that run, not
  that a guarantee failed; it is reported apart and does not change the exit code.

theta_s(r) is evaluated for all runs at once by the explicit solution of its own small mpQP in
r (:func:`closest_admissible_law`), checked in the tests against
:meth:`~tubempc.tracking.TrackingDesign.closest_admissible` (daqp, one QP a point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.sim._sets import HRep, hrep, vertices_of
from tubempc.sim.campaign.model import BatchModel, StageArrays, _ro, _shared_arrays
from tubempc.tolerances import CAMPAIGN_VALUE_DECREASE_TOL, SIM_FLAG_TOL

__all__ = ["TrackingBatchModel", "TrackingStageLaw", "TrackingOutcome", "KIND",
           "tracking_batch_model", "closest_admissible_law", "sample_references",
           "sample_tracking_initial", "simulate_tracking_batch", "DEFAULT_REFERENCE_PERIOD",
           "DEFAULT_SETTLE", "DEFAULT_UNREACHABLE", "check_reference_options",
           "tracking_columns", "TRACKING_CONDITIONS", "TRACKING_MEASURES"]

#: The design kind this module runs (tubempc.tracking.KIND_TRACKING).
KIND = "tracking-tube"
#: Defaults of the reference signal: mean hold 40 steps (case 1.1's x1 moves about 2 a step,
#: so a jump across its 30-wide range takes ~15 steps), segments checked for settling after
#: 30 steps held, a quarter of the levels drawn among the unreachable references.
DEFAULT_REFERENCE_PERIOD = 40.0
DEFAULT_SETTLE = 30
DEFAULT_UNREACHABLE = 0.25
#: The tracking theorem's per-step condition counted with Theorem 1's (column viol_<name>).
TRACKING_CONDITIONS: tuple[str, ...] = ("value_decrease",)
#: Per-run measurements of a tracking campaign (columns of the runs table; not conditions).
TRACKING_MEASURES: tuple[str, ...] = (
    "worst_value_excess", "reference_segments", "unreachable_segments", "settle_checked",
    "unsettled_segments", "worst_settle_depth", "worst_theta_error")
#: A reference r counts as unreachable when |G theta_s(r) - r|_inf exceeds this share of the
#: reference range's widest side (far above the explicit law's round-off, ~1e-12).
_UNREACHABLE_REL = 1e-6


def check_reference_options(reference_period: Any, settle: Any, unreachable: Any) -> None:
    """Raise :class:`~tubempc.errors.DimensionError` naming the option that is out of range:
    ``--reference-period`` (mean hold, a number >= 1), ``--settle-steps`` (an integer >= 1),
    ``--unreachable-fraction`` (in [0, 1]). ``None`` means "the default"."""
    if reference_period is not None:
        p = reference_period
        if isinstance(p, bool) or not isinstance(p, (int, float, np.integer, np.floating)) \
                or not np.isfinite(p) or p < 1.0:
            raise DimensionError(f"--reference-period (reference_period) must be a finite "
                                 f"number >= 1 (the mean number of steps a reference level "
                                 f"is held); got {reference_period!r}")
    if settle is not None and (isinstance(settle, bool)
                               or not isinstance(settle, (int, np.integer)) or settle < 1):
        raise DimensionError(f"--settle-steps (settle) must be an integer >= 1; got "
                             f"{settle!r}")
    if unreachable is not None:
        f = unreachable
        if isinstance(f, bool) or not isinstance(f, (int, float, np.integer, np.floating)) \
                or not 0.0 <= f <= 1.0:
            raise DimensionError(f"--unreachable-fraction (unreachable) must be in [0, 1]; "
                                 f"got {unreachable!r}")


@dataclass(frozen=True)
class TrackingStageLaw:
    """A stage law's regions stacked for vectorised evaluation of the law *and* its value:
    z = gain[c] p + offset[c], V = 1/2 d'Q[c] d + lin[c]'d + const[c], d = p - centre[c]."""

    solution: Any
    gain: np.ndarray
    offset: np.ndarray
    quad: np.ndarray
    lin: np.ndarray
    const: np.ndarray
    centre: np.ndarray

    def evaluate(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Z (R, width) NaN where infeasible, value (R,) NaN there, feasible (R,))``."""
        c = self.solution.locate_many(P)
        feas = c >= 0
        Z = np.full((P.shape[0], self.gain.shape[1]), np.nan)
        V = np.full(P.shape[0], np.nan)
        if np.any(feas):
            cc, Pf = c[feas], P[feas]
            Z[feas] = np.einsum("kij,kj->ki", self.gain[cc], Pf) + self.offset[cc]
            d = Pf - self.centre[cc]
            V[feas] = (0.5 * np.einsum("ki,kij,kj->k", d, self.quad[cc], d)
                       + np.einsum("ki,ki->k", self.lin[cc], d) + self.const[cc])
        return Z, V, feas


def _stage_law(solution: Any) -> TrackingStageLaw:
    regs = solution.regions
    if not regs:
        raise DimensionError("a tracking stage law has no regions")
    return TrackingStageLaw(
        solution=solution, gain=_ro(np.stack([r.gain for r in regs])),
        offset=_ro(np.stack([r.offset for r in regs])),
        quad=_ro(np.stack([r.value_quadratic for r in regs])),
        lin=_ro(np.stack([r.value_centre_linear for r in regs])),
        const=_ro(np.array([r.value_centre_constant for r in regs])),
        centre=_ro(np.stack([r.centre for r in regs])))


@dataclass(frozen=True)
class TrackingBatchModel(BatchModel):
    """A :class:`~tubempc.sim.campaign.model.BatchModel` (so every scenario family, the
    adversary included, reads it unchanged) plus what the tracking loop needs: the stage laws
    in (xhat, r) with their values, the steady-state map (Mx, Mu, the tracked outputs E and
    G = E Mx), the offset weight T, the reference
    range, theta_s(r) as an explicit law and the stage-N tube Sb_N ⊕ St_N."""

    laws: tuple[TrackingStageLaw, ...]
    Mx: np.ndarray
    Mu: np.ndarray
    E: np.ndarray
    G: np.ndarray
    T: np.ndarray
    reference_range: HRep
    reference_vertices: np.ndarray
    closest: Any
    settled_tube: HRep
    kind: str = KIND

    @property
    def n_reference(self) -> int:
        return int(self.G.shape[0])

    @property
    def n_theta(self) -> int:
        return int(self.G.shape[1])

    def closest_admissible(self, r: np.ndarray) -> np.ndarray:
        """theta_s(r) of every row of ``r (R, nr)`` (rows outside the range: NaN)."""
        Z, _ = self.closest.evaluate_many(np.asarray(r, dtype=float))
        return Z


def closest_admissible_law(design: Any) -> Any:
    """theta_s(r) = argmin_{theta in Theta_s} 1/2 |G theta - r|_T^2 over the reference range,
    as the explicit solution (:class:`~tubempc.mpqp.PWASolution`) of an mpQP in r
    (docs/theory.md, "Tracking", (c): the steady state a held reference leads to)."""
    from tubempc.mpqp import MPQP

    G, T = np.asarray(design.steady.G, float), np.asarray(design.offset_weight, float)
    S = design.theta_set
    H = G.T @ T @ G
    problem = MPQP(0.5 * (H + H.T), np.zeros(G.shape[1]), -G.T @ T, np.asarray(S.A, float),
                   np.asarray(S.b, float), np.zeros((S.A.shape[0], G.shape[0])),
                   design.reference_range)
    return problem.solve()


def tracking_batch_model(design: Any) -> TrackingBatchModel:
    """Read the arrays of a :class:`~tubempc.tracking.TrackingDesign`.

    Raises
    ------
    DimensionError
        If ``design`` is not a tracking design or its shapes do not fit.
    """
    from tubempc.sets import minkowski_sum
    from tubempc.sim.campaign.model import _require

    _require(design, ("system", "stages", "safe_input", "Q", "R", "initial_error", "steady",
                      "offset_weight", "reference_range", "theta_set"), "tubempc tracking design")
    sysm = design.system
    A, B, C = (_ro(getattr(sysm, m)) for m in ("A", "B", "C"))
    n, m, p = A.shape[1], B.shape[2], C.shape[1]
    shared = _shared_arrays(design, n, m, p)
    stages, laws = [], []
    for i, st in enumerate(design.stages):
        if np.shape(st.L) != (n, p) or np.shape(st.K) != (m, n):
            raise DimensionError(f"design.stages[{i}]: L must be ({n}, {p}) and K ({m}, {n}); "
                                 f"got {np.shape(st.L)}, {np.shape(st.K)}")
        stages.append(StageArrays(L=_ro(st.L), K=_ro(st.K),
                                  St=hrep(st.estimation_tube, f"stages[{i}].estimation_tube", n),
                                  Sb=hrep(st.control_tube, f"stages[{i}].control_tube", n),
                                  law=st.law))
        laws.append(_stage_law(st.law.solution))
    last = design.stages[-1]
    rng_set = design.reference_range
    nr = int(design.steady.G.shape[0])
    return TrackingBatchModel(
        A=A, B=B, C=C, Abar=_ro(sysm.A_nominal), Bbar=_ro(sysm.B_nominal),
        stages=tuple(stages), laws=tuple(laws), Mx=_ro(design.steady.Mx),
        Mu=_ro(design.steady.Mu), E=_ro(design.steady.tracked), G=_ro(design.steady.G),
        T=_ro(design.offset_weight),
        reference_range=hrep(rng_set, "reference_range", nr),
        reference_vertices=_ro(vertices_of(rng_set, "reference_range", nr)),
        closest=closest_admissible_law(design),
        settled_tube=hrep(minkowski_sum(last.control_tube, last.estimation_tube),
                          "Sb_N + St_N", n), **shared)


def _levels(model: TrackingBatchModel, k: int, rng: np.random.Generator,
            unreachable: bool) -> np.ndarray:
    """k levels uniform in the reference range (``unreachable``: among its unreachable
    references; by rejection from the range's box)."""
    from tubempc.sim.campaign.families import sample_by_rejection

    Vr = model.reference_vertices
    lo, hi = Vr.min(axis=0), Vr.max(axis=0)
    scale = _UNREACHABLE_REL * max(1.0, float(np.max(hi - lo)))

    def keep(Z: np.ndarray) -> np.ndarray:
        Z = Z[model.reference_range.margins(Z) <= 0.0]
        if unreachable:
            gap = np.max(np.abs(model.closest_admissible(Z) @ model.G.T - Z), axis=1)
            Z = Z[gap > scale]
        return Z

    what = "unreachable reference levels" if unreachable else "reference levels"
    return sample_by_rejection(
        lo, hi, k, rng, keep,
        lambda got, rounds: f"drawing {what} accepted {got} of {k} in {rounds} rounds")


def has_unreachable(model: TrackingBatchModel, rng: np.random.Generator) -> bool:
    """Whether the reference range holds unreachable references (a 4096-point probe)."""
    Vr = model.reference_vertices
    Z = rng.uniform(Vr.min(axis=0), Vr.max(axis=0), size=(4096, Vr.shape[1]))
    Z = np.vstack([Z[model.reference_range.margins(Z) <= 0.0], Vr])
    scale = _UNREACHABLE_REL * max(1.0, float(np.max(np.ptp(Vr, axis=0))))
    return bool(np.any(np.max(np.abs(model.closest_admissible(Z) @ model.G.T - Z), axis=1)
                       > scale))


def sample_references(model: TrackingBatchModel, runs: int, steps: int,
                      rng: np.random.Generator, *, period: float = DEFAULT_REFERENCE_PERIOD,
                      unreachable: float = DEFAULT_UNREACHABLE) -> np.ndarray:
    """Reference signals ``(steps, runs, nr)``: piecewise constant, a new level at k = 0 and
    then at each step with probability 1 / ``period`` (geometric holds of mean ``period``);
    each level uniform in the reference range, or with probability ``unreachable`` uniform
    among its unreachable references (if the range has none, every level is uniform in it).
    A new level may equal the old one only with probability 0 (continuous draws)."""
    check_reference_options(period, None, unreachable)
    nr = model.n_reference
    jump = rng.random((steps, runs)) < 1.0 / float(period)
    jump[0] = True
    total = int(jump.sum())
    pick_out = rng.random(total) < float(unreachable)
    if pick_out.any() and not has_unreachable(model, rng):
        pick_out[:] = False
    levels = np.empty((total, nr))
    levels[~pick_out] = _levels(model, int((~pick_out).sum()), rng, False)
    if pick_out.any():
        levels[pick_out] = _levels(model, int(pick_out.sum()), rng, True)
    # level index of (k, r): jumps numbered in (k, r) order, carried forward along k
    ids = np.full((steps, runs), -1, dtype=np.int64)
    ids[jump] = np.arange(total)
    ids = np.maximum.accumulate(ids, axis=0)
    return levels[ids]


def sample_tracking_initial(model: TrackingBatchModel, runs: int, rng: np.random.Generator, *,
                            error: str = "uniform") -> tuple[np.ndarray, np.ndarray]:
    """``(x0, xhat0)`` as :func:`~tubempc.sim.campaign.families.sample_initial`: xhat0 uniform
    over the stage-1 feasible set (the same for every reference: r enters only the cost;
    rejection from the xhat part of the law's parameter box, tested at an interior point of
    the reference range) and x0 - xhat0 in X0_err (uniform or at its vertices)."""
    from tubempc.sim.campaign.families import sample_by_rejection, with_initial_error

    if error not in ("uniform", "vertices"):
        raise DimensionError(f"error must be 'uniform' or 'vertices'; got {error!r}")
    n = model.nx
    law = model.laws[0]
    lo, hi = law.solution.problem.Theta.bounding_box()
    lo, hi = np.asarray(lo, float)[:n], np.asarray(hi, float)[:n]
    r_mid = model.reference_vertices.mean(axis=0)

    def keep(cand: np.ndarray) -> np.ndarray:
        P = np.hstack([cand, np.repeat(r_mid[None, :], cand.shape[0], axis=0)])
        return cand[law.solution.locate_many(P) >= 0]

    X = sample_by_rejection(
        lo, hi, runs, rng, keep,
        lambda got, _: f"sampling the tracking domain of attraction accepted {got} of {runs} "
                       f"points")
    return with_initial_error(model, X, rng, error)


@dataclass(frozen=True)
class TrackingOutcome:
    """Per-run results the tracking loop adds to :class:`~tubempc.sim.campaign.BatchResult`.

    ``value_violations (R,)``: steps k with r_{k+1} = r_k at which V*_{k+1} > V*_k - l_k by
    more than ``CAMPAIGN_VALUE_DECREASE_TOL`` (relative to max(1, |V*_k|));
    ``first_value_violation (R,)``: the step k + 1 of the first one (-1: none);
    ``worst_value_excess (R,)``: the largest such relative excess (-inf: none checked);
    ``segments (R,)``: levels the run used; ``unreachable_segments (R,)``: of them unreachable;
    ``settle_checked (R,)``: segments held >= settle steps whose end was checked;
    ``unsettled (R,)``: of them, x not in Mx theta_s ⊕ Sb_N ⊕ St_N (depth > SIM_FLAG_TOL);
    ``worst_settle_depth (R,)``: largest normalised depth there (-inf: none checked; <= 0:
    inside); ``worst_theta_error (R,)``: largest |theta_k - theta_s(r)|_inf there;
    ``references``, ``thetas`` ``(T, R, nr)``, ``(T, R, ntheta)`` with ``record``.
    """

    value_violations: np.ndarray
    first_value_violation: np.ndarray
    worst_value_excess: np.ndarray
    segments: np.ndarray
    unreachable_segments: np.ndarray
    settle_checked: np.ndarray
    unsettled: np.ndarray
    worst_settle_depth: np.ndarray
    worst_theta_error: np.ndarray
    references: np.ndarray | None = None
    thetas: np.ndarray | None = None


def simulate_tracking_batch(model: TrackingBatchModel, x0: Any, xhat0: Any, steps: int,
                            sampler: Any, references: Any, *, rng: Any = None,
                            plant: Any = None, record: bool = False, tol: float = SIM_FLAG_TOL,
                            settle: int = DEFAULT_SETTLE) -> tuple[Any, TrackingOutcome]:
    """R closed loops of a tracking design at once under the references ``(steps, R, nr)``
    (module docstring); the other arguments and the first result are those of
    :func:`~tubempc.sim.campaign.simulate_batch`. Semantics of
    :func:`tubempc.tracking.simulate_tracking` with ``stop_on_failure=True``.

    Raises
    ------
    DimensionError
        On malformed arguments, references of the wrong shape or outside the reference range.
    """
    from tubempc.sim.campaign.vectorized import (
        BatchStep,
        _batch_arguments,
        _lpv_move,
        _quad,
        _Tally,
        _tube_margins,
    )

    if not isinstance(model, TrackingBatchModel):
        raise DimensionError(f"model must be a TrackingBatchModel; got {type(model).__name__}")
    n, m, nr = model.nx, model.nu, model.n_reference
    x, xhat, steps, tol, rng = _batch_arguments(model, x0, xhat0, steps, sampler, plant, tol,
                                                rng)
    check_reference_options(None, settle, None)
    R = x.shape[0]
    refs = np.asarray(references, dtype=float)
    if refs.shape != (steps, R, nr):
        raise DimensionError(f"references must have shape ({steps}, {R}, {nr}) (steps, runs, "
                             f"tracked outputs); got {refs.shape}")
    if steps and not np.all(np.isfinite(refs)):
        raise DimensionError("references must be finite")
    if steps:
        excess = float(np.max(model.reference_range.margins(refs.reshape(-1, nr))))
        if excess > 0.0:
            raise DimensionError(f"references leave the design's reference range by "
                                 f"{excess:.3g}: the laws are solved only over it")
    same = np.zeros((steps, R), dtype=bool)
    if steps > 1:
        same[1:] = np.all(refs[1:] == refs[:-1], axis=2)
    # theta_s(r) of every distinct level, in one vectorised evaluation of its explicit law
    theta_s = np.zeros((steps, R, model.n_theta))
    if steps:
        levels, which = np.unique(refs.reshape(-1, nr), axis=0, return_inverse=True)
        theta_s = model.closest_admissible(levels)[which.reshape(-1)].reshape(steps, R, -1)
    seg_start = np.zeros(R, dtype=np.int64)   # first step of the current segment
    tally = _Tally(x, xhat, record)
    nominal_cost = np.zeros(R)
    out = dict(value_violations=np.zeros(R, dtype=np.int64),
               first_value_violation=np.full(R, -1, dtype=np.int64),
               worst_value_excess=np.full(R, -np.inf),
               segments=np.zeros(R, dtype=np.int64),
               unreachable_segments=np.zeros(R, dtype=np.int64),
               settle_checked=np.zeros(R, dtype=np.int64), unsettled=np.zeros(R, dtype=np.int64),
               worst_settle_depth=np.full(R, -np.inf), worst_theta_error=np.full(R, -np.inf))
    rec_r: list[np.ndarray] = []
    rec_t: list[np.ndarray] = []
    width = n + m + model.n_theta
    scale = _UNREACHABLE_REL * max(1.0, float(np.max(np.ptp(model.reference_vertices, axis=0))))
    prev_value = prev_l = None
    previous = None
    for k in range(steps):
        if not tally.active.any():
            break
        i = model.stage(k)
        st = model.stages[i - 1]
        r = refs[k]
        Z, Vmp, feas = model.laws[i - 1].evaluate(np.hstack([xhat, r]))
        Z = Z[:, :width]
        xbar0, ubar0, theta = Z[:, :n], Z[:, n:n + m], Z[:, n + m:]
        value = Vmp + 0.5 * np.einsum("ri,ij,rj->r", r, model.T, r)
        u = np.where(feas[:, None], ubar0 + (xhat - xbar0) @ st.K.T, model.safe)
        act = tally.active.copy()
        # the value decrease of the tracking theorem, step k - 1 -> k under the same r
        if prev_value is not None:
            chk = act & same[k] & feas & np.isfinite(prev_value)
            excess = (value - prev_value + prev_l) / np.maximum(1.0, np.abs(prev_value))
            excess = np.where(chk, excess, -np.inf)
            out["worst_value_excess"] = np.maximum(out["worst_value_excess"], excess)
            bad = chk & (excess > CAMPAIGN_VALUE_DECREASE_TOL)
            out["value_violations"] += bad
            out["first_value_violation"][bad & (out["first_value_violation"] < 0)] = k
        new = act & ~same[k]
        if new.any():
            out["segments"] += new
            gap = np.max(np.abs(theta_s[k][new] @ model.G.T - r[new]), axis=1)
            out["unreachable_segments"][np.flatnonzero(new)] += gap > scale
            seg_start[new] = k
        # the end of a segment (the next step changes r, or the run ends here)
        ends = act & feas & (k >= model.N - 1) & (k - seg_start + 1 >= settle)
        ends &= ~same[k + 1] if k + 1 < steps else np.ones(R, dtype=bool)
        if ends.any():
            idx = np.flatnonzero(ends)
            ts = theta_s[k][idx]
            depth = model.settled_tube.margins(x[idx] - ts @ model.Mx.T)
            terr = np.max(np.abs(theta[idx] - ts), axis=1)
            out["settle_checked"][idx] += 1
            out["unsettled"][idx] += depth > tol
            out["worst_settle_depth"][idx] = np.maximum(out["worst_settle_depth"][idx], depth)
            out["worst_theta_error"][idx] = np.maximum(out["worst_theta_error"][idx], terr)
        dx = xbar0 - theta @ model.Mx.T
        du = ubar0 - theta @ model.Mu.T
        prev_l = 0.5 * (_quad(dx, model.Q) + _quad(du, model.R))
        prev_value = np.where(feas, value, np.nan)

        step_info = BatchStep(k=k, model=model, x=x, xhat=xhat, stage=i, xbar0=xbar0,
                              ubar0=ubar0, u=u, feasible=feas, previous=previous)
        move = _lpv_move(step_info, sampler, rng, plant, st.L)
        margins, recorded = _tube_margins(st, step_info, move, tally.rec is not None)
        nominal_cost[act] += (_quad(xbar0, model.Q) + _quad(ubar0, model.R))[act]
        if record:
            rec_r.append(r.copy())
            rec_t.append(theta.copy())
        x, xhat = tally.step(k, model, margins, feas, move.w, move.v, x, u, move.x_next, xhat,
                             move.xhat_next, tol, recorded)
        previous = (move.lam, move.w, move.v)
    result = tally.result(model, x, steps, tol, nominal_cost)
    if record:
        out["references"] = np.array(rec_r) if rec_r else np.zeros((0, R, nr))
        out["thetas"] = np.array(rec_t) if rec_t else np.zeros((0, R, model.n_theta))
    return result, TrackingOutcome(**out)


def tracking_columns(outcome: TrackingOutcome) -> dict[str, np.ndarray]:
    """The runs-table columns of a tracking outcome: ``viol_value_decrease`` and
    :data:`TRACKING_MEASURES`."""
    return {"viol_value_decrease": outcome.value_violations,
            "worst_value_excess": outcome.worst_value_excess,
            "reference_segments": outcome.segments,
            "unreachable_segments": outcome.unreachable_segments,
            "settle_checked": outcome.settle_checked,
            "unsettled_segments": outcome.unsettled,
            "worst_settle_depth": outcome.worst_settle_depth,
            "worst_theta_error": outcome.worst_theta_error}
