"""Many closed-loop runs at once: the loop of :func:`tubempc.sim.simulate`, vectorised over runs.

Every run of a batch is at the same time step k, hence at the same stage i_k = min(k + 1, N)
(docs/theory.md: the stage index is time), so one call of the stage's explicit law serves all runs
(:func:`~tubempc.sim.campaign.model.evaluate_law`); the observer and the LPV plant are batched
products ``A(lam_r) = sum_j lam_rj A_j`` (einsum over runs); the Theorem 1 flags are batched
depths (max over the normalised rows of ``a'z - b``), reported as margins with the toolbox's
one sign convention (positive = holds: ``b - a'z``, :data:`tubempc.sim.MARGIN_CONVENTION`).
The semantics are those of
:func:`tubempc.sim.simulate` with ``stop_on_failure=True``: a run whose controller reports a
non-ok status records that step (safe input applied, observer run) and then stops. The tests
check that both agree exactly on the same (lam, w, v) sequences.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from tubempc._validation import as_matrix
from tubempc.errors import DimensionError
from tubempc.sim.campaign.model import BatchModel, batch_model, evaluate_law
from tubempc.sim.campaign.scheduled import ScheduledBatchModel, simulate_scheduled_batch
from tubempc.tolerances import SIM_FLAG_TOL

__all__ = ["BatchStep", "BatchSampler", "BatchResult", "simulate_batch", "CONDITIONS",
           "MARGIN_CONDITIONS"]

#: The per-step conditions of Theorem 1, as in :data:`tubempc.sim.FLAG_NAMES`.
CONDITIONS: tuple[str, ...] = ("x_in_X", "u_in_U", "estimation_error_in_tube",
                               "control_error_in_tube", "feasible", "stage_monotone")
#: The conditions measured by a set margin (the others are yes/no).
MARGIN_CONDITIONS: tuple[str, ...] = CONDITIONS[:4]


@dataclass(frozen=True)
class BatchStep:
    """What a batch sampler may look at when it picks (lam_k, w_k, v_k) of every run.

    ``x``, ``xhat`` are ``(R, n)``; ``xbar0``, ``ubar0``, ``u`` the controller's values of this
    step (they depend on xhat_k only, docs/theory.md's on-line law; NaN rows where infeasible),
    ``feasible (R,)``; ``stage`` the 1-based stage of step k; ``previous`` the (lam, w, v) of
    step k - 1 or ``None`` at k = 0.
    """

    k: int
    model: BatchModel
    x: np.ndarray
    xhat: np.ndarray
    stage: int
    xbar0: np.ndarray
    ubar0: np.ndarray
    u: np.ndarray
    feasible: np.ndarray
    previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None


class BatchSampler(Protocol):
    """A scenario for many runs: ``sample(k, step, rng) -> (lam (R, J), w (R, n), v (R, p))``."""

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class BatchResult:
    """Per-run summary of a batch (arrays read-only; R runs, T = ``steps``).

    Attributes
    ----------
    n_steps:
        Steps each run actually ran ``(R,)`` (< ``steps`` when it stopped on a non-ok status).
    violations:
        ``(R, 6)`` counts of steps at which each of :data:`CONDITIONS` failed (x_in_X over the
        T + 1 states, the others over the steps run), as :meth:`SimulationResult.violations`.
    worst_margin:
        ``(R, 4)`` the smallest margin of each of :data:`MARGIN_CONDITIONS` over the run
        (positive: the condition held everywhere with that slack; negative: violated by that
        much; NaN never occurs, the control margin of a failed step counts as -inf).
    first_violation:
        ``(R,)`` first step with any violated condition, -1 if none.
    admissible_margin:
        ``(R,)`` the smallest margin of w in W, v in V (the scenario's admissibility, not a
        condition of the theorem; positive = admissible).
    nominal_cost, true_cost:
        sum_k xbar'Q xbar + ubar'R ubar (NaN when a step had no law value) and
        sum_k x'Q x + u'R u over the steps run, as :class:`~tubempc.sim.SimulationResult`.
    x0, xhat0:
        The initial conditions ``(R, n)``.
    trajectories:
        With ``record=True``: dict of ``x (T+1, R, n)``, ``xhat (T+1, R, n)``, ``xbar (T, R, n)``,
        ``ubar (T, R, m)``, ``u (T, R, m)``, ``y``, ``lam``, ``w``, ``v``, the per-step margins
        (positive = holds) ``x_margin (T+1, R)``, ``u_margin``, ``estimation_margin``,
        ``control_margin (T, R)``,
        ``feasible (T, R)`` and ``active (T, R)`` (whether the run was still running at step k).
    """

    steps: int
    n_steps: np.ndarray
    violations: np.ndarray
    worst_margin: np.ndarray
    first_violation: np.ndarray
    admissible_margin: np.ndarray
    nominal_cost: np.ndarray
    true_cost: np.ndarray
    x0: np.ndarray
    xhat0: np.ndarray
    tol: float
    trajectories: dict[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        for val in vars(self).values():
            if isinstance(val, np.ndarray):
                val.setflags(write=False)

    @property
    def runs(self) -> int:
        return int(self.n_steps.shape[0])

    def violations_by_condition(self) -> dict[str, int]:
        """Total violated steps of each condition over all runs."""
        tot = self.violations.sum(axis=0)
        return {name: int(t) for name, t in zip(CONDITIONS, tot, strict=True)}


def _quad(Z: np.ndarray, M: np.ndarray) -> np.ndarray:
    return np.einsum("ri,ij,rj->r", Z, M, Z)


def _check_plant(plant: Any, model: BatchModel) -> None:
    for attr in ("step", "output"):
        if not (callable(getattr(plant, f"{attr}_batch", None))
                or callable(getattr(plant, attr, None))):
            raise DimensionError(f"plant must have {attr}_batch() or {attr}(); "
                                 f"{type(plant).__name__} has neither")


def _plant_output(plant: Any, x: np.ndarray, lam: np.ndarray, v: np.ndarray) -> np.ndarray:
    if callable(getattr(plant, "output_batch", None)):
        return np.asarray(plant.output_batch(x, lam, v), dtype=float)
    return np.stack([np.asarray(plant.output(x[r], lam[r], v[r]), dtype=float)
                     for r in range(x.shape[0])])


def _plant_step(plant: Any, x: np.ndarray, u: np.ndarray, lam: np.ndarray,
                w: np.ndarray) -> np.ndarray:
    if callable(getattr(plant, "step_batch", None)):
        return np.asarray(plant.step_batch(x, u, lam, w), dtype=float)
    return np.stack([np.asarray(plant.step(x[r], u[r], lam[r], w[r]), dtype=float)
                     for r in range(x.shape[0])])


def _sample(sampler: Any, k: int, step: BatchStep, rng: np.random.Generator, R: int,
            model: BatchModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = sampler.sample(k, step, rng)
    if not (isinstance(out, tuple) and len(out) == 3):
        raise DimensionError(f"sampler.sample must return (lam, w, v); got {type(out).__name__}")
    shapes = ((R, model.J), (R, model.nx), (R, model.ny))
    arrs = []
    for name, a, shape in zip(("lam", "w", "v"), out, shapes, strict=True):
        a = np.asarray(a, dtype=float)
        if a.shape != shape:
            raise DimensionError(f"sampler {name} at step {k} must have shape {shape}; "
                                 f"got {a.shape}")
        arrs.append(a)
    return arrs[0], arrs[1], arrs[2]


_RECORDED = ("x", "xhat", "xbar", "ubar", "u", "y", "lam", "w", "v", "x_margin", "u_margin",
             "estimation_margin", "control_margin", "feasible", "active")


@dataclass(frozen=True)
class _LPVMove:
    """One step of every run of an LPV batch loop: the sampled ``lam (R, J)``, ``w (R, n)``,
    ``v (R, p)``, the output ``y (R, p)``, the next state ``x_next`` and estimate
    ``xhat_next (R, n)``."""

    lam: np.ndarray
    w: np.ndarray
    v: np.ndarray
    y: np.ndarray
    x_next: np.ndarray
    xhat_next: np.ndarray


def _lpv_move(step: BatchStep, sampler: Any, rng: np.random.Generator, plant: Any,
              L: np.ndarray) -> _LPVMove:
    """Sample (lam, w, v) of step ``step.k`` and move the plant and the observer.

    y = C(lam) x + v, x+ = A(lam) x + B(lam) u + w (or the ``plant``), and
    xhat+ = A(lam) xhat + B(lam) u + L (y - C(lam) xhat), with x, xhat, u those of ``step``.

    Parameters
    ----------
    step:
        This step's :class:`BatchStep` (what the sampler sees; ``step.model`` a
        :class:`~tubempc.sim.campaign.model.BatchModel`).
    sampler:
        A :class:`BatchSampler`.
    rng:
        The sampler's generator.
    plant:
        ``None`` (the model's LPV dynamics, vectorised) or a plant as in
        :func:`simulate_batch`.
    L:
        The stage's observer gain ``(n, p)``.

    Returns
    -------
    _LPVMove

    Raises
    ------
    DimensionError
        The sampler returns wrong shapes.
    """
    model, x, xhat, u = step.model, step.x, step.xhat, step.u
    lam, w, v = _sample(sampler, step.k, step, rng, x.shape[0], model)
    Al = np.einsum("rj,jab->rab", lam, model.A)
    Bl = np.einsum("rj,jab->rab", lam, model.B)
    Cl = np.einsum("rj,jab->rab", lam, model.C)
    if plant is None:
        y = np.einsum("rab,rb->ra", Cl, x) + v
        x_next = np.einsum("rab,rb->ra", Al, x) + np.einsum("rab,rb->ra", Bl, u) + w
    else:
        y = _plant_output(plant, x, lam, v)
        x_next = _plant_step(plant, x, u, lam, w)
    xhat_next = (np.einsum("rab,rb->ra", Al, xhat) + np.einsum("rab,rb->ra", Bl, u)
                 + (y - np.einsum("rab,rb->ra", Cl, xhat)) @ L.T)
    return _LPVMove(lam=lam, w=w, v=v, y=y, x_next=x_next, xhat_next=xhat_next)


def _tube_margins(stage: Any, step: BatchStep, move: _LPVMove, record: bool
                  ) -> tuple[np.ndarray, dict[str, np.ndarray] | None]:
    """The Theorem 1 margins of a tube loop's step and, with ``record``, its recorded values.

    Parameters
    ----------
    stage:
        The step's :class:`~tubempc.sim.campaign.model.StageArrays` (St, Sb).
    step:
        This step's :class:`BatchStep` (x, xhat, xbar0, ubar0, u, feasible).
    move:
        This step's :class:`_LPVMove` (lam, w, v, y).
    record:
        Whether the loop records trajectories.

    Returns
    -------
    margins : numpy.ndarray
        ``(R, 4)`` depths of x in X, u in U, x - xhat in St, xhat - xbar0 in Sb (positive:
        violated; +inf where the law is infeasible), as :meth:`_Tally.step` reads them.
    recorded : dict or None
        The step's values of the recorded keys but x, xhat and active (margins with the
        positive-holds sign), or ``None`` without ``record``.
    """
    model, x, xhat, xbar0, u = step.model, step.x, step.xhat, step.xbar0, step.u
    xm, um = model.X.margins(x), model.U.margins(u)
    em = stage.St.margins(x - xhat)
    cm = stage.Sb.margins(xhat - xbar0)          # NaN where infeasible: a violation
    margins = np.stack([xm, um, em, np.where(np.isnan(cm), np.inf, cm)], axis=1)
    recorded = None if not record else {
        "xbar": xbar0, "ubar": step.ubar0, "u": u, "y": move.y, "lam": move.lam, "w": move.w,
        "v": move.v, "x_margin": -xm, "u_margin": -um, "estimation_margin": -em,
        "control_margin": -cm, "feasible": step.feasible}
    return margins, recorded


def _batch_arguments(model: Any, x0: Any, xhat0: Any, steps: Any, sampler: Any, plant: Any,
                     tol: Any, rng: Any) -> tuple[np.ndarray, np.ndarray, int, float,
                                                  np.random.Generator]:
    """The checked arguments of a batch loop (both :func:`simulate_batch` and the scheduled
    loop): copies of ``x0 (R, n)`` and ``xhat0 (R, n)``, ``steps``, ``tol`` and a generator."""
    n = model.nx
    x = as_matrix(x0, "x0", (None, n)).copy()
    xhat = as_matrix(xhat0, "xhat0", (x.shape[0], n)).copy()
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise DimensionError(f"steps must be a non-negative integer; got {steps!r}")
    if not callable(getattr(sampler, "sample", None)):
        raise DimensionError(f"sampler must have sample(k, step, rng); got "
                             f"{type(sampler).__name__}")
    if plant is not None:
        _check_plant(plant, model)
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0.0:
        raise DimensionError(f"tol must be finite and >= 0; got {tol}")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    return x, xhat, int(steps), tol, rng


class _Tally:
    """The per-run accounts of a batch loop, the same for every design family: violation
    counts, worst margins, first violation, admissibility, true cost, steps run, the
    ``stop_on_failure`` activity and (``record``) the trajectories; :meth:`result` closes them
    into a :class:`BatchResult`."""

    def __init__(self, x: np.ndarray, xhat: np.ndarray, record: bool) -> None:
        R = x.shape[0]
        self.x_init, self.xhat_init = x.copy(), xhat.copy()
        self.active = np.ones(R, dtype=bool)
        self.n_steps = np.zeros(R, dtype=np.int64)
        self.viol = np.zeros((R, len(CONDITIONS)), dtype=np.int64)
        self.worst = np.full((R, len(MARGIN_CONDITIONS)), -np.inf)
        self.first = np.full(R, -1, dtype=np.int64)
        self.adm = np.full(R, -np.inf)
        self.true_cost = np.zeros(R)
        self.rec: dict[str, list[np.ndarray]] | None = None
        if record:
            self.rec = {key: [] for key in _RECORDED}
            self.rec["x"].append(x.copy())
            self.rec["xhat"].append(xhat.copy())

    def step(self, k: int, model: Any, margins: np.ndarray, feas: np.ndarray, w: np.ndarray,
             v: np.ndarray, x: np.ndarray, u: np.ndarray, x_next: np.ndarray,
             xhat: np.ndarray, xhat_next: np.ndarray, tol: float,
             recorded: dict[str, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
        """Account step ``k`` of the runs still active (``margins (R, 4)`` in the depth sign
        of :data:`MARGIN_CONDITIONS`, ``feas (R,)``), record it, and return the next
        ``(x, xhat)`` (unchanged for runs that stopped); a run infeasible at step k stops after
        it. ``recorded``: this step's values of the recorded keys but x, xhat and active."""
        R = x.shape[0]
        bad = np.concatenate([margins > tol, ~feas[:, None], np.zeros((R, 1), dtype=bool)],
                             axis=1)
        act = self.active
        self.viol[act] += bad[act]
        self.worst[act] = np.maximum(self.worst[act], margins[act])
        newly = act & bad.any(axis=1) & (self.first < 0)
        self.first[newly] = k
        self.adm[act] = np.maximum(self.adm[act],
                                   np.maximum(model.W.margins(w), model.V.margins(v))[act])
        self.true_cost[act] += (_quad(x, model.Q) + _quad(u, model.R))[act]
        self.n_steps[act] += 1
        if self.rec is not None and recorded is not None:
            for key, val in recorded.items():
                self.rec[key].append(val)
            self.rec["active"].append(act.copy())
        x = np.where(act[:, None], x_next, x)
        xhat = np.where(act[:, None], xhat_next, xhat)
        if self.rec is not None:
            self.rec["x"].append(x.copy())
            self.rec["xhat"].append(xhat.copy())
        self.active = act & feas                   # stop_on_failure: the failed step counts
        return x, xhat

    def result(self, model: Any, x: np.ndarray, steps: int, tol: float,
               nominal_cost: np.ndarray) -> BatchResult:
        """The :class:`BatchResult`, with x_in_X measured on the final state of every run too
        (T + 1 states)."""
        R = x.shape[0]
        xm_end = model.X.margins(x)
        bad_end = xm_end > tol
        self.viol[:, 0] += bad_end
        self.worst[:, 0] = np.maximum(self.worst[:, 0], xm_end)
        self.first[bad_end & (self.first < 0)] = self.n_steps[bad_end & (self.first < 0)]
        traj = None
        if self.rec is not None:
            self.rec["x_margin"].append(-xm_end)
            traj = {}
            for key, vals in self.rec.items():
                arr = np.array(vals) if vals else np.zeros((0, R))
                arr.setflags(write=False)
                traj[key] = arr
        return BatchResult(steps=steps, n_steps=self.n_steps, violations=self.viol,
                           worst_margin=-self.worst, first_violation=self.first,
                           admissible_margin=-self.adm, nominal_cost=nominal_cost,
                           true_cost=self.true_cost, x0=self.x_init, xhat0=self.xhat_init,
                           tol=tol, trajectories=traj)


