"""LPV design model of the pilot fluidized bed and the bounds that make it cover the plant.

Design model (report sec. 3 (3)): linearise the nonlinear twin
(:class:`~tubempc.plants.fluidized_bed.FluidizedBedPlant`) at the *nominal* 70 C operating point
``(x_s, u_s)`` with the parameters at each corner of the box ``k_p, dH in [0.8, 1.2] x nominal``,
and discretise each corner exactly (zero-order hold) at the sampling time ``dt``.  States and
input are deviations ``x = ([M] - M_s, T - T_s)``, ``u = T_in - u_s``; the output is the bed
temperature, ``C = [0, 1]``.  The continuous Jacobian is affine in ``(f_k, f_k f_H)`` (factors on
k_p and dH), so the bilinear corner weights of ``(f_k, f_H)`` reproduce it exactly, as for the
CSTR.

Sampling time 60 s: the open-loop time constants at 70 C are ~4.7 min ([M]) and ~24 min
(thermal, nominal; slower towards +20 %); a closed loop some 3-5 times faster than the thermal
mode (tau_cl ~ 5 min) with Astrom & Wittenmark's rule ``omega_B h ~ 0.1-0.6`` gives 30-180 s,
and 60 s makes the report's horizon n = 10 span 10 min, about two closed-loop time constants,
while keeping ~5 samples per time constant of the fast [M] mode.

What the tubes must absorb besides the report's W (all returned as boxes, separately):

* ``inlet``: the inlet air temperature disturbance (+-0.2 K, Table 3.1) through ``B_j``;
* ``offset``: the uncertainty moves the equilibrium, so at ``x = 0, u = 0`` the plant drifts
  by ``d(theta) = Phi_theta(x_s, u_s) - x_s`` per sample (the equilibrium map
  :func:`equilibrium_map` shows the input that would hold 70 C at each theta);
* ``linearisation``: ``r = Phi_theta(x_s + x, u_s + u) - x_s - d(theta) - sum_j lam_j
  (A_j x + B_j u)`` over the caller's region of operation (box of x and u) and the parameter
  box: the nonlinearity and the fact that ``expm`` is not affine in theta.

Every bound is proven, not sampled (since issue 14): interval arithmetic with outward rounding
on the twin's RK4 map over the 5-dimensional box (states, input, two parameters), mean-value
enclosures refined by branch and bound until they are within a relative tolerance of the
largest value attained at an evaluated point (:mod:`tubempc.plants.bed_enclosure`,
:mod:`tubempc.plants.intervals`).  ``BedErrorBound`` reports both, so the caller sees how tight
each proof is; tests check the bounds against 10^4 random points and every corner of the box.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc._validation import as_scalar, as_vector
from tubempc.errors import DimensionError
from tubempc.plants.fluidized_bed import (
    DEFAULT_FLUIDIZED_BED,
    FluidizedBedParameters,
    FluidizedBedPlant,
    _rk4_batch,
)
from tubempc.systems.discretize import c2d_zoh
from tubempc.systems.parameters import ParameterBox

__all__ = ["BED_DT_S", "BedDesignModel", "BedErrorBound",
           "bed_parameter_box", "bed_design_model", "equilibrium_map", "equilibrium_offset_bound",
           "linearisation_error", "linearisation_error_bound"]

#: Sampling time of the fluidized-bed design model, s (justified in the module notes).
BED_DT_S: float = 60.0

#: Report, Table 3.1: inlet air temperature disturbance and bed temperature noise, K.
INLET_DISTURBANCE_K: float = 0.2
MEASUREMENT_NOISE_K: float = 0.1


def bed_parameter_box(spread: float = 0.2) -> ParameterBox:
    """The box of ``(k_p factor, dH factor)``: ``[1 - spread, 1 + spread]^2`` (report: 20 %)."""
    s = as_scalar(spread, "spread", positive=True)
    if not s < 1.0:
        raise DimensionError(f"spread must be < 1 (factors stay positive); got {s}")
    return ParameterBox([1.0 - s, 1.0 - s], [1.0 + s, 1.0 + s])


@dataclass(frozen=True)
class BedDesignModel:
    """Vertex matrices and sets of the fluidized-bed LPV design model (read-only arrays).

    Attributes
    ----------
    A : (4, 2, 2), B : (4, 2, 1), C : (4, 1, 2)
        ZOH vertex models at the corners of ``box`` (ParameterBox order).
    Ac : (4, 2, 2), Bc : (4, 2, 1)
        The continuous-time Jacobians they come from, 1/s and 1/s.
    x_s : (2,) nominal operating state ([M] mol/m3, T K); u_s : float nominal inlet, K.
    dt_s : sampling time, s.
    box : the parameter box (factors on k_p, dH).
    x_lb, x_ub : (2,) state constraint box in deviations (physical [M] range; T between ambient
        and the bed's safe limit).
    u_lb, u_ub : (1,) input box in deviations (inlet between ambient and the heater limit).
    w_inlet : (2,) half-widths of the inlet-disturbance box ``max_j |B_j| 0.2 K``.
    v_bound : (1,) measurement noise half-width, K.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    x_s: np.ndarray
    u_s: float
    dt_s: float
    box: ParameterBox
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    w_inlet: np.ndarray
    v_bound: np.ndarray

    def weights(self, k_p_factor: float, dH_factor: float) -> np.ndarray:
        """Simplex weights of the factors over the corners (exact for the Jacobian)."""
        return self.box.weights([k_p_factor, dH_factor])


def _frozen(**arrays: np.ndarray) -> dict[str, np.ndarray]:
    for arr in arrays.values():
        arr.setflags(write=False)
    return arrays


def bed_design_model(params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED,
                     dt: float = BED_DT_S, box: ParameterBox | None = None) -> BedDesignModel:
    """The LPV design model at the nominal 70 C point (module notes); plain arrays."""
    dt = as_scalar(dt, "dt", positive=True)
    box = bed_parameter_box() if box is None else box
    nominal = FluidizedBedPlant(params)
    x_s, u_s = nominal.equilibrium()
    Acs, Bcs, As, Bs = [], [], [], []
    for fk, fh in box.corners:
        Ac, Bc = FluidizedBedPlant(params, fk, fh).jacobian(x_s, u_s)
        Ad, Bd = c2d_zoh(Ac, Bc, dt)
        Acs.append(Ac)
        Bcs.append(Bc)
        As.append(Ad)
        Bs.append(Bd)
    B = np.stack(Bs)
    arrays = _frozen(
        A=np.stack(As), B=B, C=np.tile(np.array([[0.0, 1.0]]), (len(As), 1, 1)),
        Ac=np.stack(Acs), Bc=np.stack(Bcs), x_s=x_s,
        x_lb=np.array([-x_s[0], params.ambient_K - x_s[1]]),
        x_ub=np.array([params.monomer_feed_mol_m3 - x_s[0], params.bed_safe_limit_K - x_s[1]]),
        u_lb=np.array([params.ambient_K - u_s]), u_ub=np.array([params.inlet_max_K - u_s]),
        w_inlet=np.max(np.abs(B[:, :, 0]), axis=0) * INLET_DISTURBANCE_K,
        v_bound=np.array([MEASUREMENT_NOISE_K]),
    )
    return BedDesignModel(**arrays, u_s=float(u_s), dt_s=dt, box=box)


def equilibrium_map(params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED,
                    factors: Any = None) -> np.ndarray:
    """Equilibria holding 70 C across the parameter box.

    Parameters
    ----------
    factors : (k, 2) array_like, optional
        Rows ``(k_p factor, dH factor)``; default a 5 x 5 grid of ``[0.8, 1.2]^2``.

    Returns
    -------
    (k, 5) ndarray
        Rows ``(f_k, f_H, [M]_eq - M_s, u_eq - u_s, Q_p at 70 C [W])``: the inlet deviation
        that would hold 70 C (it must lie inside U for 70 C to be reachable at that theta).
    """
    if factors is None:
        g = np.linspace(0.8, 1.2, 5)
        factors = np.array(list(itertools.product(g, g)))
    f = np.asarray(factors, dtype=float)
    if f.ndim != 2 or f.shape[1] != 2 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise DimensionError(f"factors must be a (k, 2) array of positive finite factors; "
                             f"got shape {f.shape}")
    x_s, u_s = FluidizedBedPlant(params).equilibrium()
    rows = []
    for fk, fh in f:
        plant = FluidizedBedPlant(params, fk, fh)
        x_eq, u_eq = plant.equilibrium()
        rows.append([fk, fh, x_eq[0] - x_s[0], u_eq - u_s,
                     float(plant.heat_release(x_eq[1], x_eq[0]))])
    out = np.array(rows)
    out.setflags(write=False)
    return out


def _one_step(params: FluidizedBedParameters, model: BedDesignModel, theta: np.ndarray,
              x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Nonlinear one-step deviation ``Phi_theta(x_s + x, u_s + u) - x_s`` for sample rows."""
    return _rk4_batch(params, theta[:, 0], theta[:, 1], model.x_s + x, model.u_s + u,
                      model.dt_s) - model.x_s


def sample_rows(model: BedDesignModel, theta: Any, x: Any, u: Any
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Checked sample rows (theta (k, 2), x (k, 2), u (k,)) and the design model's A(lam),
    B(lam) at each theta: what every one-step error of the design model is measured against."""
    th = np.atleast_2d(np.asarray(theta, dtype=float))
    X = np.atleast_2d(np.asarray(x, dtype=float))
    U = np.asarray(u, dtype=float).reshape(-1)
    k = X.shape[0]
    if th.shape != (k, 2) or X.shape != (k, 2) or U.shape != (k,):
        raise DimensionError(f"theta, x, u must have shapes (k, 2), (k, 2), (k,); got "
                             f"{th.shape}, {X.shape}, {U.shape}")
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
        raise DimensionError("theta, x and u must be finite")
    if np.any(th < model.box.lower) or np.any(th > model.box.upper):
        raise DimensionError(f"theta rows must lie in the parameter box [{model.box.lower}, "
                             f"{model.box.upper}]")
    lam = np.array([model.box.weights(t) for t in th])
    A_lam = np.einsum("kj,jab->kab", lam, model.A)
    B_lam = np.einsum("kj,jab->kab", lam, model.B)[:, :, 0]
    return th, X, U, A_lam, B_lam


def linearisation_error(model: BedDesignModel, theta: Any, x: Any, u: Any,
                        params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED) -> np.ndarray:
    """``r(x, u, theta)`` of the module notes for sample rows; (k, 2).

    Parameters
    ----------
    theta : (k, 2) factor rows; x : (k, 2) deviation states; u : (k,) deviation inputs.
    """
    th, X, U, A_lam, B_lam = sample_rows(model, theta, x, u)
    k = X.shape[0]
    phi = _one_step(params, model, th, X, U)
    d = _one_step(params, model, th, np.zeros_like(X), np.zeros(k))
    return phi - d - np.einsum("kab,kb->ka", A_lam, X) - B_lam * U[:, None]


@dataclass(frozen=True)
class BedErrorBound:
    """A proven outer box ``lb <= r <= ub`` ((2,) read-only arrays) and how tight it is.

    ``sampled_lb/ub`` are the extreme values attained at points where the error was evaluated
    (box corners and centres of the branch and bound): the true extrema lie between them and
    ``lb``/``ub``.  ``margin`` is that gap, the larger of both sides per component (what the
    proof costs against the values seen); ``n_evaluations`` the number of interval boxes.
    """

    lb: np.ndarray
    ub: np.ndarray
    sampled_lb: np.ndarray
    sampled_ub: np.ndarray
    margin: np.ndarray
    n_evaluations: int


def proven_error_bound(model: BedDesignModel, kind: str, x_lb: Any, x_ub: Any, u_lb: Any,
                       u_ub: Any, rel_tol: float, abs_tol: float = 1e-6,
                       params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED) -> BedErrorBound:
    """The proven bound of error ``kind`` (:data:`tubempc.plants.bed_enclosure.RESIDUAL_KINDS`)
    as a BedErrorBound; cached per model, region and tolerance (the proof takes ~10-60 s)."""
    from tubempc.plants.bed_enclosure import cached_bed_bound  # it builds on this module

    _check_region(model, x_lb, x_ub, u_lb, u_ub)
    pb = cached_bed_bound(model, kind, x_lb, x_ub, u_lb, u_ub, rel_tol, abs_tol, params)
    margin = np.maximum(pb.ub - pb.inner_ub, pb.inner_lb - pb.lb)
    arrays = _frozen(lb=pb.lb.copy(), ub=pb.ub.copy(), sampled_lb=pb.inner_lb.copy(),
                     sampled_ub=pb.inner_ub.copy(), margin=margin)
    return BedErrorBound(**arrays, n_evaluations=pb.n_boxes)


def _check_region(model: BedDesignModel, x_lb: Any, x_ub: Any, u_lb: Any, u_ub: Any
                  ) -> tuple[np.ndarray, np.ndarray]:
    zl = np.concatenate([as_vector(x_lb, "x_lb", 2), as_vector(u_lb, "u_lb", 1)])
    zu = np.concatenate([as_vector(x_ub, "x_ub", 2), as_vector(u_ub, "u_ub", 1)])
    if np.any(zu < zl):
        raise DimensionError(f"region needs lower <= upper; got lower={zl}, upper={zu}")
    if zl[0] + model.x_s[0] < 0.0 or zl[1] + model.x_s[1] <= 0.0:
        raise DimensionError(f"region leaves the physical domain ([M] >= 0, T > 0): x_lb={zl[:2]}"
                             f" about x_s={model.x_s}")
    return zl, zu


def linearisation_error_bound(model: BedDesignModel, x_lb: Any, x_ub: Any, u_lb: Any,
                              u_ub: Any, *, rel_tol: float = 0.25, abs_tol: float = 0.02,
                              params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED
                              ) -> BedErrorBound:
    """Proven box containing the linearisation and sampling error ``r`` over a region.

    Parameters
    ----------
    model : BedDesignModel
    x_lb, x_ub : (2,) array_like
        Box of deviation states (mol/m3, K).
    u_lb, u_ub : (1,) array_like
        Box of deviation inputs (K); include the inlet disturbance (+-0.2 K) in it.
    rel_tol : float
        The proof stops when its bounds are within this fraction of each component's range of
        attained values, or within ``abs_tol`` (mol/m3, K) if that is larger.  The defaults
        (0.25, 0.02) are much looser than the feedforward residual's, and the bound is loose:
        ``r`` is a difference of two RK4 maps, Phi(x, u) - Phi(0, 0), whose large
        theta-derivatives are enclosed separately and do not cancel (the dependency problem of
        interval arithmetic), so the enclosure has a floor that does not shrink with the
        region: measured on |x| <= (0.5, 1), |u| <= 3, a 0.005 K tolerance took 40,654 boxes
        (184 s) for [-0.0058, 0.0145] K against attained [-0.0008, 0.0095] K.  No design uses
        this bound (case 3 uses the feedforward residual, which is a single map).

    Returns
    -------
    BedErrorBound
    """
    return proven_error_bound(model, "linearisation", x_lb, x_ub, u_lb, u_ub, rel_tol, abs_tol,
                              params)


def equilibrium_offset_bound(model: BedDesignModel, *, rel_tol: float = 0.02,
                             params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED
                             ) -> BedErrorBound:
    """Proven box containing the one-step drift ``d(theta)`` at ``x = 0, u = 0`` over the box."""
    zero2, zero1 = np.zeros(2), np.zeros(1)
    return proven_error_bound(model, "offset", zero2, zero2, zero1, zero1, rel_tol,
                              params=params)
