"""The bed without the oracle: an offset-free estimator of the equilibrium shift, certified.

docs/theory.md, "Bed without the oracle".  The controller sees the bed temperature only; k_p
and dH (factors theta in the +-20 % box) are unknown.  The equilibrium shift is carried as an
input-equivalent disturbance ``d = -u_ff(theta)`` (K of inlet air): the inlet that holds 70 C
at theta is ``u_s - d``.  With ``u_app`` the applied inlet deviation and ``w`` the inlet
disturbance, the twin's sample map is, exactly,

    x+ = Abar x + Bbar (u_app + w + d) + g(x, u_app + w + d, theta),    d+ = d + delta,
    y  = x_T + v,

with ``g`` the error of the *nominal* model about the theta-equilibrium (kind ``"nominal"`` of
:mod:`tubempc.plants.bed_enclosure`, proven over the region) and ``|delta| <= drift_K`` the
parameter drift per sample (0 for constant parameters; it must be > 0 for a full-dimensional W).
The augmented observer (LTI, nominal model, no lam needed)

    zhat+ = Aa zhat + Ba u_app + L (y - Ca zhat),   Aa = [[Abar, Bbar], [0, 1]],
    Ba = [Bbar; 0],   Ca = [0, 1, 0]

has the exact error dynamics ``zt+ = (Aa - L Ca) zt + [g + Bbar w; delta] - L v``.  This module
builds and certifies the time-indexed estimation tubes St_1 ⊇ X0_err x [d range] ⊇ ... ⊇ St_N
(stationary) of that error, by the same template hand-over / policy-iteration RPI construction
as tubempc.tubes, with every inclusion an LP margin, plus the condition that the input range
the ``g`` bound was proven over covers every stage (R1).  It then bounds the stationary control
tube of the nominal LTI loop (no model-mismatch term: the mismatch lives in g) and the tightened
sets, which decides whether a tube MPC on top of the estimator can exist (:func:`stationary_check`).

With the equilibrium-defect direction E in place of Bbar (:func:`equilibrium_defect`) the
stationary stage of the whole controller is certified (:func:`stationary_offset_free`); its
transient and closed loops on the twin are in :mod:`tubempc.plants.bed_offset_free_loop`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import place_poles

from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants.bed_enclosure import (
    _feedforward_inlet,
    bed_constants,
    bed_equilibrium,
    bed_step_generic,
)
from tubempc.plants.fluidized_bed import DEFAULT_FLUIDIZED_BED
from tubempc.plants.fluidized_bed_lpv import BedDesignModel, BedErrorBound, proven_error_bound
from tubempc.plants.intervals import as_interval, prove_range
from tubempc.sets import Polytope, inclusion_margin
from tubempc.tolerances import BED_TWIN_ROUNDING_ALLOWANCE, CERTIFICATE_MARGIN
from tubempc.tubes._build import (
    inflation_factor,
    lyapunov_directions,
    merge_directions,
    template_directions,
    template_handover,
    template_polytope,
    template_rpi,
)

__all__ = ["OffsetFreeEstimator", "augmented_model", "disturbance_range",
           "design_offset_free_estimator", "StationaryCheck", "stationary_check",
           "equilibrium_defect", "StationaryOffsetFree", "stationary_offset_free",
           "defect_model_error_bound"]

E_T = np.array([0.0, 1.0, 0.0])
E_D = np.array([0.0, 0.0, 1.0])


def augmented_model(model: BedDesignModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Aa (3, 3), Ba (3, 1), Ca (1, 3))`` of the module notes, at the nominal weights."""
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    Aa = np.block([[Ab, Bb], [np.zeros((1, 2)), np.ones((1, 1))]])
    Ba = np.vstack([Bb, [[0.0]]])
    return Aa, Ba, np.array([[0.0, 1.0, 0.0]])


