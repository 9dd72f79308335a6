"""Proven bounds on the bed's one-step errors, by interval arithmetic on the RK4 map.

The twin's sample map ``Phi_theta(x, u)`` is classical RK4 with 30 substeps of 2 s
(:func:`tubempc.plants.fluidized_bed._rk4_batch`).  :func:`bed_step_generic` is the same map
written once for floats, :class:`~tubempc.plants.intervals.Interval` and
:class:`~tubempc.plants.intervals.Jet` arguments, with every derived constant of the twin
entered as the exact real combination of the float parameters it is computed from (enclosed by
outward-rounded intervals, so the enclosure is of the exact-arithmetic map; the twin's own
floating-point rounding is covered by :data:`~tubempc.tolerances.BED_TWIN_ROUNDING_ALLOWANCE`).
On top of it, the errors the bed's tube designs must absorb, as functions of
``z = (x_M, x_T, u, f_k, f_H)`` (deviation states, input deviation, factors on k_p and dH):

* ``"feedforward"``: ``rho = Phi_theta(x_s + x, u_ff(theta) + u_s + u) - x_s - A(lam) x -
  B(lam) u`` (:func:`tubempc.plants.bed_feedforward.feedforward_residual`);
* ``"linearisation"``: ``r = Phi_theta(x_s + x, u_s + u) - Phi_theta(x_s, u_s) - A(lam) x -
  B(lam) u`` (:func:`tubempc.plants.fluidized_bed_lpv.linearisation_error`);
* ``"nominal"``: ``g = Phi_theta(x_s + x, u_ff(theta) + u_s + u) - x_s - Abar x - Bbar u``,
  the error of the *nominal* model about the theta-equilibrium, what the offset-free design
  without the oracle must absorb (docs/theory.md, "Bed without the oracle");
* ``"offset"``: ``d = Phi_theta(x_s, u_s) - x_s`` (x and u ignored).

``A(lam)`` with the bilinear weights of theta is written in its multilinear form ``A_0 + s dA_1
+ t dA_2 + s t dA_12`` (s, t the normalised factors), exact in real arithmetic.  The bound is
:func:`tubempc.plants.intervals.prove_range` on the 5-D box: branch and bound with mean-value
enclosures, refined until the enclosure is within ``rel_tol`` of the largest value seen at a
box centre.  Tests check it against 10^4 random points and all 32 corners of the box.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc._validation import as_vector
from tubempc.errors import DimensionError
from tubempc.plants.fluidized_bed import (
    DEFAULT_FLUIDIZED_BED,
    GAS_CONSTANT,
    MAX_SUBSTEP_S,
    FluidizedBedParameters,
)
from tubempc.plants.fluidized_bed_lpv import BedDesignModel
from tubempc.plants.intervals import Interval, ProvenRange, as_interval, interval_exp, prove_range
from tubempc.tolerances import BED_TWIN_ROUNDING_ALLOWANCE

__all__ = ["RESIDUAL_KINDS", "BedConstants", "bed_constants", "bed_step_generic",
           "bed_residual_function", "ProvenBedBound", "prove_bed_bound", "cached_bed_bound",
           "bed_equilibrium"]

#: The one-step errors that can be bounded (module notes).
RESIDUAL_KINDS: tuple[str, ...] = ("feedforward", "linearisation", "nominal", "offset")


def _exact(x: float) -> Interval:
    return as_interval(np.float64(x))


@dataclass(frozen=True)
class BedConstants:
    """Real constants of the twin's right-hand side, each enclosed in a point-ish Interval.

    ``dT/dt = (g u + ua T_amb - (g + ua) T + q) inv_cb``, ``q = r f_H dh_vb``,
    ``r = f_k kp_cs exp(-e_over_r / T) M``, ``dM/dt = (M_f - M) inv_tau - r vb_vg``.
    """

    kp_cs: Interval
    e_over_r: Interval
    vb_vg: Interval
    dh_vb: Interval
    inv_tau: Interval
    m_feed: Interval
    g: Interval
    g_plus_ua: Interval
    ua_tamb: Interval
    inv_cb: Interval
    params: FluidizedBedParameters


def bed_constants(params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED) -> BedConstants:
    """The constants of :func:`_rhs_batch` as exact real combinations of the float parameters."""
    p = params
    g, ua = _exact(p.gas_conductance_W_K), _exact(p.loss_conductance_W_K)
    return BedConstants(
        kp_cs=_exact(p.k_p_m3_mol_s) * p.site_concentration_mol_m3,
        e_over_r=_exact(p.activation_energy_J_mol) / GAS_CONSTANT,
        vb_vg=_exact(p.bed_volume_m3) / p.gas_inventory_m3,
        dh_vb=_exact(p.heat_of_reaction_J_mol) * p.bed_volume_m3,
        inv_tau=_exact(p.monomer_residence_s).reciprocal(),
        m_feed=_exact(p.monomer_feed_mol_m3), g=g, g_plus_ua=g + ua,
        ua_tamb=ua * p.ambient_K, inv_cb=_exact(p.bed_heat_capacity_J_K).reciprocal(),
        params=p)


def _rhs(c: BedConstants, fk: Any, fh: Any, M: Any, T: Any, u: Any) -> tuple[Any, Any]:
    r = fk * c.kp_cs * interval_exp(-(c.e_over_r * (1.0 / T))) * M
    dM = (c.m_feed - M) * c.inv_tau - r * c.vb_vg
    dT = (c.g * u + c.ua_tamb - c.g_plus_ua * T + r * fh * c.dh_vb) * c.inv_cb
    return dM, dT


def bed_step_generic(c: BedConstants, fk: Any, fh: Any, M: Any, T: Any, u: Any,
                     dt: float) -> tuple[Any, Any]:
    """RK4 over ``dt`` with substeps of at most MAX_SUBSTEP_S, as ``_rk4_batch`` does.

    Arguments are Intervals or Jets (floats are exact points); the result encloses the
    exact-arithmetic map over the argument ranges.
    """
    n_sub = max(1, int(np.ceil(dt / MAX_SUBSTEP_S)))
    h = dt / n_sub  # the twin's substep: a float, used as such
    half, sixth = 0.5 * h, _exact(h) / 6.0
    for _ in range(n_sub):
        k1 = _rhs(c, fk, fh, M, T, u)
        k2 = _rhs(c, fk, fh, M + half * k1[0], T + half * k1[1], u)
        k3 = _rhs(c, fk, fh, M + half * k2[0], T + half * k2[1], u)
        k4 = _rhs(c, fk, fh, M + h * k3[0], T + h * k3[1], u)
        M = M + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        T = T + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    return M, T


def _feedforward_inlet(c: BedConstants, model: BedDesignModel, fk: Any, fh: Any) -> Any:
    """``u_s + u_ff(theta)``: the inlet (K) that holds 70 C at theta (bed_feedforward_input)."""
    return bed_equilibrium(c, fk, fh)[1]


def bed_equilibrium(c: BedConstants, fk: Any, fh: Any) -> tuple[Any, Any]:
    """``([M]_eq, T_in)`` of the steady state at 70 C for factors (fk, fh): Interval/Jet-valued
    in exact real arithmetic (FluidizedBedPlant.equilibrium)."""
    p = c.params
    T = _exact(p.operating_temperature_K)
    k_arr = c.kp_cs * (-(c.e_over_r / T)).exp()
    rate_per_M = fk * k_arr
    k_eff = rate_per_M * (c.vb_vg * p.monomer_residence_s)
    M = c.m_feed / (1.0 + k_eff)
    q = rate_per_M * M * fh * c.dh_vb
    ua = c.g_plus_ua - c.g
    return M, T - (q - ua * (T - p.ambient_K)) / c.g


def _normalised(model: BedDesignModel, fk: Any, fh: Any) -> tuple[Any, Any]:
    """Normalised factors s, t in [0, 1] of ParameterBox.weights (exact real arithmetic)."""
    lo, hi = model.box.lower, model.box.upper
    s = (fk - float(lo[0])) / (_exact(hi[0]) - float(lo[0]))
    t = (fh - float(lo[1])) / (_exact(hi[1]) - float(lo[1]))
    return s, t


def _model_terms(model: BedDesignModel, nominal: bool):
    """Coefficient Intervals (A_0, dA_1, dA_2, dA_12) and the same for B (corner order of
    ParameterBox: (lo,lo), (hi,lo), (lo,hi), (hi,hi)); with ``nominal`` the nominal model."""
    A = [as_interval(a) for a in model.A]
    B = [as_interval(b[:, 0]) for b in model.B]
    if nominal:
        Ab = (A[0] + A[1] + A[2] + A[3]) * 0.25
        Bb = (B[0] + B[1] + B[2] + B[3]) * 0.25
        return Ab, None, None, None, Bb, None, None, None
    return (A[0], A[1] - A[0], A[2] - A[0], A[3] - A[2] - A[1] + A[0],
            B[0], B[1] - B[0], B[2] - B[0], B[3] - B[2] - B[1] + B[0])


def _coef(terms: tuple, k: Any, s: Any, t: Any) -> Any:
    """Entry k of the multilinear interpolation ``c0 + s c1 + t c2 + s t c12``."""
    c0, c1, c2, c12 = terms
    if c1 is None:
        return c0[k]
    return c0[k] + s * c1[k] + t * c2[k] + (s * t) * c12[k]


def bed_residual_function(model: BedDesignModel, kind: str,
                          params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED
                          ) -> Callable[[Sequence[Any]], list[Any]]:
    """The error ``kind`` (module notes) as a function of ``[x_M, x_T, u, f_k, f_H]``.

    The arguments and results may be float arrays, Intervals or Jets; the two results are the
    [M] (mol/m3) and T (K) components.
    """
    if kind not in RESIDUAL_KINDS:
        raise DimensionError(f"kind must be one of {RESIDUAL_KINDS}; got {kind!r}")
    c = bed_constants(params)
    x_s = model.x_s
    terms = _model_terms(model, nominal=(kind == "nominal"))
    A_terms = [tuple(tm[k1] if tm is not None else None for tm in terms[:4])
               for k1 in range(2)]
    B_terms = terms[4:]

    def fun(z: Sequence[Any]) -> list[Any]:
        xM, xT, u, fk, fh = z
        if kind == "offset":  # theta only: the factors carry the shape and derivatives
            M1, T1 = bed_step_generic(c, fk, fh, _exact(x_s[0]), _exact(x_s[1]),
                                      _exact(model.u_s), model.dt_s)
            return [M1 - float(x_s[0]), T1 - float(x_s[1])]
        inlet = (_feedforward_inlet(c, model, fk, fh) if kind in ("feedforward", "nominal")
                 else _exact(model.u_s))
        M1, T1 = bed_step_generic(c, fk, fh, xM + float(x_s[0]), xT + float(x_s[1]),
                                  inlet + u, model.dt_s)
        out = [M1 - float(x_s[0]), T1 - float(x_s[1])]
        if kind == "linearisation":
            M0, T0 = bed_step_generic(c, fk, fh, _exact(x_s[0]), _exact(x_s[1]),
                                      _exact(model.u_s), model.dt_s)
            out = [out[0] - (M0 - float(x_s[0])), out[1] - (T0 - float(x_s[1]))]
        s, t = _normalised(model, fk, fh)
        for row in range(2):
            a_r0 = _coef(tuple(A_terms[row][q] for q in range(4)), 0, s, t)
            a_r1 = _coef(tuple(A_terms[row][q] for q in range(4)), 1, s, t)
            b_r = _coef(B_terms, row, s, t)
            out[row] = out[row] - (a_r0 * xM + a_r1 * xT + b_r * u)
        return out

    return fun


@dataclass(frozen=True)
class ProvenBedBound:
    """Proven box ``lb <= error <= ub`` ((2,) read-only) over a box of (x, u, theta).

    ``inner_lb/ub``: values attained at evaluated points (the bound's tightness is the gap);
    ``kind``, the region ``z_lb``, ``z_ub`` (5,), and the branch-and-bound effort.
    """

    lb: np.ndarray
    ub: np.ndarray
    inner_lb: np.ndarray
    inner_ub: np.ndarray
    kind: str
    z_lb: np.ndarray
    z_ub: np.ndarray
    n_boxes: int
    iterations: int


def prove_bed_bound(model: BedDesignModel, kind: str, x_lb: Any, x_ub: Any, u_lb: Any,
                    u_ub: Any, *, rel_tol: float = 0.02, abs_tol: float = 1e-6,
                    max_boxes: int = 400_000,
                    params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED,
                    progress: Callable[[str], None] | None = None) -> ProvenBedBound:
    """Proven bound of the error ``kind`` over ``x in [x_lb, x_ub]``, ``u in [u_lb, u_ub]`` and
    the model's whole parameter box (module notes).

    The branch and bound stops when each bound is within ``max(abs_tol, rel_tol * range)`` of
    the attained values (range: of the attained values of that component).

    Raises
    ------
    DimensionError
        Region of the wrong shape, lower > upper, or outside the physical domain.
    NotConvergedError
        The branch and bound did not reach ``rel_tol`` within ``max_boxes``.
    """
    zl = np.concatenate([as_vector(x_lb, "x_lb", 2), as_vector(u_lb, "u_lb", 1),
                         model.box.lower])
    zu = np.concatenate([as_vector(x_ub, "x_ub", 2), as_vector(u_ub, "u_ub", 1),
                         model.box.upper])
    if np.any(zu < zl):
        raise DimensionError(f"region needs lower <= upper; got lower={zl[:3]}, "
                             f"upper={zu[:3]}")
    if zl[0] + model.x_s[0] < 0.0 or zl[1] + model.x_s[1] <= 0.0:
        raise DimensionError(f"region leaves the physical domain ([M] >= 0, T > 0): "
                             f"x_lb={zl[:2]} about x_s={model.x_s}")
    fun = bed_residual_function(model, kind, params)
    if kind == "offset":
        zl[:3] = zu[:3] = 0.0
    splits = [1, 1, 1, 1, 1] if kind == "offset" else [2, 2, 2, 1, 1]
    res: ProvenRange = prove_range(fun, zl, zu, initial_splits=splits, rel_tol=rel_tol,
                                   abs_tol=abs_tol, max_boxes=max_boxes, progress=progress)
    lb = res.lb - BED_TWIN_ROUNDING_ALLOWANCE
    ub = res.ub + BED_TWIN_ROUNDING_ALLOWANCE
    for arr in (lb, ub, zl, zu):
        arr.setflags(write=False)
    return ProvenBedBound(lb=lb, ub=ub, inner_lb=res.inner_lb, inner_ub=res.inner_ub,
                          kind=kind, z_lb=zl, z_ub=zu, n_boxes=res.n_boxes,
                          iterations=res.iterations)


_CACHE: dict[tuple, ProvenBedBound] = {}


def cached_bed_bound(model: BedDesignModel, kind: str, x_lb: Any, x_ub: Any, u_lb: Any,
                     u_ub: Any, rel_tol: float, abs_tol: float = 1e-6,
                     params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED) -> ProvenBedBound:
    """:func:`prove_bed_bound`, memoised on the model's arrays, the region, kind and tolerance
    (the designs of case 3 ask for the same bound several times; a proof takes 10-60 s)."""
    region = tuple(float(v) for v in np.concatenate([np.ravel(x_lb), np.ravel(x_ub),
                                                     np.ravel(u_lb), np.ravel(u_ub)]))
    key = (kind, region, float(rel_tol), float(abs_tol), params, model.dt_s, model.u_s,
           model.A.tobytes(), model.B.tobytes(), model.x_s.tobytes(), model.box.lower.tobytes(),
           model.box.upper.tobytes())
    if key not in _CACHE:
        _CACHE[key] = prove_bed_bound(model, kind, x_lb, x_ub, u_lb, u_ub, rel_tol=rel_tol,
                                      abs_tol=abs_tol, params=params)
    return _CACHE[key]
