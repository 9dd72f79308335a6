"""Off-line design of the stage sequence of tubes for given gains and regions (docs/theory.md).

For stages i = 1..N (N = ``stages``), with gains (L_i, K_i) and outer regions R_i given:

* St_1 = X0_err scaled about its centre by 1 + delta; St_{i+1} = the template hull of
  (A_j - L_i C_j) St_i + W + (-L_i V) over the vertices j, scaled by 1 + delta (E1);
  St_N the least strictly-invariant template set above its hand-over (E2).
* Xbar_i = (X ⊖ (Sb_i + St_i)) ∩ R_i and Ubar_i = U ⊖ K_i Sb_i, shrunk (T1).
* Sb_{i+1} = the template hull of (A_j + B_j K_i) Sb_i + D_ij + L_i V, with the mismatch
  D_ij = (A_j - Abar) Xbar_i + (B_j - Bbar) Ubar_i + L_i C_j St_i over the actual Xbar_i (C1);
  Sb_N invariant with the mismatch bounded over the outer region R_N ∩ (X ⊖ St_N) and U,
  which contain Xbar_N and Ubar_N whatever Sb_N is: this breaks the circularity of C2/T1.
* Xf the largest sigma-contractive set of Abar + Bbar K_f inside the shrunk Xbar_m, Ubar_m
  of the stages m whose terminal set a prediction can reach (F1).

Then every condition is certified by LP (:func:`.sequence.certify_sequence`); a margin below
CERTIFICATE_MARGIN raises :class:`~tubempc.errors.InfeasibleDesignError`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_matrix, as_scalar, as_vector
from tubempc._validation import readonly as _ro
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.sets import Polytope, scale_about
from tubempc.sets.certificates import require_all_hold
from tubempc.synthesis import dlqr, is_robustly_stable
from tubempc.synthesis.lmi import _common_lyapunov
from tubempc.tolerances import (
    CERTIFICATE_MARGIN,
    CONSTRAINT_SHRINK,
    LMI_STRICTNESS,
    REDUNDANCY_TOL,
)
from tubempc.tubes._build import (
    contractive_mpi,
    inflation_factor,
    lyapunov_directions,
    merge_directions,
    template_directions,
    template_handover,
    template_polytope,
    template_rpi,
)
from tubempc.tubes.sequence import TubeSequence, TubeStage, certify_sequence

__all__ = ["build_tubes", "design_tubes", "default_region_shape", "mismatch_coordinates",
           "Gains", "Template"]

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.systems import LPVSystem

#: Stage gains as given: one matrix for every stage, a list of one per stage, or an (N, r, c)
#: array.
Gains = ArrayLike | Sequence[ArrayLike]
#: A tube template: the number of directions (2-D) or the unit directions themselves (k, n).
Template = int | ArrayLike

#: Tightening slack of T1 and F1: CONSTRAINT_SHRINK for the QP solver's primal tolerance plus
#: CERTIFICATE_MARGIN, so the certified margin is >= CERTIFICATE_MARGIN even for a point that a
#: solver returns CONSTRAINT_SHRINK outside the set handed to it.
_T1_SLACK = CERTIFICATE_MARGIN + CONSTRAINT_SHRINK
#: Contraction factor of the terminal set (at least this; see contractive_mpi): 1 - 1e-3 gives
#: the invariance certificate a margin of 1e-3 h_Xf >> CERTIFICATE_MARGIN at a negligible loss
#: of size.
_TERMINAL_SIGMA = 0.999
#: default Sb_1 = this fraction of the template hull of W (xbar_0 close to xhat_0 at the start)
_SB1_FRACTION = 0.1



def mismatch_coordinates(system: LPVSystem) -> np.ndarray:
    """Indices k of the states whose column of some A_j - Abar is non-zero (the states the
    model mismatch depends on)."""
    dA = system.A - system.A_nominal[None]
    return np.flatnonzero(np.any(np.abs(dA) > 0.0, axis=(0, 1)))


def default_region_shape(system: LPVSystem) -> Polytope:
    """R(1) = {x : |x_k| <= s_k for the mismatch coordinates k}, s_k the distance from 0 to
    the nearest finite bound of X along ±e_k (1 if X is unbounded both ways).

    R(r) = r R(1) then bounds exactly the states that enter the mismatch, in X's own scale.
    A system without mismatch in A gets the unit box over all states (a bounded region).
    """
    n = system.nx
    ks = mismatch_coordinates(system)
    if ks.size == 0:
        ks = np.arange(n)
    An, bn = system.X.normalised if hasattr(system.X, "normalised") else (system.X.A,
                                                                         system.X.b)
    rows, rhs = [], []
    for k in ks:
        dists = []
        for s in (1.0, -1.0):
            e = np.zeros(n)
            e[k] = s
            col = An @ e
            # distance along s e_k to the nearest constraint a'x <= b with a'e > 0
            with np.errstate(divide="ignore"):
                pos = col > REDUNDANCY_TOL
                t = np.where(pos, bn / np.where(pos, col, 1.0), np.inf)
            dists.append(float(np.min(t)) if t.size else np.inf)
        finite = [d for d in dists if np.isfinite(d)]
        sk = min(finite) if finite else 1.0
        for s in (1.0, -1.0):
            e = np.zeros(n)
            e[k] = s
            rows.append(e)
            rhs.append(sk)
    return Polytope(np.array(rows), np.array(rhs))


def _tighten(P: Polytope, supports: np.ndarray, slack: float) -> tuple[np.ndarray, np.ndarray]:
    An, bn = P.normalised
    return An, bn - supports - slack


def _gain_list(g: Gains, N: int, name: str, shape: tuple[int, int]) -> list[np.ndarray]:
    arr = np.asarray(g, dtype=float) if not isinstance(g, (list, tuple)) else None
    if arr is not None and arr.ndim == 2:
        items = [g] * N
    elif arr is not None and arr.ndim == 3:
        items = list(arr)
    else:
        items = list(g)
    if len(items) != N:
        raise DimensionError(f"{name} must hold {N} gains (one a stage) or one gain; got "
                             f"{len(items)}")
    return [as_matrix(x, f"{name}[{i}]", shape) for i, x in enumerate(items)]


def _lmi_check(mats: list[np.ndarray], what: str, stage: int,
               cache: dict) -> tuple[np.ndarray, float]:
    key = (what, b"".join(m.tobytes() for m in mats))
    if key not in cache:
        cert = is_robustly_stable(mats)
        if not cert.stable:
            raise InfeasibleDesignError(
                f"stage {stage}: the {what} gain has no common Lyapunov matrix over the "
                "vertices (report eq. 3.4/3.9)", condition="LMI-L" if what == "observer"
                else "LMI-K")
        cache[key] = (cert.P, cert.rate)
    return cache[key]


#: directions per Lyapunov-adapted block of the adaptive template, by state dimension.
_ADAPTED_COUNT = {2: 16, 3: 40}


def _adaptive_template(sys: LPVSystem, L: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Axis-and-diagonal rows plus rows adapted to the stationary error dynamics: the common
    Lyapunov functions of A_j - L C_j (St_N) and A_j + B_j K (Sb_N), see
    :func:`._build.lyapunov_directions`. The default template from 3 states on."""
    n, J = sys.nx, sys.n_vertices
    blocks = [template_directions(n)]
    count = _ADAPTED_COUNT.get(n, 0)
    for mats in ([sys.A[j] - L @ sys.C[j] for j in range(J)],
                 [sys.A[j] + sys.B[j] @ K for j in range(J)]):
        cert = _stability(mats)
        if cert is not None:
            blocks.append(lyapunov_directions(cert, count))
    return merge_directions(*blocks)


