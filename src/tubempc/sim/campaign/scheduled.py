"""Campaigns of scheduled designs: the scheduled closed loop vectorised over runs.

The scheduled family (docs/theory.md, "Scheduled tubes"; :mod:`tubempc.scheduled`) chooses its
input after it measures lam and the innovation, so the batch loop of
:func:`tubempc.sim.campaign.simulate_batch` (u from xhat alone) does not fit it. Here, at step k
(stage i = min(k + 1, N), the same for every run) for every run r:

    nu_r = y_r - C(lam_r) xhat_r,   p_rj = A_j xhat_r + L_j nu_r   (R x J points)
    u_rj = kappa_i(p_rj)   (one vectorised point location of the stage law for all R J points)
    u_r  = sum_j lam_rj u_rj  (the safe input if any p_rj lies outside the law's domain)
    xhat_r+ = A(lam_r) xhat_r + B u_r + L(lam_r) nu_r,   x_r+ = A(lam_r) x_r + B u_r + w_r

and the conditions of the family's theorem are measured as :func:`tubempc.sim.simulate` measures
them for a :class:`~tubempc.scheduled.ScheduledController`: x in X, u in U, x - xhat in St_i,
xhat in D_i (the controller records xbar = 0, so the control-tube check is xhat - 0 in D_i),
feasibility and the stage schedule. The family has no nominal trajectory: the batch's nominal
cost is NaN (the summary reports it as undefined). The tests check that this loop and
:func:`tubempc.sim.simulate` agree on the same (lam, w, v) sequences, and that
:class:`BatchAdversarial`'s scheduled rule (:func:`scheduled_adversary_choice`) picks what
:class:`tubempc.scheduled.adversary.ScheduledAdversary` picks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.sim._sets import HRep, hrep
from tubempc.sim.campaign.model import _require, _ro, _shared_arrays, _StageClock, evaluate_law
from tubempc.tolerances import SIM_FLAG_TOL

__all__ = ["ScheduledBatchModel", "ScheduledStageArrays", "scheduled_batch_model",
           "simulate_scheduled_batch", "scheduled_adversary_choice", "KIND"]

#: The design kind this module runs (tubempc.scheduled.KIND_SCHEDULED).
KIND = "scheduled-tube"


@dataclass(frozen=True)
class ScheduledStageArrays:
    """Stage i: its estimation tube St_i, its set D_i (normalised) and its explicit law."""

    St: HRep
    D: HRep
    law: Any


@dataclass(frozen=True)
class ScheduledBatchModel(_StageClock):
    """What the vectorised scheduled loop reads from a scheduled design (arrays read-only).

    ``A (J, n, n)``, ``C (J, p, n)`` the vertices, ``B (n, m)`` the common input matrix,
    ``L (J, n, p)`` the per-vertex observer gains; the rest as
    :class:`~tubempc.sim.campaign.model.BatchModel`.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    X: HRep
    U: HRep
    W: HRep
    V: HRep
    W_vertices: np.ndarray
    V_vertices: np.ndarray
    stages: tuple[ScheduledStageArrays, ...]
    safe: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    initial_error: Any
    design: Any
    kind: str = KIND

    @property
    def nu(self) -> int:
        return int(self.B.shape[1])

    @property
    def start_set(self) -> Any:
        """D_1, the set the initial estimates are drawn from (the theorem's start)."""
        return self.design.stages[0].domain


