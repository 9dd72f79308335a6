"""Robust gain synthesis by LMIs with a common Lyapunov matrix over the vertices.

The report (sec. 3, eqs. 3.4 and 3.9) asks for gains with

    (A_j - L C_j)' P (A_j - L C_j) - P < 0,   (A_j + B_j K)' P (A_j + B_j K) - P < 0,  all j.

We impose the decay-rate form  M_j' P M_j <= rho^2 P  (rho < 1 gives the strict inequalities)
and linearise it the standard way (Boyd, El Ghaoui, Feron, Balakrishnan, *Linear Matrix
Inequalities in System and Control Theory*, SIAM 1994, ch. 5; Kothare, Balakrishnan & Morari,
Automatica 32, 1996):

* feedback: Y = P^-1, Z = K Y, congruence with Y and a Schur complement give
  [[rho^2 Y, (A_j Y + B_j Z)'], [A_j Y + B_j Z, Y]] >= 0;
* observer: G = P L and a Schur complement give
  [[rho^2 P, (P A_j - G C_j)'], [P A_j - G C_j, P]] >= 0.

Both are homogeneous in the Lyapunov variable, so it is normalised (>= I) and any objective is
bounded (FACTS: log-det over homogeneous LMIs is unbounded otherwise).  Solver: Clarabel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_discrete_are

from tubempc._validation import as_matrix, as_scalar
from tubempc._validation import readonly as _ro
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.tolerances import LMI_STRICTNESS

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.systems import LPVSystem
    from tubempc.systems.lpv import StateSpaceLike

__all__ = ["GainResult", "StabilityCertificate", "robust_feedback_gain",
           "robust_observer_gain", "is_robustly_stable", "dlqr", "lyapunov_rate"]

_OK = ("optimal", "optimal_inaccurate")
#: A numeric matrix or a cvxpy matrix expression (both have + and .T).
_Matrix = TypeVar("_Matrix", np.ndarray, cp.Expression)
#: bisection steps for the smallest common-Lyapunov decay rate (resolution 2^-12 of the
#: bracket; the rate reported is that of the final P, computed exactly, not the bracket).
_BISECTION_STEPS = 12
#: small trace term in the min-norm objectives: keeps the Lyapunov variable from drifting
#: to large values the norm bound does not see (the problem stays bounded, Y >= I).
_TRACE_WEIGHT = 1e-3


@dataclass(frozen=True)
class GainResult:
    """A synthesised gain with its certificate.

    Attributes
    ----------
    gain : ndarray
        K (m, n) for ``u = K x`` or L (n, p) for the observer.
    P : ndarray
        Common Lyapunov matrix with ``M_j' P M_j <= rate^2 P`` for every vertex closed loop M_j.
    rate : float
        The decay-rate bound rho the LMIs were solved for.
    status : str
        The SDP solver's status.
    """

    gain: np.ndarray
    P: np.ndarray
    rate: float
    status: str


@dataclass(frozen=True)
class StabilityCertificate:
    """Outcome of :func:`is_robustly_stable`: ``stable``, the certificate ``P`` (or None) and
    the smallest decay rate found (``rate``, ``inf`` when none below ``max_rate``)."""

    stable: bool
    P: np.ndarray | None
    rate: float


def _vertices(system: LPVSystem | None, A: Sequence[ArrayLike] | None,
              B_or_C: Sequence[ArrayLike] | None, attr: str) -> tuple[list, list]:
    if system is not None:
        return list(system.A), list(getattr(system, attr))
    A_l = [as_matrix(a, f"A[{k}]") for k, a in enumerate(A)]
    X_l = [as_matrix(b, f"{attr}[{k}]") for k, b in enumerate(B_or_C)]
    if len(X_l) == 1 and len(A_l) > 1:
        X_l = X_l * len(A_l)
    if len(X_l) != len(A_l):
        raise DimensionError(f"{attr} has {len(X_l)} vertices but A has {len(A_l)}")
    return A_l, X_l



def _solve(prob: cp.Problem, what: str) -> str:
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise InfeasibleDesignError(f"{what}: the SDP solver failed ({exc})",
                                    condition="LMI") from exc
    if prob.status not in _OK:
        raise InfeasibleDesignError(f"{what}: LMIs infeasible (solver status "
                                    f"{prob.status!r})", condition="LMI")
    return str(prob.status)


def _sym(M: _Matrix) -> _Matrix:
    return 0.5 * (M + M.T)


def robust_feedback_gain(system: LPVSystem | None = None, rate: float = 0.99, *,
                         A: Sequence[ArrayLike] | None = None,
                         B: Sequence[ArrayLike] | None = None,
                         objective: str = "min_norm") -> GainResult:
    """State feedback K with (A_j + B_j K)' P (A_j + B_j K) <= rate^2 P for all j (eq. 3.9).

    Parameters
    ----------
    system : LPVSystem, optional
        Source of the vertices (else pass lists ``A``, ``B``).
    rate : float
        Decay-rate bound rho in (0, 1].
    objective : {"min_norm", "feasibility"}
        ``"min_norm"`` minimises a bound on |Z|_2 with Y = P^-1 >= I, hence on |K|_2
        (small gains tighten the input least); ``"feasibility"`` any solution.

    Raises
    ------
    InfeasibleDesignError
        ``condition="LMI"``, with the solver status in the message.
    """
    A_l, B_l = _vertices(system, A, B, "B")
    rate = as_scalar(rate, "rate", positive=True)
    n, m = B_l[0].shape
    Y = cp.Variable((n, n), symmetric=True)
    Z = cp.Variable((m, n))
    status = _decay_problem(Y, [Aj @ Y + Bj @ Z for Aj, Bj in zip(A_l, B_l, strict=True)], Z,
                            rate, objective, f"robust feedback gain at rate {rate}")
    Yv = _sym(Y.value)
    K = Z.value @ np.linalg.inv(Yv)
    P = np.linalg.inv(Yv)
    return GainResult(_ro(K), _ro(_sym(P)), rate, status)


def robust_observer_gain(system: LPVSystem | None = None, rate: float = 0.99, *,
                         A: Sequence[ArrayLike] | None = None,
                         C: Sequence[ArrayLike] | None = None,
                         objective: str = "min_norm") -> GainResult:
    """Observer gain L with (A_j - L C_j)' P (A_j - L C_j) <= rate^2 P for all j (eq. 3.4).

    ``objective="min_norm"`` minimises a bound on |G|_2 with G = P L and P >= I; see
    :func:`robust_feedback_gain` for the rest.
    """
    A_l, C_l = _vertices(system, A, C, "C")
    rate = as_scalar(rate, "rate", positive=True)
    p, n = C_l[0].shape
    P = cp.Variable((n, n), symmetric=True)
    G = cp.Variable((n, p))
    status = _decay_problem(P, [P @ Aj - G @ Cj for Aj, Cj in zip(A_l, C_l, strict=True)], G,
                            rate, objective, f"robust observer gain at rate {rate}")
    Pv = _sym(P.value)
    L = np.linalg.solve(Pv, G.value)
    return GainResult(_ro(L), _ro(Pv), rate, status)


def _decay_problem(X: cp.Variable, maps: list[cp.Expression], gain: cp.Variable, rate: float,
                   objective: str,
                   what: str) -> str:
    """Solve the decay-rate LMIs [[rate^2 X, M_j'], [M_j, X]] > 0 with X >= I (the congruence /
    Schur form of eqs. 3.4 and 3.9: X is Y = P^-1 for feedback, P for the observer, M_j the
    linearised closed-loop maps), minimising a bound on |gain|_2 (plus a small trace of X) or,
    for ``"feasibility"``, trace X. Returns the solver status."""
    if objective not in ("min_norm", "feasibility"):
        raise DimensionError(f"objective must be 'min_norm' or 'feasibility'; got {objective!r}")
    n = X.shape[0]
    cons = [X >> np.eye(n)]
    for M in maps:
        cons.append(_sym(cp.bmat([[rate ** 2 * X, M.T], [M, X]]))
                    >> LMI_STRICTNESS * np.eye(2 * n))
    if objective == "min_norm":
        t = cp.Variable()
        rows, cols = gain.shape
        cons.append(cp.bmat([[t * np.eye(rows), gain], [gain.T, np.eye(cols)]]) >> 0)
        cost = t + _TRACE_WEIGHT * cp.trace(X)
    else:
        cost = cp.trace(X)
    return _solve(cp.Problem(cp.Minimize(cost), cons), what)


def _common_lyapunov(M_list: list[np.ndarray], rate: float) -> np.ndarray | None:
    """P >= I with M_j' P M_j <= rate^2 P - LMI_STRICTNESS I for all j, or None."""
    n = M_list[0].shape[0]
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n)]
    cons += [_sym(rate ** 2 * P - M.T @ P @ M) >> LMI_STRICTNESS * np.eye(n) for M in M_list]
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None
    if prob.status not in _OK:
        return None
    Pv = _sym(P.value)
    # re-check in floating point: the solver's answer is only accepted if it verifies.
    for M in M_list:
        if np.max(np.linalg.eigvalsh(M.T @ Pv @ M - rate ** 2 * Pv)) > 0.0:
            return None
    return Pv


