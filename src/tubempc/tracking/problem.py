"""The stage problem of tube MPC for tracking as an mpQP in (xhat, r).

Limon et al. (2008, Automatica 44, eq. (6)) with the artificial steady state
(xs, us) = M_theta theta as a decision, on the tubes of docs/theory.md (Limon et al. 2010,
J. Process Control 20:248-260, for the tube version). Decision
z = (xbar_0, ubar_0, ..., ubar_{n-1}, theta); parameter p = (xhat, r):

    min  sum_{t<n} 1/2 (|xbar_t - Mx theta|_Q^2 + |ubar_t - Mu theta|_R^2)
         + 1/2 |xbar_n - Mx theta|_P^2 + 1/2 |G theta - r|_T^2
    s.t. xhat - xbar_0 in Sb_i,   xbar_{t+1} = Abar xbar_t + Bbar ubar_t,
         xbar_t in Xbar_{min(i+t,N)},   ubar_t in Ubar_{min(i+t,N)},
         xbar_n - Mx theta in Delta,   theta in Theta_s.

r enters only the linear cost term: the feasible set does not depend on the reference, which
is the whole of the recursive-feasibility argument under reference jumps (docs/theory.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tubempc.control.design import parameter_box, stage_indices
from tubempc.control.design import shrunk as shrunk
from tubempc.mpqp import MPQP
from tubempc.sets import Polytope

from .steady import SteadyStateMap

__all__ = ["tracking_stage_problem", "shrunk", "output_rows", "parameter_set"]


def output_rows(nx: int, nu: int, n_theta: int, horizon: int) -> np.ndarray:
    """Indices of (xbar_0, ubar_0, theta) in z: what the on-line law needs and logs."""
    nz = nx + horizon * nu + n_theta
    return np.concatenate([np.arange(nx + nu), np.arange(nz - n_theta, nz)])


def parameter_set(state_region: Polytope, control_tube: Polytope,
                  reference_range: Polytope) -> Polytope:
    """Box of xhat (Xbar_i + Sb_i: every estimate the stage accepts) times the reference
    range: the parameter set of the mpQP."""
    box = parameter_box(state_region, control_tube)
    n, nr = state_region.dim, reference_range.dim
    A = np.block([[np.asarray(box.A), np.zeros((2 * n, nr))],
                  [np.zeros((reference_range.A.shape[0], n)), reference_range.A]])
    return Polytope(A, np.concatenate([box.b, reference_range.b]))


def tracking_stage_problem(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                           P_f: np.ndarray, T: np.ndarray, ss: SteadyStateMap,
                           stages: Sequence[Any], delta_posed: Polytope,
                           theta_set: Polytope, reference_range: Polytope, horizon: int,
                           stage: int) -> MPQP:
    """The stage-``stage`` (1-based) tracking problem as an :class:`~tubempc.mpqp.MPQP`.

    ``stages`` carry ``state_region``, ``input_region`` (already shrunk by the tube design)
    and ``control_tube`` (shrunk here); ``delta_posed`` is Delta shrunk by CONSTRAINT_SHRINK.
    """
    index = stage_indices(len(stages), horizon, stage)
    nx, nu = B.shape
    nth, n = ss.n_theta, int(horizon)
    nz = nx + n * nu + nth
    # z-selectors: xbar_t = Gx[t] z, ubar_t = Gu[t] z, theta = Gt z
    Gx = [np.zeros((nx, nz))]
    Gx[0][:, :nx] = np.eye(nx)
    Gu = []
    for t in range(n):
        S = np.zeros((nu, nz))
        S[:, nx + t * nu:nx + (t + 1) * nu] = np.eye(nu)
        Gu.append(S)
        Gx.append(A @ Gx[t] + B @ S)
    Gt = np.zeros((nth, nz))
    Gt[:, nz - nth:] = np.eye(nth)
    Dx = [G - ss.Mx @ Gt for G in Gx]
    Du = [G - ss.Mu @ Gt for G in Gu]
    Dy = ss.G @ Gt
    H = sum(Dx[t].T @ Q @ Dx[t] + Du[t].T @ R @ Du[t] for t in range(n))
    H = H + Dx[n].T @ P_f @ Dx[n] + Dy.T @ T @ Dy
    H = 0.5 * (H + H.T)
    nr = ss.n_reference
    F = np.hstack([np.zeros((nz, nx)), -Dy.T @ T])
    rows_A: list[np.ndarray] = []
    rows_b: list[np.ndarray] = []
    rows_B: list[np.ndarray] = []

    def add(P: Polytope, M: np.ndarray) -> None:
        rows_A.append(np.asarray(P.A) @ M)
        rows_b.append(np.asarray(P.b, dtype=float))
        rows_B.append(np.zeros((P.A.shape[0], nx + nr)))

    for t in range(n):
        st = stages[index[t]]
        add(st.state_region, Gx[t])
        add(st.input_region, Gu[t])
    add(delta_posed, Dx[n])
    add(theta_set, Gt)
    Sb = shrunk(stages[stage - 1].control_tube)
    # xhat - xbar_0 in Sb:  -A_S xbar_0 <= b_S - A_S xhat
    rows_A.append(-np.asarray(Sb.A) @ Gx[0])
    rows_b.append(np.asarray(Sb.b, dtype=float))
    rows_B.append(np.hstack([-np.asarray(Sb.A), np.zeros((Sb.A.shape[0], nr))]))
    st = stages[stage - 1]
    Theta = parameter_set(st.state_region, st.control_tube, reference_range)
    return MPQP(H, np.zeros(nz), F, np.vstack(rows_A), np.concatenate(rows_b),
                np.vstack(rows_B), Theta)
