"""The +-2 % noise cases of the bed without the oracle: why the thermocouple alone cannot be
certified, and the instrumentation change that can (a heater-power meter), certified.

docs/theory.md, "Bed without the oracle", subsection "The +-2 % noise cases: instrumentation".

**Present instrumentation** (bed temperature only, |v| <= noise_K): :func:`noise_threshold`
bisects the noise level between a certified and a refused stationary offset-free design
(:func:`tubempc.plants.bed_offset_free.stationary_offset_free`, a small grid of regions and
observer poles), and names the failing condition and its margin on either side.

**Heat-release variant.** In the pilot rig the reaction heat is not chemical: a computer
evaluates ``Q_p = R_p dH V_bed`` and an electrical heater in the bed delivers it (report sec. 3;
:mod:`tubempc.plants.fluidized_bed`).  A power meter on that heater measures ``y_Q = Q_p(x_k,
theta) + v_Q``, ``|v_Q| <= power_noise_W``, a function of the state *and* theta that the
thermocouple does not see.  The bed's heat balance is linear in (T, T_in, Q_p), so with Q_p
held over the sample (ZOH) the twin's sample map of the bed temperature is, exactly,

    x_T+ = a x_T + b (u + w) + c q(x, theta) + r(x, u + w, theta),

``a = exp(-(G + UA) dt / C_bed)``, ``b = (1 - a) G / (G + UA)``, ``c = (1 - a) / (G + UA)``
(``G = mdot c_pg``), ``q = Q_p - Q_s`` and ``r`` the effect of Q_p's change within the
sample, proven by interval arithmetic on the twin's RK4 map over the region.  The parameters
enter only through q, which is measured.  Estimator and law (``l`` the thermocouple gain,
``kappa`` the closed-loop pole):

    That+ = a That + b u + c (y_Q - Q_s) + l (y_T - That),
    u     = ((kappa - a) That - c (y_Q - Q_s)) / b,

so ``e = x_T - That`` and ``xi = That`` obey, exactly,

    e+  = (a - l) e + r + b w - c v_Q - l v_T,      xi+ = kappa xi + l (e + v_T).

The thermocouple noise enters through ``l`` only: a small l makes the worst case of 1.4 K
cheap, where in the offset-free design the same noise drives the equilibrium-shift estimate.
[M] is not estimated: the region's [M] interval is certified invariant under the twin's map
(interval arithmetic) whenever T and u stay in theirs.  The loops on the twin and the rows of
the case-3 table: :mod:`tubempc.plants.bed_instrumentation_loop`.

References: the intervals are robust positively invariant sets of scalar maps (Blanchini &
Miani, *Set-Theoretic Methods in Control*, 2008, ch. 4; Kolmanovsky & Gilbert 1998, Math.
Probl. Eng. 4:317); the offset-free design it is compared with follows Pannocchia & Rawlings
(2003, AIChE J. 49:426); the heat balance of the bed is Kunii & Levenspiel (1991, ch. 11).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants.bed_enclosure import bed_constants, bed_step_generic
from tubempc.plants.bed_offset_free import stationary_offset_free
from tubempc.plants.fluidized_bed import DEFAULT_FLUIDIZED_BED, FluidizedBedPlant
from tubempc.plants.fluidized_bed_lpv import BedDesignModel
from tubempc.plants.intervals import interval_exp, prove_range
from tubempc.sets import Polytope, inclusion_margin
from tubempc.tolerances import BED_TWIN_ROUNDING_ALLOWANCE, CERTIFICATE_MARGIN

__all__ = ["NoiseThreshold", "noise_threshold", "HeatReleaseDesign", "heat_release_design",
           "HeatReleaseTransient", "heat_release_transient", "heat_release_constants",
           "THRESHOLD_REGIONS", "THRESHOLD_POLES"]


# ------------------------------------------------ present instrumentation: the noise threshold
@dataclass(frozen=True)
class NoiseThreshold:
    """Bracket of the largest temperature noise with a certified stationary design.

    ``certified_K`` has a design on the grid (its ``certified_margins``, bound
    ``certified_bound``); ``refused_K`` has none: ``refused_condition`` fails by
    ``refused_margin`` in the grid point where the smallest margin is largest.
    """

    certified_K: float
    refused_K: float
    certified_bound: float
    certified_margins: dict
    refused_condition: str
    refused_margin: float
    evaluations: int


def _best_design(model: BedDesignModel, noise_K: float, regions: Any, poles: Any,
                 inlet_K: float) -> tuple[Any, str, float]:
    """(certified design or None, worst condition, its margin) over the grid."""
    best, best_cond, best_m = None, "", -np.inf
    for reg in regions:
        for p in poles:
            st = stationary_offset_free(model, poles=p, x_region=reg[:2], u_region=reg[2],
                                        noise_K=noise_K, inlet_K=inlet_K)
            cond = min(st.margins, key=st.margins.get)
            if st.margins[cond] > best_m:
                best, best_cond, best_m = st, cond, st.margins[cond]
    return (best if best_m >= CERTIFICATE_MARGIN else None), best_cond, best_m


#: The grid of (x_M half-width, x_T half-width, |u + w| half-width) regions and observer poles
#: the bisection searches (the sweep of docs/cases.md, "Noise and inlet variants").
THRESHOLD_REGIONS: tuple[tuple[float, float, float], ...] = (
    (1.0, 1.5, 12.0), (1.0, 2.5, 12.0), (1.5, 1.5, 12.0), (1.5, 4.0, 16.0))
THRESHOLD_POLES: tuple[tuple[float, float, float], ...] = (
    (0.7, 0.75, 0.8), (0.8, 0.85, 0.9), (0.6, 0.65, 0.7))


def noise_threshold(model: BedDesignModel, certified_K: float, refused_K: float, *,
                    tol_K: float = 0.01, regions: Any = THRESHOLD_REGIONS,
                    poles: Any = THRESHOLD_POLES, inlet_K: float = 0.2) -> NoiseThreshold:
    """Bisect the temperature-noise bound between a certified and a refused design.

    Raises
    ------
    DimensionError
        ``0 < certified_K < refused_K`` and ``tol_K > 0`` violated.
    InfeasibleDesignError
        The bracket's ends are not what they claim (no design at ``certified_K``, or one at
        ``refused_K``).
    """
    if not (0.0 < certified_K < refused_K and tol_K > 0.0):
        raise DimensionError(f"need 0 < certified_K < refused_K and tol_K > 0; got "
                             f"{certified_K!r}, {refused_K!r}, {tol_K!r}")
    ok, _, ok_m = _best_design(model, certified_K, regions, poles, inlet_K)
    bad, bad_c, bad_m = _best_design(model, refused_K, regions, poles, inlet_K)
    if ok is None or bad is not None:
        raise InfeasibleDesignError(
            f"noise_threshold: the bracket is not one (certified_K={certified_K}: best margin "
            f"{ok_m:.3g}; refused_K={refused_K}: best margin {bad_m:.3g})",
            condition="bracket", margin=min(ok_m, -bad_m))
    lo, hi, n = certified_K, refused_K, 2
    while hi - lo > tol_K:
        mid = 0.5 * (lo + hi)
        st, c, mg = _best_design(model, mid, regions, poles, inlet_K)
        n += 1
        if st is not None:
            lo, ok = mid, st
        else:
            hi, bad_c, bad_m = mid, c, mg
    return NoiseThreshold(certified_K=lo, refused_K=hi, certified_bound=ok.setpoint_bound,
                          certified_margins=dict(ok.margins), refused_condition=bad_c,
                          refused_margin=float(bad_m), evaluations=n)


# ---------------------------------------------------------- the heat-release (power-meter) variant
def heat_release_constants(model: BedDesignModel) -> tuple[float, float, float, float]:
    """``(a, b, c, Q_s)`` of the module notes: the ZOH of the bed's linear heat balance at the
    model's sample period, and the nominal heat release at the set point (W)."""
    p = DEFAULT_FLUIDIZED_BED
    G, UA, Cb = p.gas_conductance_W_K, p.loss_conductance_W_K, p.bed_heat_capacity_J_K
    a = float(np.exp(-(G + UA) * model.dt_s / Cb))
    b = (1.0 - a) * G / (G + UA)
    c = (1.0 - a) / (G + UA)
    Qs = float(FluidizedBedPlant(p).heat_release(model.x_s[1], model.x_s[0]))
    return a, b, c, Qs