def lyapunov_rate(M: Sequence[ArrayLike], P: ArrayLike) -> float:
    """Smallest rho with M_j' P M_j <= rho^2 P for all j (generalised eigenvalues)."""
    Pm = as_matrix(P, "P")
    Li = np.linalg.inv(np.linalg.cholesky(_sym(Pm)))
    mats = [as_matrix(m, f"M[{k}]", Pm.shape) for k, m in enumerate(M)]
    return float(max(np.sqrt(max(np.max(np.linalg.eigvalsh(Li @ m.T @ Pm @ m @ Li.T)), 0.0))
                     for m in mats))


def is_robustly_stable(M: Sequence[ArrayLike] | ArrayLike, max_rate: float = 1.0
                       ) -> StabilityCertificate:
    """Is there a common P with M_j' P M_j < rho^2 P for all j, rho < max_rate?

    Bisection on rho (12 steps) over [max spectral radius, max_rate), each step an LMI
    feasibility problem; returns the certificate P of the smallest rate found and the rate
    achieved by that P (from generalised eigenvalues, not the bisection bound).

    Parameters
    ----------
    M : list of (n, n) arrays
        Closed-loop vertex matrices, e.g. A_j + B_j K or A_j - L C_j.
    """
    mats = M if isinstance(M, (list, tuple)) else list(np.asarray(M, dtype=float))
    mats = [as_matrix(m, f"M[{k}]") for k, m in enumerate(mats)]
    if not mats:
        raise DimensionError("M must hold at least one matrix")
    for k, m in enumerate(mats):
        if m.shape != (mats[0].shape[0],) * 2:
            raise DimensionError(f"M[{k}] must be square of the common size; got {m.shape}")
    cap = as_scalar(max_rate, "max_rate", positive=True)
    lo = max(float(np.max(np.abs(np.linalg.eigvals(m)))) for m in mats)
    if lo >= cap:
        return StabilityCertificate(False, None, np.inf)
    best = _common_lyapunov(mats, cap * (1.0 - LMI_STRICTNESS))
    if best is None:
        return StabilityCertificate(False, None, np.inf)
    hi = cap
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        P = _common_lyapunov(mats, mid)
        if P is None:
            lo = mid
        else:
            hi, best = mid, P
    return StabilityCertificate(True, _ro(best), lyapunov_rate(mats, best))