def disturbance_range(model: BedDesignModel) -> tuple[float, float]:
    """Proven range of ``d = -u_ff(theta)`` (K) over the parameter box (interval arithmetic)."""
    c = bed_constants()

    def fun(z: Any) -> list[Any]:
        return [-(_feedforward_inlet(c, model, z[0], z[1]) - model.u_s)]

    res = prove_range(fun, model.box.lower, model.box.upper, rel_tol=1e-3)
    return float(res.lb[0]), float(res.ub[0])


@dataclass(frozen=True)
class OffsetFreeEstimator:
    """A certified estimation-tube sequence of the augmented bed error (module notes).

    Attributes
    ----------
    L : (3, 1) observer gain; poles : its closed-loop poles.
    tubes : St_1..St_N, Polytopes in (x_M, x_T, d) error coordinates.
    d_range : proven (lo, hi) of d; dhat0 : the initial estimate (mid-range).
    g_bound : the proven bound of g over the region (x box, |v| <= v_max, theta box).
    v_max : the input range |u_app + w + d| the bound covers; x_box, u_box, noise_K : the
        region and the noise the design is for.
    certificate : list of (name, stage, margin); all >= CERTIFICATE_MARGIN.
    """

    L: np.ndarray
    poles: tuple[float, ...]
    tubes: tuple[Polytope, ...]
    d_range: tuple[float, float]
    dhat0: float
    g_bound: BedErrorBound
    v_max: float
    x_box: np.ndarray
    u_box: float
    noise_K: float
    certificate: tuple[tuple[str, int, float], ...]

    def bound(self, stage: int, direction: Any) -> float:
        """Support of St_stage along ``direction`` (3,)."""
        return float(self.tubes[min(stage, len(self.tubes)) - 1].support(
            np.asarray(direction, dtype=float)[None])[0])

    @property
    def stationary_T(self) -> float:
        """Largest |x_T - xhat_T| of the stationary tube, K."""
        return max(self.bound(len(self.tubes), E_T), self.bound(len(self.tubes), -E_T))

    @property
    def stationary_d(self) -> float:
        """Largest |d - dhat| of the stationary tube, K of inlet air."""
        return max(self.bound(len(self.tubes), E_D), self.bound(len(self.tubes), -E_D))


#: Relative slack of the g bound's input range over what the stages need, and the rounds of
#: enlarging it (module code): 2 % keeps R1's margin clear of CERTIFICATE_MARGIN.
_V_SLACK = 0.02
_V_ROUNDS = 4


def _d_extent(T: Polytope) -> float:
    """max |dtilde| over a tube."""
    return float(np.max(T.support(np.vstack([E_D, -E_D]))))


def _tubes(M: np.ndarray, L: np.ndarray, D: np.ndarray, X0: Polytope, Wa: Polytope,
           V: Polytope, N: int) -> list[Polytope]:
    """St_1 (X0 inflated), hand-over images St_2..St_{N-1} (inflated), St_N the strictly
    invariant template set above the last hand-over (tubempc.tubes._build's construction)."""
    h0 = X0.support(D)
    tubes = [template_polytope(D, inflation_factor(h0) * h0)]
    common = [(np.eye(3), Wa), (-L, V)]
    for i in range(N - 1):
        h = template_handover([[(M, tubes[i])]], common, D)
        if i + 1 < N - 1:
            tubes.append(template_polytope(D, inflation_factor(h) * h))
        else:
            tubes.append(template_polytope(D, template_rpi([M], [], common, D, h, f"St_{N}")))
    return tubes