def _q(c: Any, fk: Any, fh: Any, M: Any, T: Any) -> Any:
    """Q_p(M, T, theta) in any of float, Interval, Jet (bed_enclosure's _rhs, its heat term)."""
    return fk * c.kp_cs * interval_exp(-(c.e_over_r * (1.0 / T))) * M * fh * c.dh_vb


_PROOF_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _proven_maps(model: BedDesignModel, M_range: tuple[float, float], T_half: float,
                 u_half: float) -> tuple[np.ndarray, np.ndarray]:
    """Proven (lb, ub) of (r, q, x_M+) over x_M in M_range, |x_T| <= T_half, |u + w| <=
    u_half and the model's parameter box (memoised); r and x_M+ widened by the twin's
    rounding allowance."""
    key = (M_range, T_half, u_half, model.dt_s, model.box.lower.tobytes(),
           model.box.upper.tobytes())
    if key in _PROOF_CACHE:
        return _PROOF_CACHE[key]
    a, b, cc, Qs = heat_release_constants(model)
    k = bed_constants()
    Ms, Ts, us = float(model.x_s[0]), float(model.x_s[1]), float(model.u_s)

    def fun(z: Any) -> list[Any]:
        xM, xT, uw, fk, fh = z
        M1, T1 = bed_step_generic(k, fk, fh, xM + Ms, xT + Ts, uw + us, model.dt_s)
        q = _q(k, fk, fh, xM + Ms, xT + Ts) - Qs
        return [T1 - Ts - (xT * a + uw * b + q * cc), q, M1 - Ms]

    lo = np.r_[M_range[0], -T_half, -u_half, model.box.lower]
    hi = np.r_[M_range[1], T_half, u_half, model.box.upper]
    res = prove_range(fun, lo, hi, initial_splits=[2, 2, 2, 1, 1], rel_tol=0.03,
                      abs_tol=[1e-4, 1e-2, 1e-4])
    allow = np.array([BED_TWIN_ROUNDING_ALLOWANCE, 0.0, BED_TWIN_ROUNDING_ALLOWANCE])
    out = (res.lb - allow, res.ub + allow)
    _PROOF_CACHE[key] = out
    return out