def simulate_batch(design: Any, x0: Any, xhat0: Any, steps: int, sampler: Any, *,
                   rng: np.random.Generator | int | None = None, plant: Any = None,
                   record: bool = False, tol: float = SIM_FLAG_TOL) -> BatchResult:
    """Run R closed loops of the on-line law of docs/theory.md at once and measure Theorem 1.

    At step k (stage i = min(k + 1, N)) for every run r: (xbar_0, ubar_0) = kappa_i(xhat_r),
    u_r = ubar_0 + K_i (xhat_r - xbar_0) (the safe input where infeasible);
    (lam_r, w_r, v_r) from ``sampler``; y_r = C(lam_r) x_r + v_r;
    x_r+ = A(lam_r) x_r + B(lam_r) u_r + w_r (or the ``plant``);
    xhat_r+ = A(lam_r) xhat_r + B(lam_r) u_r + L_i (y_r - C(lam_r) xhat_r).
    Theorem 1 (after Mayne et al. 2006, Automatica 42:1217-1222) is measured as in
    :func:`tubempc.sim.simulate`: x in X, u in U, x - xhat in St_i, xhat - xbar_0 in Sb_i,
    feasibility, the stage schedule.

    Parameters
    ----------
    design:
        A :class:`~tubempc.control.Design` (or a :class:`BatchModel` of one), or a scheduled
        design (or its model): then :func:`~tubempc.sim.campaign.scheduled.
        simulate_scheduled_batch` runs the scheduled loop.
    x0, xhat0:
        Initial states and estimates, ``(R, n)``.
    steps:
        Steps per run (>= 0).
    sampler:
        A :class:`BatchSampler` (:mod:`tubempc.sim.campaign.families`).
    rng:
        Generator or seed for the sampler.
    plant:
        ``None``: the design's own LPV model, vectorised. Else a plant with
        ``step_batch(X, U, LAM, W)``/``output_batch(X, LAM, V)`` or the single-run
        ``step``/``output`` of :class:`tubempc.sim.Plant` (called run by run: batched, not
        vectorised; the nonlinear plants).
    record:
        Keep the full trajectories and per-step margins (memory ~ R * steps).
    tol:
        Flag threshold on the margins (``SIM_FLAG_TOL``).

    Returns
    -------
    BatchResult

    Raises
    ------
    DimensionError
        On malformed arguments or a sampler/plant returning wrong shapes.
    """
    model = design if isinstance(design, (BatchModel, ScheduledBatchModel)) \
        else batch_model(design)
    if getattr(model, "kind", None) == "tracking-tube":
        raise DimensionError("a tracking design's laws take (xhat, r): run it with "
                             "tubempc.sim.campaign.tracking.simulate_tracking_batch and a "
                             "reference signal")
    if isinstance(model, ScheduledBatchModel):
        # the scheduled family chooses u after lam is measured: its own loop
        return simulate_scheduled_batch(model, x0, xhat0, steps, sampler, rng=rng,
                                        plant=plant, record=record, tol=tol)
    n, m = model.nx, model.nu
    x, xhat, steps, tol, rng = _batch_arguments(model, x0, xhat0, steps, sampler, plant, tol,
                                                rng)
    R = x.shape[0]
    tally = _Tally(x, xhat, record)
    nominal_cost = np.zeros(R)
    previous = None
    for k in range(steps):
        if not tally.active.any():
            break
        i = model.stage(k)
        st = model.stages[i - 1]
        Z, feas = evaluate_law(st.law, xhat, n + m)
        xbar0, ubar0 = Z[:, :n], Z[:, n:n + m]
        u = np.where(feas[:, None], ubar0 + (xhat - xbar0) @ st.K.T, model.safe)
        step_info = BatchStep(k=k, model=model, x=x, xhat=xhat, stage=i, xbar0=xbar0,
                              ubar0=ubar0, u=u, feasible=feas, previous=previous)
        move = _lpv_move(step_info, sampler, rng, plant, st.L)
        margins, recorded = _tube_margins(st, step_info, move, tally.rec is not None)
        act = tally.active
        nominal_cost[act] += (_quad(xbar0, model.Q) + _quad(ubar0, model.R))[act]
        x, xhat = tally.step(k, model, margins, feas, move.w, move.v, x, u, move.x_next, xhat,
                             move.xhat_next, tol, recorded)
        previous = (move.lam, move.w, move.v)

    return tally.result(model, x, steps, tol, nominal_cost)