def design_offset_free_estimator(model: BedDesignModel, *, poles: Any = (0.55, 0.6, 0.65),
                                 stages: int = 8, x_box: Any = (2.0, 6.0),
                                 u_box: float = 12.0, inlet_K: float = 0.2,
                                 noise_K: float = 0.1, drift_K: float = 0.01,
                                 initial_error: Any = (0.5, 0.2),
                                 initial_d_error: float | None = None) -> OffsetFreeEstimator:
    """Design and certify the estimator's tube sequence (module notes).

    ``initial_d_error``: half-width of the initial |d - dhat0| (default: half the proven range
    of d, i.e. nothing known about theta); a smaller value analyses a later, stationary regime
    (the floor of St_1), as :func:`stationary_check` does.

    Raises
    ------
    DimensionError
        Bad argument shapes or values.
    InfeasibleDesignError
        A certificate margin below CERTIFICATE_MARGIN (condition named: E0, E1, E2, R1).
    """
    xb = np.asarray(x_box, dtype=float).reshape(-1)
    x0 = np.asarray(initial_error, dtype=float).reshape(-1)
    if xb.shape != (2,) or x0.shape != (2,) or np.any(xb <= 0) or np.any(x0 <= 0):
        raise DimensionError(f"x_box and initial_error must be two positive half-widths; got "
                             f"{np.shape(x_box)}, {np.shape(initial_error)}")
    for name, val in (("u_box", u_box), ("noise_K", noise_K), ("drift_K", drift_K)):
        if not (np.isfinite(val) and val > 0):
            raise DimensionError(f"{name} must be a positive finite number; got {val!r}")
    if not (np.isfinite(inlet_K) and inlet_K >= 0):
        raise DimensionError(f"inlet_K must be finite and >= 0; got {inlet_K!r}")
    N = int(stages)
    if N < 2:
        raise DimensionError(f"stages must be >= 2 (transient stages and a stationary one); "
                             f"got {stages!r}")
    Aa, _, Ca = augmented_model(model)
    p = tuple(float(q) for q in np.atleast_1d(poles))
    if len(p) != 3 or any(not (0.0 <= abs(q) < 1.0) for q in p):
        raise DimensionError(f"poles must be three numbers inside the unit disc; got {poles!r}")
    L = place_poles(Aa.T, Ca.T, p).gain_matrix.T
    M = Aa - L @ Ca
    d_lo, d_hi = disturbance_range(model)
    dhat0, d_half = 0.5 * (d_lo + d_hi), 0.5 * (d_hi - d_lo)
    if initial_d_error is not None:
        if not (np.isfinite(initial_d_error) and initial_d_error > 0):
            raise DimensionError(f"initial_d_error must be positive; got {initial_d_error!r}")
        d_half = float(initial_d_error)
    V = Polytope.box([-noise_K], [noise_K])
    S = np.linalg.solve(np.kron(M, M) - np.eye(9), -np.eye(3).ravel()).reshape(3, 3)
    D = merge_directions(template_directions(3), lyapunov_directions(np.linalg.inv(S), 40))
    X0 = Polytope.box(np.r_[-x0, -d_half], np.r_[x0, d_half])
    w_in = np.max(np.abs(model.B[:, :, 0]), axis=0) * inlet_K
    # The g bound must cover |u_app + w + d| = |u + dtilde + w| <= v_max for the largest
    # dtilde of any stage (condition R1), which depends on the tubes, which depend on g: start
    # from stage 1's dtilde and enlarge v_max to the largest stage's, a few rounds.
    v_max = float(u_box + d_half + inlet_K) * (1.0 + _V_SLACK)
    for _ in range(_V_ROUNDS):
        g = proven_error_bound(model, "nominal", -xb, xb, [-v_max], [v_max], rel_tol=0.03)
        Wa = Polytope.box(np.r_[g.lb - w_in, -drift_K], np.r_[g.ub + w_in, drift_K])
        tubes = _tubes(M, L, D, X0, Wa, V, N)
        need = u_box + inlet_K + max(_d_extent(T) for T in tubes)
        if need <= v_max:
            break
        v_max = float(need) * (1.0 + _V_SLACK)
    common = [(np.eye(3), Wa), (-L, V)]
    cert = [("E0", 1, inclusion_margin(tubes[0], X0))]
    for i in range(N):
        nxt = tubes[min(i + 1, N - 1)]
        cert.append(("E1" if i < N - 1 else "E2", i + 1,
                     inclusion_margin(nxt, [(M, tubes[i])] + common)))
    for i in range(N):
        cert.append(("R1", i + 1, v_max - (u_box + _d_extent(tubes[i]) + inlet_K)))
    for name, stage, margin in cert:
        if margin < CERTIFICATE_MARGIN:
            raise InfeasibleDesignError(
                f"offset-free estimator: condition {name} fails at stage {stage} with margin "
                f"{margin:.3g} (< {CERTIFICATE_MARGIN:g}); change the poles or the stages",
                condition=name, margin=margin, stage=stage)
    return OffsetFreeEstimator(L=L, poles=p, tubes=tuple(tubes), d_range=(d_lo, d_hi),
                               dhat0=dhat0, g_bound=g, v_max=v_max, x_box=xb,
                               u_box=float(u_box), noise_K=float(noise_K),
                               certificate=tuple(cert))


