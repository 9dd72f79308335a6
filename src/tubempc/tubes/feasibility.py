"""Is an estimate a feasible start of a stage's optimisation? (docs/theory.md, "The optimisation")

One LP: does there exist xbar_0, ubar_0..ubar_{n-1} with

    xhat - xbar_0 in Sb_i,  xbar_{t+1} = Abar xbar_t + Bbar ubar_t,
    xbar_t in Xbar_{min(i+t,N)},  ubar_t in Ubar_{min(i+t,N)},  xbar_n in Xf_{min(i+n,N)} ?

The cost does not matter for feasibility; the LP minimises sum |ubar_t| (a 1-norm proxy) only
to return a tidy witness.  This is also the membership test of the domain of attraction
(Figure 4.6 of the report) for the stage-1 problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_scalar, as_vector
from tubempc.errors import SolverError
from tubempc.sets._lp import INFEASIBLE, OPTIMAL, solve_lp

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.systems import LPVSystem
    from tubempc.tubes.sequence import TubeSequence

__all__ = ["StartCheck", "feasible_start", "start_margin"]

#: bound on the margin variable of start_margin (keeps the LP bounded for any input).
_T_BOUND = 1e3


@dataclass(frozen=True)
class StartCheck:
    """Outcome of :func:`feasible_start`: ``feasible``, and a witness trajectory
    ``xbar`` (n+1, nx), ``ubar`` (n, nu) when feasible (None otherwise). Truthy iff feasible."""

    feasible: bool
    xbar: np.ndarray | None
    ubar: np.ndarray | None

    def __bool__(self) -> bool:
        return self.feasible


def feasible_start(tubes: TubeSequence, system: LPVSystem, xhat: ArrayLike, horizon: int,
                   stage: int = 1) -> StartCheck:
    """LP feasibility of the stage-``stage`` problem at ``xhat`` with horizon ``horizon``.

    Parameters
    ----------
    tubes : TubeSequence
    system : LPVSystem
        The system (its nominal model gives the prediction).
    xhat : (n,) array_like
    horizon : int
        Prediction horizon n >= 1.
    stage : int
        The stage i (1-based).
    """
    return _start_lp(tubes, system, xhat, horizon, stage, False)[0]


def start_margin(tubes: TubeSequence, system: LPVSystem, xhat: ArrayLike, horizon: int,
                 stage: int = 1) -> float:
    """Largest t such that the problem stays feasible with every constraint row (normalised)
    tightened by t: >= 0 iff ``xhat`` is a feasible start.  The tube search maximises it (a
    continuous measure of how comfortably a start is feasible, negative when it is not)."""
    return _start_lp(tubes, system, xhat, horizon, stage, True)[1]


def _start_lp(tubes: TubeSequence, system: LPVSystem, xhat: ArrayLike, horizon: int, stage: int,
              with_margin: bool) -> tuple[StartCheck, float]:
    nx, nu = system.nx, system.nu
    xh = as_vector(xhat, "xhat", nx)
    n = int(as_scalar(horizon, "horizon", positive=True))
    N = tubes.n_stages
    Ab, Bb = system.A_nominal, system.B_nominal
    # variables: states, inputs, |u| epigraph variables, and the margin t (last)
    nz = (n + 1) * nx + n * nu + n * nu + 1
    xs = lambda t: slice(t * nx, (t + 1) * nx)  # noqa: E731
    us = lambda t: slice((n + 1) * nx + t * nu, (n + 1) * nx + (t + 1) * nu)  # noqa: E731
    ss = lambda t: slice((n + 1) * nx + n * nu + t * nu,  # noqa: E731
                         (n + 1) * nx + n * nu + (t + 1) * nu)
    A_ub, b_ub, A_eq, b_eq = [], [], [], []

    def add_ub(rows_of: list[tuple[slice, np.ndarray]], rhs: np.ndarray,
               tighten: bool = True) -> None:
        M = np.zeros((len(rhs), nz))
        for sl, blk in rows_of:
            M[:, sl] += blk
        if tighten and with_margin:
            # tighten each row by t times its norm: t is a distance in the row's space
            M[:, -1] = np.linalg.norm(M[:, :-1], axis=1)
        A_ub.append(M)
        b_ub.append(rhs)

    Sb = tubes.stage(stage).control_tube
    # xhat - xbar_0 in Sb:  -A_sb xbar_0 <= b_sb - A_sb xhat
    add_ub([(xs(0), -Sb.A)], Sb.b - Sb.A @ xh, False)  # Sb_1 is small by design: no margin
    for t in range(n):
        st = tubes.stage(min(stage + t, N))
        add_ub([(xs(t), st.state_region.A)], st.state_region.b)
        add_ub([(us(t), st.input_region.A)], st.input_region.b)
        add_ub([(us(t), np.eye(nu)), (ss(t), -np.eye(nu))], np.zeros(nu), False)
        add_ub([(us(t), -np.eye(nu)), (ss(t), -np.eye(nu))], np.zeros(nu), False)
        M = np.zeros((nx, nz))
        M[:, xs(t + 1)] = np.eye(nx)
        M[:, xs(t)] = -Ab
        M[:, us(t)] = -Bb
        A_eq.append(M)
        b_eq.append(np.zeros(nx))
    Xf = tubes.terminal_set_for(stage)
    add_ub([(xs(n), Xf.A)], Xf.b)
    c = np.zeros(nz)
    if with_margin:
        c[-1] = -1.0
        bounds = [(None, None)] * (nz - 1) + [(-_T_BOUND, _T_BOUND)]
    else:
        c[(n + 1) * nx + n * nu:-1] = 1.0
        bounds = [(None, None)] * (nz - 1) + [(0.0, 0.0)]
    res = solve_lp(c, np.vstack(A_ub), np.concatenate(b_ub), bounds, np.vstack(A_eq),
                   np.concatenate(b_eq))
    if res.status == INFEASIBLE:
        return StartCheck(False, None, None), -np.inf
    if res.status != OPTIMAL:
        raise SolverError(f"feasible_start LP is {res.status}", solver="highs",
                          status=res.status)
    z = res.x
    xbar = np.array([z[xs(t)] for t in range(n + 1)])
    ubar = np.array([z[us(t)] for t in range(n)])
    margin = float(z[-1]) if with_margin else 0.0
    ok = margin >= 0.0
    return StartCheck(ok, xbar if ok else None, ubar if ok else None), margin