def dlqr(*args: ArrayLike | LPVSystem | StateSpaceLike
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete LQR, python-control style: ``dlqr(A, B, Q, R)`` or ``dlqr(sys, Q, R)``.

    ``sys`` may be a StateSpace-like (A, B attributes) or an :class:`LPVSystem` (its nominal
    model).  Returns ``(K, S, E)`` with the python-control sign convention ``u = -K x``: S the
    stabilising solution of the discrete Riccati equation, E the closed-loop eigenvalues.
    (tubempc's own gains use ``u = K x``; :func:`tubempc.tubes.design_tubes` uses ``-K``.)
    """
    if len(args) == 3:
        sys, Q, R = args
        if not hasattr(sys, "A") or isinstance(sys, np.ndarray):
            raise DimensionError("dlqr(sys, Q, R) needs a system object with A, B; got "
                                 f"{type(sys).__name__} (use dlqr(A, B, Q, R) for matrices)")
        A = getattr(sys, "A_nominal", None)
        if A is None:
            A, B = sys.A, sys.B
        else:
            B = sys.B_nominal
    elif len(args) == 4:
        A, B, Q, R = args
    else:
        raise DimensionError(f"dlqr takes (A, B, Q, R) or (sys, Q, R); got {len(args)} "
                             "arguments")
    A = as_matrix(A, "A")
    n = A.shape[0]
    B = as_matrix(B, "B", (n, None))
    Q = as_matrix(Q, "Q", (n, n))
    R = as_matrix(np.atleast_2d(R), "R", (B.shape[1], B.shape[1]))
    S = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    E = np.linalg.eigvals(A - B @ K)
    return K, S, E


def kalman_observer_gain(system: LPVSystem) -> np.ndarray:
    """Steady-state Kalman predictor gain of the nominal model, ``xhat+ = A xhat + B u +
    L (y - C xhat)`` (Anderson & Moore 1979, ch. 4), with the covariances of uniform w and v on
    the boxes that bound W and V (half-width^2 / 3 per coordinate).

    The tube synthesis uses it as a reference observer: the error covariance it minimises is a
    quadratic proxy of the size of the estimation tube St and of the innovation L (C xt + v)
    that feeds the control tube.
    """
    A, C = system.A_nominal, system.C_nominal
    n, p = A.shape[0], C.shape[0]
    hw = 0.5 * (system.W.support(np.eye(n)) + system.W.support(-np.eye(n)))
    hv = 0.5 * (system.V.support(np.eye(p)) + system.V.support(-np.eye(p)))
    # a tiny floor keeps the Riccati equation regular for a flat W or V
    Wc = np.diag(np.maximum(hw, 1e-9) ** 2 / 3.0)
    Vc = np.diag(np.maximum(hv, 1e-9) ** 2 / 3.0)
    P = solve_discrete_are(A.T, C.T, Wc, Vc)
    return A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + Vc)