_STABILITY_CACHE: dict = {}
#: rates rho + f (1 - rho) tried for the Lyapunov matrix of the adaptive template.
_TEMPLATE_RATE_STEPS = (0.1, 0.3, 0.6, 1.0)
_LQR_CACHE: dict = {}


def _terminal_lqr(Ab: np.ndarray, Bb: np.ndarray, Q: np.ndarray,
                  R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dlqr(Abar, Bbar, Q, R) -> (K, P), cached by value (a search builds many sequences of
    one system)."""
    key = b"".join(np.ascontiguousarray(m).tobytes() for m in (Ab, Bb, Q, R))
    if key not in _LQR_CACHE:
        if len(_LQR_CACHE) > 64:
            _LQR_CACHE.clear()
        K, P, _ = dlqr(Ab, Bb, Q, R)
        _LQR_CACHE[key] = (K, P)
    return _LQR_CACHE[key]


def _stability(mats: list[np.ndarray]) -> np.ndarray | None:
    """Common Lyapunov matrix of ``mats`` (cached by value), or None if there is none."""
    key = b"".join(np.ascontiguousarray(m).tobytes() for m in mats)
    if key not in _STABILITY_CACHE:
        if len(_STABILITY_CACHE) > 256:
            _STABILITY_CACHE.clear()
        # any common Lyapunov matrix serves the template; a few LMIs at rates between the
        # spectral radius and 1, not the rate bisection of is_robustly_stable
        rho = max(float(np.max(np.abs(np.linalg.eigvals(m)))) for m in mats)
        P = None
        for frac in _TEMPLATE_RATE_STEPS if rho < 1.0 else ():
            # the slowest rate first: the closer the rate to the true one, the better the
            # ellipsoid fits the dynamics (a fine bisection is not worth its LMIs here)
            P = _common_lyapunov(mats, min(rho + frac * (1.0 - rho), 1.0 - LMI_STRICTNESS))
            if P is not None:
                break
        _STABILITY_CACHE[key] = P
    return _STABILITY_CACHE[key]


def build_tubes(system: LPVSystem, Q: ArrayLike, R: ArrayLike, initial_error: Polytope,
                observer_gains: Gains, feedback_gains: Gains, regions: Sequence[Polytope], *,
                initial_control_error: Polytope | None = None, horizon: int | None = None,
                template: Template | None = None, check_lmi: bool = True,
                mismatch: bool = True,
                parameters: dict | None = None) -> TubeSequence:
    """Build (without certifying) the tube sequence for explicit gains and outer regions.

    Parameters
    ----------
    system : LPVSystem
    Q, R : array_like
        Stage cost weights (n, n), (m, m) for P_f, K_f (DARE of (Abar, Bbar, Q, R)).
    initial_error : Polytope
        X0_err.
    observer_gains, feedback_gains : list of N matrices, or one matrix for all stages
        L_i (n, p) and K_i (m, n).
    regions : list of N Polytopes
        The outer regions R_i.
    initial_control_error : Polytope, optional
        Sb_1 (default: 0.1 times the template hull of W).
    horizon : int, optional
        Prediction horizon n; with n < N - 1 the terminal set must serve several stages.
    template : int or (k, n) array, optional
        Number of template directions (2-D) or the directions themselves (unit rows).
    check_lmi : bool
        Certify every stage's gains by eqs. 3.4/3.9 (common Lyapunov matrix per gain).
    mismatch : bool
        Keep the model-mismatch terms (always, except to show that dropping them is unsound).

    Raises
    ------
    InfeasibleDesignError
        A tightened set is empty or does not hold the origin (condition "T1"), or a gain fails
        its LMI ("LMI-L", "LMI-K").
    """
    sys = system
    n, m, p, J = sys.nx, sys.nu, sys.ny, sys.n_vertices
    Q = as_matrix(Q, "Q", (n, n))
    R = as_matrix(np.atleast_2d(R), "R", (m, m))
    N = len(regions)
    if N < 1:
        raise DimensionError("regions must hold at least one region (one a stage)")
    Ls = _gain_list(observer_gains, N, "observer_gains", (n, p))
    Ks = _gain_list(feedback_gains, N, "feedback_gains", (m, n))
    for i, Rg in enumerate(regions):
        if not isinstance(Rg, Polytope) or Rg.dim != n:
            raise DimensionError(f"regions[{i}] must be a Polytope in R^{n}")
    if not isinstance(initial_error, Polytope) or initial_error.dim != n:
        raise DimensionError(f"initial_error must be a Polytope in R^{n}")
    if isinstance(template, str) or (template is None and n >= 3):
        if template not in (None, "adaptive"):
            raise DimensionError(f"template must be an int, an array of rows or 'adaptive'; "
                                 f"got {template!r}")
        D = _adaptive_template(sys, Ls[-1], Ks[-1])
    elif template is None or np.ndim(template) == 0:
        D = template_directions(n, None if template is None else int(template))
    else:
        D = as_matrix(template, "template", (None, n))
        D = D / np.linalg.norm(D, axis=1, keepdims=True)
    A, B, C = sys.A, sys.B, sys.C
    Ab, Bb = sys.A_nominal, sys.B_nominal
    W, V, X, U = sys.W, sys.V, sys.X, sys.U
    I_n = np.eye(n)
    dA = [A[j] - Ab for j in range(J)] if mismatch else [np.zeros((n, n))] * J
    dB = [B[j] - Bb for j in range(J)] if mismatch else [np.zeros((n, m))] * J
    lmi_cache: dict = {}

    # --- gains' LMI certificates (eqs. 3.4, 3.9), first: an unstable gain has no tubes -----
    lmi = []
    for i in range(N):
        if check_lmi:
            Po, ro = _lmi_check([A[j] - Ls[i] @ C[j] for j in range(J)], "observer", i + 1,
                                lmi_cache)
            Pk, rk = _lmi_check([A[j] + B[j] @ Ks[i] for j in range(J)], "feedback", i + 1,
                                lmi_cache)
            lmi.append((Po, ro, Pk, rk))
        else:
            lmi.append((None, float("nan"), None, float("nan")))

    # --- estimation tubes St_1..St_N (E0, E1, E2) --------------------------------------------
    if N == 1:
        floor = initial_error.support(D)
        St = [template_polytope(D, template_rpi([A[j] - Ls[0] @ C[j] for j in range(J)], [],
                                       [(I_n, W), (-Ls[0], V)], D, floor, "St_1"))]
    else:
        c0 = initial_error.chebyshev()[0]
        An0, bn0 = initial_error.normalised
        f0 = inflation_factor(bn0 - An0 @ c0)
        St = [scale_about(initial_error, c0, f0)]
        for i in range(N - 1):
            h = template_handover([[(A[j] - Ls[i] @ C[j], St[i])] for j in range(J)],
                                  [(I_n, W), (-Ls[i], V)], D)
            if i + 1 < N - 1:
                St.append(template_polytope(D, inflation_factor(h) * h))
            else:
                hSt = template_rpi([A[j] - Ls[-1] @ C[j] for j in range(J)], [],
                                   [(I_n, W), (-Ls[-1], V)], D, h, f"St_{N}")
                St.append(template_polytope(D, hSt))

    # --- control tubes, regions (C1, C2, T1) --------------------------------------------------
    if initial_control_error is None:
        Sb1 = Polytope(D, _SB1_FRACTION * W.support(D))
    else:
        Sb1 = initial_control_error
    Sb: list[Polytope] = [Sb1]
    Xbar: list[Polytope] = []
    Ubar: list[Polytope] = []

    def regions_of(i: int) -> tuple[Polytope, Polytope]:
        Xn, Un = X.normalised[0], U.normalised[0]
        hx = Sb[i].support(Xn) + St[i].support(Xn)
        Ax, bx = _tighten(X, hx, _T1_SLACK)
        Ar, br = regions[i].normalised
        Xb = Polytope(np.vstack([Ax, Ar]), np.concatenate([bx, br - CONSTRAINT_SHRINK]))
        Au, bu = _tighten(U, Sb[i].support(Un @ Ks[i]), _T1_SLACK)
        Ub = Polytope(Au, bu)
        for name, P in (("Xbar", Xb), ("Ubar", Ub)):
            # every region must be non-empty; the stationary ones must also hold the origin
            # (the terminal set lives there); earlier ones only need the nominal trajectory.
            if P.is_empty or (i == N - 1 and not np.all(P.b > 0.0)):
                margin = float(np.min(P.normalised[1])) if P.n_constraints else 0.0
                raise InfeasibleDesignError(
                    f"stage {i + 1}: the tightened set {name}_{i + 1} is empty"
                    + (" or does not hold the origin in its interior" if i == N - 1 else "")
                    + " (T1): the tubes are too large for the constraints", condition="T1",
                    margin=margin, stage=i + 1)
        if not Xb.is_bounded:
            raise InfeasibleDesignError(f"stage {i + 1}: Xbar_{i + 1} is unbounded; the "
                                        "region R_i must bound it", condition="T1",
                                        stage=i + 1)
        return Xb, Ub

    for i in range(N - 1):
        Xb, Ub = regions_of(i)
        Xbar.append(Xb)
        Ubar.append(Ub)
        vt = [[(A[j] + B[j] @ Ks[i], Sb[i]), (dA[j], Xb), (dB[j], Ub), (Ls[i] @ C[j], St[i])]
              for j in range(J)]
        h = template_handover(vt, [(Ls[i], V)], D)
        if i + 1 < N - 1:
            Sb.append(template_polytope(D, inflation_factor(h) * h))
        else:
            Sb.append(None)  # stationary set below
            floorN = h
    if N == 1:
        floorN = np.zeros(len(D))
    # stationary control tube: mismatch over the outer region R_N ∩ (X ⊖ St_N), which holds
    # Xbar_N for every Sb_N containing 0, and over U, which holds Ubar_N.
    XnN, bxN = X.normalised
    outer = Polytope(np.vstack([XnN, regions[-1].normalised[0]]),
                     np.concatenate([bxN - St[-1].support(XnN), regions[-1].normalised[1]]))
    if outer.is_empty:
        raise InfeasibleDesignError(f"stage {N}: R_N ∩ (X ⊖ St_N) is empty", condition="T1",
                                    stage=N)
    vc = [[(dA[j], outer), (dB[j], U), (Ls[-1] @ C[j], St[-1])] for j in range(J)]
    hN = template_rpi([A[j] + B[j] @ Ks[-1] for j in range(J)], vc, [(Ls[-1], V)], D,
                      floorN, f"Sb_{N}")
    # for N = 1 this replaces Sb_1: the baseline's Sb is the RPI set
    Sb[-1] = template_polytope(D, hN)
    Xb, Ub = regions_of(N - 1)
    Xbar.append(Xb)
    Ubar.append(Ub)

    # --- terminal ingredients (F1) ------------------------------------------------------------
    Kf_pc, P_f = _terminal_lqr(Ab, Bb, Q, R)
    K_f = -Kf_pc
    A_K = Ab + Bb @ K_f
    first = N if horizon is None else min(1 + int(horizon), N)
    Hs, gs = [], []
    for mm in range(first, N + 1):
        An, bn = Xbar[mm - 1].normalised
        Hs.append(An)
        gs.append(bn - _T1_SLACK)
        Au, bu = Ubar[mm - 1].normalised
        Hs.append(Au @ K_f)
        gs.append(bu - _T1_SLACK)
    rho = float(np.max(np.abs(np.linalg.eigvals(A_K))))
    sigma = max(_TERMINAL_SIGMA, 0.5 * (1.0 + rho))
    Xf = contractive_mpi(A_K, np.vstack(Hs), np.concatenate(gs), sigma)
    if Xf.is_empty:
        raise InfeasibleDesignError("the terminal set is empty", condition="F1", stage=N)

    stages = [TubeStage(i + 1, _ro(Ls[i]), _ro(Ks[i]), St[i], Sb[i], Xbar[i], Ubar[i],
                        regions[i], *lmi[i]) for i in range(N)]
    return TubeSequence(sys, tuple(stages), initial_error, Xf, _ro(P_f), _ro(K_f), _ro(Q),
                        _ro(R), horizon, _ro(D), dict(parameters or {}))


def _regions_from(system: LPVSystem, N: int, regions: Sequence[Polytope] | None,
                  region_sizes: ArrayLike | None,
                  region_shape: Polytope | None) -> list[Polytope] | None:
    if regions is not None:
        regs = list(regions)
        if len(regs) == 1 and N > 1:
            regs = regs * N
        if len(regs) != N:
            raise DimensionError(f"regions must hold {N} polytopes; got {len(regs)}")
        return regs
    if region_sizes is None:
        return None
    r = as_vector(region_sizes, "region_sizes")
    if r.size == 1 and N > 1:
        r = np.full(N, r[0])
    if r.size != N or np.any(r <= 0):
        raise DimensionError(f"region_sizes must hold {N} positive sizes; got {r}")
    shape = default_region_shape(system) if region_shape is None else region_shape
    return [float(ri) * shape for ri in r]


def design_tubes(system: LPVSystem, Q: ArrayLike, R: ArrayLike, stages: int,
                 initial_error: Polytope, *, observer_gains: Gains | None = None,
                 feedback_gains: Gains | None = None, regions: Sequence[Polytope] | None = None,
                 region_sizes: ArrayLike | None = None, region_shape: Polytope | None = None,
                 initial_control_error: Polytope | None = None, horizon: int | None = None,
                 template: Template | None = None, start: ArrayLike | None = None,
                 starts: ArrayLike | None = None, progress: Callable[[str], None] | None = None,
                 search_options: dict[str, Any] | None = None) -> TubeSequence:
    """Design and certify the tube sequence of docs/theory.md.

    Explicit choices (``observer_gains``, ``feedback_gains``, ``regions`` or ``region_sizes``)
    are used as given; whatever is missing is found by the deterministic structured search of
    :func:`tubempc.tubes.search.search_design` (documented in docs/tubes.md), which aims at
    making ``start`` and ``starts`` (initial estimates xhat_0, optional) feasible starts of
    stage 1 and then at the largest domain of attraction; ``progress`` is called with one line
    of text per synthesis step.
    ``stages=1`` gives the baseline of Mayne et al. (2006): constant gains, St RPI and
    containing X0_err, Sb RPI with the same mismatch bound.

    Returns
    -------
    TubeSequence
        With every certificate margin >= CERTIFICATE_MARGIN.

    Raises
    ------
    InfeasibleDesignError
        If a condition cannot be met or its certificate margin is below CERTIFICATE_MARGIN
        (``condition`` and ``margin`` set).
    """
    N = int(as_scalar(stages, "stages", positive=True))
    regs = _regions_from(system, N, regions, region_sizes, region_shape)
    if observer_gains is None or feedback_gains is None or regs is None:
        from tubempc.tubes.search import search_design  # search builds on this module

        return search_design(system, Q, R, N, initial_error, observer_gains=observer_gains,
                             feedback_gains=feedback_gains, region_sizes=region_sizes,
                             regions=regs, region_shape=region_shape,
                             initial_control_error=initial_control_error, horizon=horizon,
                             template=template, start=start, starts=starts,
                             progress=progress, **(search_options or {}))
    seq = build_tubes(system, Q, R, initial_error, observer_gains, feedback_gains, regs,
                      initial_control_error=initial_control_error, horizon=horizon,
                      template=template,
                      parameters={"region_sizes": None if region_sizes is None
                                  else np.atleast_1d(region_sizes).tolist()})
    check_certificate(seq)
    return seq


def check_certificate(seq: TubeSequence) -> None:
    """Raise InfeasibleDesignError naming the worst failing condition, if any."""
    require_all_hold(certify_sequence(seq), "tube")