def scheduled_batch_model(design: Any) -> ScheduledBatchModel:
    """Read the arrays of a :class:`~tubempc.scheduled.ScheduledDesign`.

    Raises
    ------
    DimensionError
        If ``design`` is not a scheduled design or its shapes do not fit.
    """
    _require(design, ("system", "stages", "observer_gains", "safe_input", "Q", "R",
                      "initial_error"), "scheduled tubempc design")
    sysm = design.system
    A, B, C = (_ro(getattr(sysm, m)) for m in ("A", "B", "C"))
    n, m, p, J = A.shape[1], B.shape[2], C.shape[1], A.shape[0]
    L = _ro(design.observer_gains)
    if L.shape != (J, n, p):
        raise DimensionError(f"design.observer_gains must be ({J}, {n}, {p}); got {L.shape}")
    shared = _shared_arrays(design, n, m, p)
    stages = tuple(ScheduledStageArrays(
        St=hrep(st.estimation_tube, f"stages[{i}].estimation_tube", n),
        D=hrep(st.domain, f"stages[{i}].domain", n), law=st.law)
        for i, st in enumerate(design.stages))
    return ScheduledBatchModel(A=A, B=_ro(B[0]), C=C, L=L, stages=stages, **shared)


def _vertex_inputs(model: ScheduledBatchModel, stage: int, points: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """kappa_stage at points ``(..., n)``: inputs ``(..., m)`` (NaN outside the law's domain)
    and feasibility ``(...)``, in one vectorised point location."""
    shape = points.shape[:-1]
    Z, feas = evaluate_law(model.stages[stage - 1].law, points.reshape(-1, model.nx),
                           model.nu)
    return Z.reshape(*shape, model.nu), feas.reshape(shape)


def simulate_scheduled_batch(model: ScheduledBatchModel, x0: Any, xhat0: Any, steps: int,
                             sampler: Any, *, rng: Any = None, plant: Any = None,
                             record: bool = False, tol: float = SIM_FLAG_TOL) -> Any:
    """R closed loops of a scheduled design at once (module docstring); the arguments and the
    result are those of :func:`tubempc.sim.campaign.simulate_batch`, which calls this for a
    scheduled design. The samplers see ``BatchStep.u`` and ``ubar0`` as NaN and ``xbar0`` as
    0: the input is chosen after lam is measured, so it is not known when they pick."""
    from tubempc.sim.campaign.vectorized import (
        BatchStep,
        _batch_arguments,
        _plant_output,
        _plant_step,
        _sample,
        _Tally,
    )

    n, m = model.nx, model.nu
    x, xhat, steps, tol, rng = _batch_arguments(model, x0, xhat0, steps, sampler, plant, tol,
                                                rng)
    R = x.shape[0]
    tally = _Tally(x, xhat, record)
    previous = None
    zeros_x, nan_u = np.zeros((R, n)), np.full((R, m), np.nan)
    for k in range(steps):
        if not tally.active.any():
            break
        i = model.stage(k)
        st = model.stages[i - 1]
        step_info = BatchStep(k=k, model=model, x=x, xhat=xhat, stage=i, xbar0=zeros_x,
                              ubar0=nan_u, u=nan_u, feasible=np.ones(R, dtype=bool),
                              previous=previous)
        lam, w, v = _sample(sampler, k, step_info, rng, R, model)
        Al = np.einsum("rj,jab->rab", lam, model.A)
        Cl = np.einsum("rj,jab->rab", lam, model.C)
        Ll = np.einsum("rj,jab->rab", lam, model.L)
        y = np.einsum("rab,rb->ra", Cl, x) + v if plant is None \
            else _plant_output(plant, x, lam, v)
        nu = y - np.einsum("rab,rb->ra", Cl, xhat)
        points = (np.einsum("jab,rb->rja", model.A, xhat)
                  + np.einsum("jap,rp->rja", model.L, nu))             # (R, J, n)
        Uj, feas_j = _vertex_inputs(model, i, points)
        feas = feas_j.all(axis=1)
        u = np.where(feas[:, None], np.einsum("rj,rjm->rm", lam, np.nan_to_num(Uj)),
                     model.safe)
        x_next = np.einsum("rab,rb->ra", Al, x) + u @ model.B.T + w if plant is None \
            else _plant_step(plant, x, u, lam, w)
        xhat_next = (np.einsum("rab,rb->ra", Al, xhat) + u @ model.B.T
                     + np.einsum("rab,rb->ra", Ll, nu))

        xm, um = model.X.margins(x), model.U.margins(u)
        em = st.St.margins(x - xhat)
        cm = np.where(feas, st.D.margins(xhat), np.inf)  # no law value: a violation
        margins = np.stack([xm, um, em, cm], axis=1)
        recorded = None if tally.rec is None else {
            "xbar": np.where(feas[:, None], zeros_x, np.nan),
            "ubar": np.where(feas[:, None], u, np.nan), "u": u, "y": y, "lam": lam, "w": w,
            "v": v, "x_margin": -xm, "u_margin": -um, "estimation_margin": -em,
            "control_margin": np.where(feas, -cm, np.nan), "feasible": feas}
        x, xhat = tally.step(k, model, margins, feas, w, v, x, u, x_next, xhat, xhat_next, tol,
                             recorded)
        previous = (lam, w, v)

    return tally.result(model, x, steps, tol, np.full(R, np.nan))


def scheduled_adversary_choice(k: int, step: Any) -> tuple[np.ndarray, np.ndarray,
                                                           np.ndarray, np.ndarray]:
    """The rule of :class:`tubempc.scheduled.adversary.ScheduledAdversary` for every run:
    ``(lam (R, J), w (R, n), v (R, p), value (R,))``.

    Over every simplex vertex j, V vertex v and W vertex w (in that loop order, first maximum
    kept, as the scalar rule), the value is the larger of the normalised depth of the next
    estimate xhat+ = p + B kappa_i(p), p = A_j xhat + L_j (C_j xt + v) (the safe input where
    p is outside the law's domain), in D_{i'} and of the next error
    (A_j - L_j C_j) xt + w - L_j v in St_{i'}, i' = min(k + 2, N).
    """
    m = step.model
    i, i_next = m.stage(k), m.stage(k + 1)
    nxt = m.stages[i_next - 1]
    R, J = step.x.shape[0], m.J
    Wv, Vv = m.W_vertices, m.V_vertices
    xt = step.x - step.xhat
    Cxt = np.einsum("jpb,rb->rjp", m.C, xt)                                   # (R, J, p)
    LCxt = np.einsum("jap,rjp->rja", m.L, Cxt)                                # (R, J, n)
    LV = np.einsum("jap,vp->jva", m.L, Vv)                                    # (J, nV, n)
    Axh = np.einsum("jab,rb->rja", m.A, step.xhat)                            # (R, J, n)
    points = (Axh + LCxt)[:, :, None, :] + LV[None]                           # (R, J, nV, n)
    Uj, feas = _vertex_inputs(m, i, points)
    Uj = np.where(feas[..., None], Uj, m.safe)
    xhat_next = points + Uj @ m.B.T
    ctrl = nxt.D.margins(xhat_next.reshape(-1, m.nx)).reshape(R, J, Vv.shape[0])  # (R,J,nV)
    # row q of St at (j, v, w): a_q'((A_j - L_j C_j) xt) - a_q' L_j v + a_q' w - b_q, each
    # term projected on the rows once (the inner dimension n is tiny; sums are cheaper)
    H, h = nxt.St.A, nxt.St.b
    base = ((np.einsum("jab,rb->rja", m.A, xt) - LCxt).reshape(-1, m.nx) @ H.T
            - h).reshape(R, J, -1)                                            # (R, J, q)
    est = np.max(base[:, :, None, None, :] - (LV @ H.T)[None, :, :, None, :]
                 + (Wv @ H.T)[None, None, None, :, :], axis=-1)               # (R, J, nV, nW)
    value = np.maximum(ctrl[..., None], est).reshape(R, -1)
    best = np.argmax(value, axis=1)
    j, b, a = np.unravel_index(best, (J, Vv.shape[0], Wv.shape[0]))
    lam = np.zeros((R, J))
    lam[np.arange(R), j] = 1.0
    return lam, Wv[a].copy(), Vv[b].copy(), value[np.arange(R), best]