def _box1(lo: float, hi: float) -> Polytope:
    return Polytope.box([lo], [hi])


@dataclass(frozen=True)
class HeatReleaseDesign:
    """The stationary certificate of the heat-release variant (module notes).

    Attributes
    ----------
    a, b, c, Q_s : the ZOH heat balance and the nominal heat release (W).
    gain_T, kappa : the thermocouple gain l and the closed-loop pole.
    e_set, xi_set : the RPI intervals of e = x_T - That and xi = That, (lo, hi) K.
    r_range, q_range : proven ranges of r (K) and q (W) over the region.
    u_range : the range of the applied inlet deviation u (K).
    M_range, T_half, u_half : the region (x_M interval, |x_T|, |u + w|) of the proofs.
    noise_K, power_noise_W, inlet_K : the uncertainty the design is for.
    setpoint_bound : guaranteed |T - 70 C| in the stationary regime (K).
    margins : E2 (e interval RPI), C2 (xi interval RPI), X-region (T), M-invariant (the
        x_M interval invariant under the twin), U-region, X-phys, U-phys.
    """

    a: float
    b: float
    c: float
    Q_s: float
    gain_T: float
    kappa: float
    e_set: tuple[float, float]
    xi_set: tuple[float, float]
    r_range: tuple[float, float]
    q_range: tuple[float, float]
    u_range: tuple[float, float]
    M_range: tuple[float, float]
    T_half: float
    u_half: float
    noise_K: float
    power_noise_W: float
    inlet_K: float
    setpoint_bound: float
    margins: dict

    @property
    def ok(self) -> bool:
        """Every condition holds with a margin of at least CERTIFICATE_MARGIN."""
        return min(self.margins.values()) >= CERTIFICATE_MARGIN

    def u_of(self, That: float, yQ: float) -> float:
        """The law: u = ((kappa - a) That - c (y_Q - Q_s)) / b."""
        return ((self.kappa - self.a) * That - self.c * (yQ - self.Q_s)) / self.b


