"""Equilibrium feedforward of the fluidized bed and the residual the tubes must then absorb.

docs/theory.md's LPV model has the scheduling weights lam *measured* at every sample; for the bed
they are the bilinear weights of the factors ``theta = (f_k, f_H)`` on k_p and dH over the box,
so the factors are known at each sample too (``theta = sum_j lam_j corner_j``, exact for
bilinear weights).  The uncertainty moves the equilibrium: the inlet temperature that holds
70 C is ``u_s + u_ff(theta)`` with ``u_ff`` in [-8.9, +7.5] K over the +-20 % box
(:func:`~tubempc.plants.fluidized_bed_lpv.equilibrium_map`).  Left to the tubes, that offset is
a disturbance of up to 1.2 K per sample in T (``equilibrium_offset_bound``), which makes the
tubes far larger than the 15 K between 70 C and the bed's safe limit (docs/cases.md).

Applying the feedforward ``T_in = u_s + u_ff(theta) + u`` (u from the tube controller) removes
the temperature part of the offset exactly; what remains is a small drift of [M] (its
equilibrium moves with theta, by -0.70..+0.73 mol/m3) and the linearisation error.  All of it is
the one-step residual

    rho(x, u, theta) = Phi_theta(x_s + x, u_s + u_ff(theta) + u) - x_s - A(lam) x - B(lam) u

(with ``lam`` the weights of theta), bounded here over a box of (x, u) and the whole parameter
box by a proof: interval arithmetic on the RK4 map, mean-value enclosures refined by branch and
bound (:mod:`tubempc.plants.bed_enclosure`; since issue 14, in place of a sampled bound with a
safety factor on a finite-difference Lipschitz margin).  Because
theta may change at every sample (the bound holds for each step separately), the guarantee
covers time-varying parameters too.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.plants.fluidized_bed import (
    DEFAULT_FLUIDIZED_BED,
    GAS_CONSTANT,
    FluidizedBedParameters,
    _rk4_batch,
)
from tubempc.plants.fluidized_bed_lpv import (
    BedDesignModel,
    BedErrorBound,
    proven_error_bound,
    sample_rows,
)

__all__ = ["bed_feedforward_input", "bed_theta_from_weights", "feedforward_residual",
           "feedforward_residual_bound"]


def bed_theta_from_weights(model: BedDesignModel, lam: Any) -> np.ndarray:
    """Factors ``(f_k, f_H)`` of simplex weights ``lam`` ((J,) or (k, J)): ``lam @ corners``.

    Exact inverse of the bilinear weights of a box (ParameterBox.weights); for weights that are
    not bilinear (any point of the simplex) it is the point of the box they average to.
    """
    lam = np.asarray(lam, dtype=float)
    corners = np.asarray(model.box.corners, dtype=float)
    if lam.shape[-1] != corners.shape[0] or not np.all(np.isfinite(lam)):
        raise DimensionError(f"lam must have {corners.shape[0]} finite weights in its last axis;"
                             f" got shape {lam.shape}")
    return lam @ corners


def bed_feedforward_input(model: BedDesignModel, theta: Any,
                          params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED) -> np.ndarray:
    """Inlet deviation ``u_ff(theta)`` (K) that holds the bed at 70 C, vectorised; (k,).

    The analytic steady state of :meth:`FluidizedBedPlant.equilibrium_input` for factor rows
    ``theta`` (k, 2) (or one (2,) row): ``T_in = T - (Q_p(T, [M](T)) - UA_loss (T - T_amb)) /
    (mdot c_pg)`` at T = 70 C, minus the nominal ``u_s``.
    """
    th = np.atleast_2d(np.asarray(theta, dtype=float))
    if th.ndim != 2 or th.shape[1] != 2 or not np.all(np.isfinite(th)) or np.any(th <= 0):
        raise DimensionError(f"theta must be (k, 2) positive finite factors; got shape "
                             f"{np.shape(theta)}")
    p = params
    T = p.operating_temperature_K
    k_arr = p.k_p_m3_mol_s * np.exp(-p.activation_energy_J_mol / (GAS_CONSTANT * T))
    rate_per_M = th[:, 0] * k_arr * p.site_concentration_mol_m3          # R_p / [M], 1/s
    k_eff = rate_per_M * p.bed_volume_m3 / p.gas_inventory_m3 * p.monomer_residence_s
    M = p.monomer_feed_mol_m3 / (1.0 + k_eff)
    q = rate_per_M * M * th[:, 1] * p.heat_of_reaction_J_mol * p.bed_volume_m3
    t_in = T - (q - p.loss_conductance_W_K * (T - p.ambient_K)) / p.gas_conductance_W_K
    return t_in - model.u_s


def feedforward_residual(model: BedDesignModel, theta: Any, x: Any, u: Any,
                         params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED) -> np.ndarray:
    """``rho(x, u, theta)`` of the module notes for sample rows; (k, 2).

    Parameters
    ----------
    theta : (k, 2) factor rows inside the box; x : (k, 2) deviation states; u : (k,) the tube
        controller's input deviation (plus any inlet disturbance), K.
    """
    th, X, U, A_lam, B_lam = sample_rows(model, theta, x, u)
    u_abs = model.u_s + bed_feedforward_input(model, th, params) + U
    phi = _rk4_batch(params, th[:, 0], th[:, 1], model.x_s + X, u_abs, model.dt_s) - model.x_s
    return phi - np.einsum("kab,kb->ka", A_lam, X) - B_lam * U[:, None]


def feedforward_residual_bound(model: BedDesignModel, x_lb: Any, x_ub: Any, u_lb: Any,
                               u_ub: Any, *, rel_tol: float = 0.03,
                               params: FluidizedBedParameters = DEFAULT_FLUIDIZED_BED
                               ) -> BedErrorBound:
    """Proven box containing ``rho`` over a box of (x, u) and the whole parameter box.

    ``u`` is the tube controller's input deviation; include the inlet disturbance in its range.
    ``rel_tol``: the proof's bounds lie within this fraction of each component's range of
    attained values (measured on the case-3 box: 2.4 % above the largest attained value in T,
    see tests/plants/test_plants_bed_enclosure.py).
    """
    return proven_error_bound(model, "feedforward", x_lb, x_ub, u_lb, u_ub, rel_tol,
                              params=params)