@dataclass(frozen=True)
class StationaryCheck:
    """The stationary stage of a tube MPC on top of the estimator (K, K of inlet).

    ``setpoint_bound``: h of Sb_N + St_N,x along ±T (the guaranteed ultimate |T - 70 C|);
    ``x_margin``: smallest margin of Sb_N + St_N,x inside the design box (T1 needs > 0);
    ``u_margin``: u_box - max |K e| over Sb_N (T1 for the input, > 0 needed); ``ok``: both.
    """

    setpoint_bound: float
    x_margin: float
    u_margin: float
    K: np.ndarray

    @property
    def ok(self) -> bool:
        """Whether the stationary tightening leaves room for a nominal trajectory."""
        return self.x_margin > 0.0 and self.u_margin > 0.0


def stationary_check(model: BedDesignModel, est: OffsetFreeEstimator, K: Any) -> StationaryCheck:
    """Stationary control tube Sb_N of ``e+ = (Abar + Bbar K) e + L_x C xt + L_x v`` with xt in
    St_N (LTI: no mismatch term) and the tightening it forces (theory: T1)."""
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    K = np.asarray(K, dtype=float).reshape(1, 2)
    Lx = est.L[:2]
    St = est.tubes[-1]
    Ca = np.array([[0.0, 1.0, 0.0]])
    D = template_directions(2)
    terms = [(Lx @ Ca, St), (Lx, Polytope.box([-est.noise_K], [est.noise_K]))]
    h = template_rpi([Ab + Bb @ K], [], terms, D, np.zeros(len(D)), "Sb_N")
    Sb = template_polytope(D, h)
    # the estimation error's (x_M, x_T) part: the projection of St_N (hull of its vertices)
    Stx = Polytope.from_vertices(St.vertices[:, :2])
    tube = Sb + Stx
    e = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
    sup = tube.support(e)
    xb = est.x_box
    x_margin = float(np.min(np.r_[xb[1] - sup[:2], xb[0] - sup[2:]]))
    u_margin = float(est.u_box - np.max(Sb.support(np.vstack([K, -K]))))
    return StationaryCheck(setpoint_bound=float(max(sup[0], sup[1])), x_margin=x_margin,
                           u_margin=u_margin, K=K)