def _e_disturbance(r: tuple[float, float], b: float, c: float, w: float, vQ: float,
                   gain_T: float, vT: float) -> tuple[float, float]:
    """Range of r + b w - c v_Q - l v_T, the additive term of the e map."""
    spread = b * w + c * vQ + gain_T * vT
    return float(r[0] - spread), float(r[1] + spread)


def heat_release_design(model: BedDesignModel, *, noise_K: float = 1.4,
                        power_noise_W: float = 3.0, inlet_K: float = 0.2,
                        gain_T: float = 0.02, kappa: float = 0.5, M_range: Any = (-2.0, 2.0),
                        T_half: float = 2.0,
                        u_half: float = 12.0, slack: float = 0.02) -> HeatReleaseDesign:
    """Certify the stationary regime of the heat-release variant (module notes).

    The intervals are the fixed points of the scalar error maps scaled by ``1 + slack``
    (still RPI: ``alpha (1+s) S + W ⊆ (1+s) S`` when 0 ∈ W and 0 <= alpha < 1), each inclusion
    an LP margin; X-region, M-invariant and U-region check that the region the proofs are over
    holds what the certificate needs.

    Raises
    ------
    DimensionError
        A bound not positive, ``0 <= a - l < 1`` or ``0 <= kappa < 1`` violated, a bad region.
    """
    for name, val in (("noise_K", noise_K), ("power_noise_W", power_noise_W),
                      ("T_half", T_half), ("u_half", u_half)):
        if not (np.isfinite(val) and val > 0):
            raise DimensionError(f"{name} must be a positive finite number; got {val!r}")
    if not (np.isfinite(inlet_K) and inlet_K >= 0 and slack >= 0):
        raise DimensionError(f"inlet_K and slack must be >= 0; got {inlet_K!r}, {slack!r}")
    Mr = tuple(float(q) for q in np.asarray(M_range, dtype=float).reshape(-1))
    if len(Mr) != 2 or not Mr[0] < 0.0 < Mr[1]:
        raise DimensionError(f"M_range must be (lo < 0 < hi); got {M_range!r}")
    a, b, c, Qs = heat_release_constants(model)
    if not (0.0 <= a - gain_T < 1.0 and 0.0 <= kappa < 1.0):
        raise DimensionError(f"need 0 <= a - gain_T < 1 (a = {a:.4f}, gain_T = {gain_T!r}) and "
                             f"0 <= kappa < 1 (kappa = {kappa!r})")
    lb, ub = _proven_maps(model, Mr, float(T_half), float(u_half))
    r, q, M1 = (lb[0], ub[0]), (lb[1], ub[1]), (lb[2], ub[2])
    alpha = a - gain_T
    we = _e_disturbance(r, b, c, inlet_K, power_noise_W, gain_T, noise_K)
    s = 1.0 + slack
    E = _box1(s * we[0] / (1.0 - alpha), s * we[1] / (1.0 - alpha))
    e_lo, e_hi = float(-E.support(np.array([[-1.0]]))[0]), float(E.support(np.array([[1.0]]))[0])
    wx = (gain_T * (e_lo - noise_K), gain_T * (e_hi + noise_K))
    X = _box1(s * wx[0] / (1.0 - kappa), s * wx[1] / (1.0 - kappa))
    x_lo, x_hi = float(-X.support(np.array([[-1.0]]))[0]), float(X.support(np.array([[1.0]]))[0])
    V_T, V_Q = _box1(-noise_K, noise_K), _box1(-power_noise_W, power_noise_W)
    margins = {
        "E2": inclusion_margin(E, [(np.array([[alpha]]), E), (np.eye(1), _box1(*r)),
                                   (np.array([[b]]), _box1(-inlet_K, inlet_K)),
                                   (np.array([[-c]]), V_Q), (np.array([[-gain_T]]), V_T)]),
        "C2": inclusion_margin(X, [(np.array([[kappa]]), X), (np.array([[gain_T]]), E),
                                   (np.array([[gain_T]]), V_T)])}
    T_lo, T_hi = x_lo + e_lo, x_hi + e_hi
    margins["X-region"] = float(T_half - max(-T_lo, T_hi))
    # u = ((kappa - a) xi - c (q + v_Q)) / b, q over the region, plus the inlet disturbance w
    k_xi = (kappa - a) / b
    u_lo = min(k_xi * x_lo, k_xi * x_hi) - c / b * (q[1] + power_noise_W)
    u_hi = max(k_xi * x_lo, k_xi * x_hi) - c / b * (q[0] - power_noise_W)
    margins["U-region"] = float(u_half - max(-u_lo, u_hi) - inlet_K)
    margins["M-invariant"] = float(min(Mr[1] - M1[1], M1[0] - Mr[0]))
    p = DEFAULT_FLUIDIZED_BED
    margins["X-phys"] = float(p.bed_safe_limit_K - model.x_s[1] - T_hi)
    margins["U-phys"] = float(min(p.inlet_max_K - model.u_s - u_hi - inlet_K,
                                  model.u_s + u_lo - inlet_K - p.ambient_K))
    return HeatReleaseDesign(a=a, b=b, c=c, Q_s=Qs, gain_T=float(gain_T), kappa=float(kappa),
                             e_set=(e_lo, e_hi), xi_set=(x_lo, x_hi), r_range=r, q_range=q,
                             u_range=(float(u_lo), float(u_hi)), M_range=Mr,
                             T_half=float(T_half), u_half=float(u_half),
                             noise_K=float(noise_K), power_noise_W=float(power_noise_W),
                             inlet_K=float(inlet_K),
                             setpoint_bound=float(max(-T_lo, T_hi)), margins=margins)


