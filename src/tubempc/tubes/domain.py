"""A cheap inner measure of the domain of attraction, for the tube synthesis to maximise.

The domain of attraction of stage 1 (the report's Figure 4.6) is the set of estimates xhat for
which the stage-1 problem of docs/theory.md is feasible:

    exists xbar_0, ubar_0..ubar_{n-1}:  xhat - xbar_0 in Sb_1,  xbar_{t+1} = Abar xbar_t + Bbar
    ubar_t,  xbar_t in Xbar_{min(1+t,N)},  ubar_t in Ubar_{min(1+t,N)},  xbar_n in Xf.

It is the projection of a polyhedron, hence convex, and it holds the origin. Its exact form comes
from the explicit law (an mpQP solve, :meth:`tubempc.control.Design.domain_of_attraction`), far
too costly inside a search. Here, one LP per direction d_k finds the largest t_k with t_k d_k in
the domain; by convexity the hull of the points t_k d_k lies inside the domain, so its volume is
a *lower bound* of the domain's volume that grows with it, at the price of a few LPs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from tubempc.errors import SolverError
from tubempc.sets._lp import INFEASIBLE, OPTIMAL, solve_lp
from tubempc.tubes._build import sphere_directions

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.systems import LPVSystem
    from tubempc.tubes.sequence import TubeSequence

__all__ = ["domain_directions", "domain_extents", "inner_domain_volume"]

#: bound on the extent variable t (keeps every LP bounded whatever the sets).
_T_BOUND = 1e6
#: directions of the inner measure in 2-D and 3-D (the {-1, 0, 1}^n points above).
_DIRECTIONS = {1: 2, 2: 16, 3: 26}


def domain_directions(n: int) -> np.ndarray:
    """The unit directions of :func:`inner_domain_volume` in R^n."""
    return sphere_directions(n, _DIRECTIONS.get(n, 0))


def _stage_lp(seq: TubeSequence, system: LPVSystem, horizon: int) -> tuple:
    """Rows (A_ub, b_ub, A_eq) of the stage-1 feasibility LP in z = (xbar, ubar) plus a last
    column for t, with the Sb_1 rows (which hold xhat = t d) returned apart."""
    nx, nu = system.nx, system.nu
    n = int(horizon)
    N = seq.n_stages
    nz = (n + 1) * nx + n * nu + 1
    Ab, Bb = system.A_nominal, system.B_nominal
    rows, rhs, eq = [], [], []

    def block(col: int, M: np.ndarray, b: np.ndarray) -> None:
        R = np.zeros((M.shape[0], nz))
        R[:, col:col + M.shape[1]] = M
        rows.append(R)
        rhs.append(b)

    for t in range(n):
        st = seq.stage(min(1 + t, N))
        block(t * nx, st.state_region.A, st.state_region.b)
        block((n + 1) * nx + t * nu, st.input_region.A, st.input_region.b)
        E = np.zeros((nx, nz))
        E[:, (t + 1) * nx:(t + 2) * nx] = np.eye(nx)
        E[:, t * nx:(t + 1) * nx] = -Ab
        E[:, (n + 1) * nx + t * nu:(n + 1) * nx + (t + 1) * nu] = -Bb
        eq.append(E)
    Xf = seq.terminal_set_for(1)
    block(n * nx, Xf.A, Xf.b)
    Sb = seq.stage(1).control_tube
    S = np.zeros((Sb.A.shape[0], nz))
    S[:, :nx] = -Sb.A
    return np.vstack(rows), np.concatenate(rhs), np.vstack(eq), S, Sb, nz


def domain_extents(seq: TubeSequence, system: LPVSystem, horizon: int,
                   directions: np.ndarray | None = None) -> np.ndarray:
    """t_k = max {t >= 0 : t d_k is a feasible start of stage 1}, one LP per direction
    (0 where even the origin is infeasible)."""
    D = domain_directions(system.nx) if directions is None else np.asarray(directions, float)
    A_ub, b_ub, A_eq, S, Sb, nz = _stage_lp(seq, system, horizon)
    c = np.zeros(nz)
    c[-1] = -1.0
    bounds = [(None, None)] * (nz - 1) + [(0.0, _T_BOUND)]
    out = np.zeros(len(D))
    for k, d in enumerate(D):
        Sk = S.copy()
        Sk[:, -1] = Sb.A @ d  # Sb.A (t d - xbar_0) <= Sb.b
        res = solve_lp(c, np.vstack([A_ub, Sk]), np.concatenate([b_ub, Sb.b]), bounds,
                       A_eq, np.zeros(A_eq.shape[0]))
        if res.status == INFEASIBLE:
            out[k] = 0.0
        elif res.status != OPTIMAL:
            raise SolverError(f"domain extent LP is {res.status} in direction {d.tolist()}",
                              solver="highs", status=res.status)
        else:
            out[k] = float(res.x[-1])
    return out


def inner_domain_volume(seq: TubeSequence, system: LPVSystem, horizon: int,
                        directions: np.ndarray | None = None) -> float:
    """Volume (area in 2-D) of the hull of the extreme points t_k d_k: a lower bound of the
    domain of attraction's measure (module notes); 0 when the hull is flat."""
    D = domain_directions(system.nx) if directions is None else np.asarray(directions, float)
    t = domain_extents(seq, system, horizon, D)
    pts = t[:, None] * D
    if system.nx == 1:
        return float(np.max(pts) - np.min(pts))
    try:
        return float(ConvexHull(pts).volume)
    except (QhullError, ValueError):
        return 0.0