# ---------------------------------------------- the equilibrium-defect disturbance model
def equilibrium_defect(model: BedDesignModel) -> tuple[np.ndarray, Any]:
    """Direction ``E`` (2,) and the map ``d(theta)`` of the disturbance model
    ``x+ = Abar x + Bbar u + E d`` that reproduces the theta-equilibria (module notes of
    :func:`stationary_offset_free`).

    ``V(theta) = (I - Abar) x_eq(theta) - Bbar u_ff(theta)`` is what a disturbance must supply
    for the nominal model to hold the theta-equilibrium ``(x_eq, u_s + u_ff)`` at rest; E is its
    chord between the extreme corners of the box, ``d(theta) = E' V(theta) / |E|^2``.  Where V
    stays on the line of E (dH alone: x_eq = 0 and E is Bbar's direction) the equilibria are
    reproduced exactly; the rest is part of g, proven.
    """
    c = bed_constants()
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)[:, 0]
    I_A = np.eye(2) - Ab

    def defect(fk: Any, fh: Any) -> list[Any]:
        M_eq, t_in = bed_equilibrium(c, fk, fh)
        xm = M_eq - float(model.x_s[0])
        uff = t_in - model.u_s
        return [xm * float(I_A[r, 0]) - uff * float(Bb[r]) for r in range(2)]

    lo, hi = model.box.lower, model.box.upper
    v_lo = np.array([q.mid for q in defect(as_interval(lo[0]), as_interval(lo[1]))])
    v_hi = np.array([q.mid for q in defect(as_interval(hi[0]), as_interval(hi[1]))])
    E = v_hi - v_lo
    E = E / np.linalg.norm(E) * np.linalg.norm(Bb)  # scaled like Bbar: d in K of inlet air
    scale = E / float(E @ E)

    def d_of_theta(fk: Any, fh: Any) -> Any:
        v = defect(fk, fh)
        return v[0] * float(scale[0]) + v[1] * float(scale[1])

    return E, d_of_theta