@dataclass(frozen=True)
class HeatReleaseTransient:
    """The certified start-up of the heat-release variant into its stationary intervals.

    ``steps``: samples until e_k ⊆ e_set and xi_k ⊆ xi_set (``handover_margins``); ``E``,
    ``Xi``: the (lo, hi) intervals of e and xi at samples 0..steps-1; ``T_bounds``:
    |T_k - 70 C| <= this; ``start_T``: the start (K from 70 C); ``levels``: the region
    (T_half, u_half) of each step's proofs; ``margins``: the smallest X-region, U-region,
    M-invariant, X-phys and U-phys margins over the steps.
    """

    steps: int
    E: tuple[tuple[float, float], ...]
    Xi: tuple[tuple[float, float], ...]
    T_bounds: tuple[float, ...]
    levels: tuple[tuple[float, float], ...]
    handover_margins: tuple[float, float]
    margins: dict
    start_T: float = 0.0

    def T_bound(self, k: int, stationary: float) -> float:
        """Guaranteed |T_k - 70 C| (the stationary bound from the hand-over on)."""
        return self.T_bounds[k] if k < self.steps else stationary


def heat_release_transient(model: BedDesignModel, design: HeatReleaseDesign, start_T: float,
                           *, levels: Any = ((2.5, 14.0), (3.0, 16.0), (4.0, 20.0), (5.0, 30.0)),
                           max_steps: int = 60
                           ) -> HeatReleaseTransient:
    """Certify the start-up from ``x_T = start_T`` (K from 70 C; [M] anywhere in the design's
    M_range) with ``That_0 = y_T,0`` (so |e_0| <= noise_K).

    Interval images, exact for these scalar monotone maps and raised by 2 CERTIFICATE_MARGIN
    per step: e+ = (a - l) e + [r + b w - c v_Q - l v_T], xi+ = kappa xi + l (e + [v_T]); r
    from the smallest region (the design's, then ``levels``) holding the step's T and u ranges,
    whose x_M interval must be invariant (M-invariant margin).  InfeasibleDesignError when a
    step leaves every level or no hand-over happens within ``max_steps``.
    """
    lv = np.atleast_2d(np.asarray(levels, dtype=float))
    if lv.ndim != 2 or lv.shape[1] != 2 or np.any(lv <= 0) or not np.isfinite(start_T):
        raise DimensionError(f"levels must be rows (T_half, u_half) > 0 and start_T finite; got "
                             f"shape {np.shape(levels)}, start_T={start_T!r}")
    d, alpha = design, design.a - design.gain_T
    regions = [(d.T_half, d.u_half)] + sorted(tuple(float(q) for q in row) for row in lv)
    e = (-d.noise_K - CERTIFICATE_MARGIN, d.noise_K + CERTIFICATE_MARGIN)
    xi = (start_T - d.noise_K - CERTIFICATE_MARGIN, start_T + d.noise_K + CERTIFICATE_MARGIN)
    k_xi, bump = (d.kappa - d.a) / d.b, 2.0 * CERTIFICATE_MARGIN
    Es, Xis, Tb, used = [], [], [], []
    worst = {q: np.inf for q in ("X-region", "U-region", "M-invariant", "X-phys", "U-phys")}
    p = DEFAULT_FLUIDIZED_BED
    for k in range(int(max_steps)):
        m_e = inclusion_margin(_box1(*d.e_set), _box1(*e))
        m_x = inclusion_margin(_box1(*d.xi_set), _box1(*xi))
        if m_e >= CERTIFICATE_MARGIN and m_x >= CERTIFICATE_MARGIN:
            return HeatReleaseTransient(steps=k, E=tuple(Es), Xi=tuple(Xis), T_bounds=tuple(Tb),
                                        levels=tuple(used), handover_margins=(m_e, m_x),
                                        margins={q: float(v) for q, v in worst.items()},
                                        start_T=float(start_T))
        Es.append(e)
        Xis.append(xi)
        # sample 0's temperature is the given start; later ones are bounded by xi + e
        T_ext = abs(start_T) if k == 0 else max(-(xi[0] + e[0]), xi[1] + e[1])
        Tb.append(float(T_ext))
        chosen = None
        for T_half, u_half in regions:
            lb, ub = _proven_maps(model, d.M_range, T_half, u_half)
            u_lo = min(k_xi * xi[0], k_xi * xi[1]) - d.c / d.b * (ub[1] + d.power_noise_W)
            u_hi = max(k_xi * xi[0], k_xi * xi[1]) - d.c / d.b * (lb[1] - d.power_noise_W)
            u_ext = max(-u_lo, u_hi) + d.inlet_K
            mM = min(d.M_range[1] - ub[2], lb[2] - d.M_range[0])
            if T_ext <= T_half and u_ext <= u_half and mM >= CERTIFICATE_MARGIN:
                chosen = (T_half, u_half, lb, ub)
                worst["X-region"] = min(worst["X-region"], T_half - T_ext)
                worst["U-region"] = min(worst["U-region"], u_half - u_ext)
                worst["M-invariant"] = min(worst["M-invariant"], mM)
                worst["X-phys"] = min(worst["X-phys"], p.bed_safe_limit_K - model.x_s[1] - T_ext)
                worst["U-phys"] = min(worst["U-phys"],
                                      p.inlet_max_K - model.u_s - u_hi - d.inlet_K,
                                      model.u_s + u_lo - d.inlet_K - p.ambient_K)
                break
        if chosen is None or min(worst["X-phys"], worst["U-phys"]) < 0.0:
            raise InfeasibleDesignError(
                f"heat-release transient: step {k} needs |x_T| <= {T_ext:.3g} K, beyond every "
                f"region {regions} (or its [M] interval is not invariant, or a physical limit is "
                f"crossed: {worst})",
                condition="X-region", stage=k)
        used.append(chosen[:2])
        lb, ub = chosen[2], chosen[3]
        we = _e_disturbance((lb[0], ub[0]), d.b, d.c, d.inlet_K, d.power_noise_W, d.gain_T,
                            d.noise_K)
        e, xi = ((alpha * e[0] + we[0] - bump, alpha * e[1] + we[1] + bump),
                 (d.kappa * xi[0] + d.gain_T * (e[0] - d.noise_K) - bump,
                  d.kappa * xi[1] + d.gain_T * (e[1] + d.noise_K) + bump))
    raise InfeasibleDesignError(f"heat-release transient: no hand-over within {max_steps} "
                                f"steps", condition="handover", stage=max_steps)