_G_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def defect_model_error_bound(model: BedDesignModel, E: np.ndarray, d_of: Any,
                             x_lb: np.ndarray, x_ub: np.ndarray, u_half: float
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Proven box of g = Phi(x_s + x, u_s + u) - x_s - Abar x - Bbar u - E d(theta) over
    x in [x_lb, x_ub], |u| <= u_half and the model's parameter box (memoised)."""
    key = (tuple(np.r_[x_lb, x_ub, u_half]), model.A.tobytes(), model.box.lower.tobytes(),
           model.box.upper.tobytes(), E.tobytes())
    if key in _G_CACHE:
        return _G_CACHE[key]
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    c = bed_constants()
    x_s, u_s = model.x_s, model.u_s

    def g_fun(z: Any) -> list[Any]:
        xM, xT, u, fk, fh = z
        M1, T1 = bed_step_generic(c, fk, fh, xM + float(x_s[0]), xT + float(x_s[1]),
                                  u + u_s, model.dt_s)
        d = d_of(fk, fh)
        return [M1 - float(x_s[0]) - (xM * float(Ab[0, 0]) + xT * float(Ab[0, 1])
                                      + u * float(Bb[0, 0]) + d * float(E[0])),
                T1 - float(x_s[1]) - (xM * float(Ab[1, 0]) + xT * float(Ab[1, 1])
                                      + u * float(Bb[1, 0]) + d * float(E[1]))]

    gr = prove_range(g_fun, np.r_[x_lb, -u_half, model.box.lower],
                     np.r_[x_ub, u_half, model.box.upper], initial_splits=[2, 2, 2, 1, 1],
                     rel_tol=0.03, abs_tol=1e-6)
    out = (gr.lb - BED_TWIN_ROUNDING_ALLOWANCE, gr.ub + BED_TWIN_ROUNDING_ALLOWANCE)
    _G_CACHE[key] = out
    return out


@dataclass(frozen=True)
class StationaryOffsetFree:
    """The stationary stage of the offset-free design (E-disturbance model), certified.

    Attributes
    ----------
    E, L (3, 1), K (1, 2), target (a (2,), b): x_t = a dhat, u_t = b dhat.
    d_range : proven range of d(theta); g_lb, g_ub : proven bound of g over the region.
    St : stationary estimation tube of (x_M, x_T, d) errors; Sb : stationary control tube of
        xi = xhat - a dhat.
    c_M, x_region, u_region, noise_K, inlet_K, drift_K : the region and uncertainty it is for.
    setpoint_bound : guaranteed ultimate |T - 70 C| (K); margins : dict of the conditions
        (E2, C2 invariance; X-region, U-region: the region g was proven on holds the state
        and input; X-phys, U-phys: physical limits); ok : all margins > CERTIFICATE_MARGIN.
    """

    E: np.ndarray
    L: np.ndarray
    K: np.ndarray
    a: np.ndarray
    b: float
    d_range: tuple[float, float]
    g_lb: np.ndarray
    g_ub: np.ndarray
    St: Polytope
    Sb: Polytope
    setpoint_bound: float
    margins: dict
    c_M: float = 0.0
    x_region: tuple[float, float] = (0.0, 0.0)
    u_region: float = 0.0
    noise_K: float = 0.0
    inlet_K: float = 0.0
    drift_K: float = 0.0

    @property
    def ok(self) -> bool:
        """Every stationary condition holds with a margin above CERTIFICATE_MARGIN."""
        return min(self.margins.values()) >= CERTIFICATE_MARGIN


def stationary_offset_free(model: BedDesignModel, *, poles: Any = (0.7, 0.75, 0.8),
                           K: Any = None, x_region: Any = (1.0, 1.5), u_region: float = 12.0,
                           noise_K: float = 0.1, inlet_K: float = 0.2,
                           drift_K: float = 0.01, handover_slack: float = 0.0,
                           monomer_noise: float | None = None) -> StationaryOffsetFree:
    """Certify the stationary stage of the offset-free tube controller without the oracle.

    Plant, exactly: ``x+ = Abar x + Bbar (u + w) + E d(theta) + g(x, u + w, theta)`` with g
    proven over ``|x_M - c_M| <= x_region[0]``, ``|x_T| <= x_region[1]`` (c_M the centre of
    the equilibrium [M] shifts a d) and ``|u + w| <= u_region``.  Observer on (x, d), target
    ``(x_t, u_t) = (a, b) dhat`` (T_t = 0), control ``u = u_t + K (xhat - x_t)``; then
    ``xi = xhat - a dhat`` obeys ``xi+ = (Abar + Bbar K) xi + (L_x - a L_d)(x_T - xhat_T + v)``
    exactly, and ``x = xi + a d + [I, -a] zt``.  Returns every margin; ``ok`` when all hold.
    ``handover_slack``: St_N and Sb_N are the RPI sets scaled by 1 + this (still RPI), room for
    :func:`transient_offset_free` to hand over into.
    ``monomer_noise``: a second, independent measurement y_M = x_M + v_M, |v_M| <= this
    (mol/m3; a gas analyser, :mod:`tubempc.plants.bed_instrumentation`): then Ca has the rows
    e_T and e_M, L is (3, 2) (poles placed on the pair) and V the box of both noises.  The
    transient and the twin loop of :mod:`tubempc.plants.bed_offset_free_loop` are for the
    bed temperature alone.
    """
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    if K is None:
        from tubempc.synthesis import dlqr

        K = -dlqr(Ab, Bb, np.diag([0.01, 1.0]), np.array([[0.1]]))[0]
    K = np.asarray(K, dtype=float).reshape(1, 2)
    E, d_of = equilibrium_defect(model)
    Aa = np.block([[Ab, E[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    Ca = np.array([[0.0, 1.0, 0.0]])
    v_half = [noise_K]
    if monomer_noise is not None:
        if not (np.isfinite(monomer_noise) and monomer_noise > 0):
            raise DimensionError(f"monomer_noise must be positive; got {monomer_noise!r}")
        Ca, v_half = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]), [noise_K, monomer_noise]
    L = place_poles(Aa.T, Ca.T, np.asarray(poles, dtype=float)).gain_matrix.T
    M = Aa - L @ Ca
    # target: (I - Abar) x_t - Bbar u_t = E dhat, T_t = 0
    sol = np.linalg.solve(np.block([[np.eye(2) - Ab, -Bb], [np.array([[0.0, 1.0, 0.0]])]]),
                          np.r_[E, 0.0])
    a, b = sol[:2], float(sol[2])
    dr = prove_range(lambda z: [d_of(z[0], z[1])], model.box.lower, model.box.upper,
                     rel_tol=1e-3)
    d_lo, d_hi = float(dr.lb[0]), float(dr.ub[0])
    xr = np.asarray(x_region, dtype=float)
    c_M = 0.5 * a[0] * (d_lo + d_hi)
    half_M = 0.5 * abs(a[0]) * (d_hi - d_lo)
    x_lb, x_ub = np.array([c_M - xr[0], -xr[1]]), np.array([c_M + xr[0], xr[1]])
    x_s, u_s = model.x_s, model.u_s
    g_lb, g_ub = defect_model_error_bound(model, E, d_of, x_lb, x_ub, u_region)
    w_in = np.abs(Bb[:, 0]) * inlet_K
    Wa = Polytope.box(np.r_[g_lb - w_in, -drift_K], np.r_[g_ub + w_in, drift_K])
    V = Polytope.box(-np.asarray(v_half), np.asarray(v_half))
    S = np.linalg.solve(np.kron(M, M) - np.eye(9), -np.eye(3).ravel()).reshape(3, 3)
    D3 = merge_directions(template_directions(3), lyapunov_directions(np.linalg.inv(S), 40))
    common = [(np.eye(3), Wa), (-L, V)]
    # Scaling an RPI set of a linear map about 0 by 1 + slack keeps it RPI (M (1+e) S + W ⊆
    # (1+e)(M S + W) since 0 ∈ W), with margin ~ slack h_W: room for the transient's reachable
    # sets, which converge to a template fixed point only from above, to hand over into.
    St = template_polytope(D3, (1.0 + handover_slack)
                           * template_rpi([M], [], common, D3, np.zeros(len(D3)), "St_N"))
    G = L[:2] - np.outer(a, L[2])  # (L_x - a L_d), (2, 1)
    D2 = template_directions(2)
    Acl = Ab + Bb @ K
    h_sb = template_rpi([Acl], [], [(G @ Ca, St), (G, V)], D2, np.zeros(len(D2)), "Sb_N")
    Sb = template_polytope(D2, (1.0 + handover_slack) * h_sb)
    P = np.hstack([np.eye(2), -a[:, None]])  # x - (xi + a d) = [I, -a] zt
    margins = {"E2": inclusion_margin(St, [(M, St)] + common),
               "C2": inclusion_margin(Sb, [(Acl, Sb), (G @ Ca, St), (G, V)])}
    dirs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    ext = Sb.support(dirs) + St.support(dirs @ P)
    # x_M ranges over a d (d in its range) about c_M: half_M on either side
    room = np.array([xr[0] - half_M, xr[0] - half_M, xr[1], xr[1]])
    margins["X-region"] = float(np.min(room - ext))
    dt = float(np.max(St.support(np.vstack([E_D, -E_D]))))
    u_ext = (max(abs(b * d_lo), abs(b * d_hi)) + abs(b) * dt
             + float(np.max(Sb.support(np.vstack([K, -K])))) + inlet_K)
    margins["U-region"] = float(u_region - u_ext)
    p = DEFAULT_FLUIDIZED_BED
    margins["X-phys"] = float(p.bed_safe_limit_K - x_s[1] - ext[2])
    margins["U-phys"] = float(min(p.inlet_max_K - u_s, u_s - p.ambient_K) - u_ext)
    return StationaryOffsetFree(E=E, L=L, K=K, a=a, b=b, d_range=(d_lo, d_hi), g_lb=g_lb,
                                g_ub=g_ub, St=St, Sb=Sb,
                                setpoint_bound=float(max(ext[2], ext[3])), margins=margins,
                                c_M=float(c_M), x_region=(float(xr[0]), float(xr[1])),
                                u_region=float(u_region), noise_K=float(noise_K),
                                inlet_K=float(inlet_K), drift_K=float(drift_K))
