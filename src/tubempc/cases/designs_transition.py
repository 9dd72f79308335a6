"""The certified tracking design of the bed's grade transition 70 -> 76 -> 64 -> 70 C (issue 17).

Case 3's regulation design holds the bed at 70 C on a design box |x_T| <= 6 K: a set point at
the edge of that box leaves no room for the tubes around it. The transition design enlarges
the box to |[M] - M_s| <= 3 mol/m3, |T - 70 C| <= 10 K and the tube controller's input to
u in [-14, 10.5] K (inlet deviation on top of the 70-C feedforward u_ff(theta) of
:mod:`tubempc.plants.bed_feedforward`), and proves the feedforward residual over that larger
box (interval arithmetic, :mod:`tubempc.plants.bed_enclosure`): in T it is
[-0.075, +0.539] K, in [M] [-0.274, +0.154] mol/m3 (case 3's box: T [-0.062, +0.254] K),
biased upwards by the Arrhenius curvature at both ends of the T range. W = that proven box +
the inlet disturbance through every B_j (+ CERTIFICATE_MARGIN, so the budget check
"W-residual" has a positive margin).

Everything else is the tracking family (:class:`tubempc.tracking.TrackingTubeMPC`, Limon et
al. 2008, 2010; docs/theory.md "Tracking") on one stationary tube stage (Mayne et al. 2006's
single tube; the stage index is time, and after stage 1 every reference jump keeps the loop in
stage N = 1): reference on the bed temperature in [-6, +6] K, the admissible steady states
Theta_s about [-6.9, +6.6] K contain all of it, so every grade of the transition is reachable
and TR-SS (the stationary control tube holds the model mismatch at every admissible steady
state) is certified on the enlarged box.

Why these numbers (found by grids on this machine, docs/cases.md "Case 3: grade transition"):

* The input tightening K Sb is asymmetric, because the residual is: Sb reaches +1.95 K in T
  and -1.29 K, so a symmetric U = +-12 K leaves Ubar = [-1.65, +5.21] and Theta_s stops at
  -4.2 K (the input holding 64 C, Mu theta = -2.0 K, plus K_f Delta does not fit). U = [-14,
  10.5] K gives Ubar about +-3.7 K; with u_ff and u_s the inlet stays in [29, 70] C.
* |[M]| <= 3: the estimation tube of [M] reaches -1.45 mol/m3 (L = [0, 0.8]' leaves [M] to its
  own dynamics), and the steady states move [M] by -0.139 mol/m3 per K; at |[M]| <= 2.5 the
  nominal region stops at [M] >= -0.55 and theta at +4 K.
* K = -dlqr(Abar, Bbar, diag(0.01, 4), 0.05): a faster T loop than case 3's (Q_T = 1, R = 0.1)
  shrinks Sb in T from about 4 K to 2 K, at the price of a larger K Sb (covered by U); with
  case 3's weights Theta_s = [-6.5, 4.3] K.
* Delta = 0.15 Xf (``terminal_fraction``): 0.5 admits theta in [-4.7, 3.9] K only, 0.25
  [-6.8, 5.8] K, because Xf fills the nominal region along [M].
* Horizon 4: 456 regions in (xhat, r) (horizon 5: 597, 3: 331), small enough for the
  ATmega328P's 32 KB of flash (docs/cases.md has the measured size).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.sets import Polytope
from tubempc.systems import LPVSystem
from tubempc.tolerances import CERTIFICATE_MARGIN, SUBSET_TOL

__all__ = ["TRANSITION", "GRADES_C", "transition_model", "transition_system",
           "transition_residual", "residual_margin", "require_residual", "transition_tubes",
           "transition_design"]

#: Parameters of the transition design (module notes say why each is what it is).
TRANSITION: dict[str, Any] = {
    "Q": np.diag([0.01, 4.0]), "R": np.array([[0.05]]), "horizon": 4, "stages": 1,
    "x_box": (3.0, 10.0), "u_range": (-14.0, 10.5), "initial_error": (0.8, 0.2),
    "inlet_K": 0.2, "noise_K": 0.1, "L": ((0.0,), (0.8,)), "region": (1.3, 7.0),
    "reference_range": (-6.0, 6.0), "offset_weight": 10.0, "terminal_fraction": 0.15,
    "spread": 0.2,
}

#: The grades of the transition, bed temperature in C (issue 17).
GRADES_C: tuple[float, ...] = (70.0, 76.0, 64.0, 70.0)


def _params(overrides: dict[str, Any]) -> dict[str, Any]:
    unknown = set(overrides) - set(TRANSITION)
    if unknown:
        raise DimensionError(f"unknown transition parameter(s) {sorted(unknown)}; the keys are "
                             f"{sorted(TRANSITION)}")
    return dict(TRANSITION, **overrides)


def transition_model(spread: float | None = None) -> Any:
    """The bed's LPV design model at 70 C over k_p, dH in [1 - spread, 1 + spread] (default
    TRANSITION["spread"] = 0.2, the +-20 % of cases 3.1/3.2)."""
    from tubempc.plants import bed_design_model
    from tubempc.plants.fluidized_bed_lpv import bed_parameter_box

    s = TRANSITION["spread"] if spread is None else spread
    return bed_design_model(box=bed_parameter_box(s))


def _input_range(p: dict[str, Any]) -> tuple[float, float]:
    lo, hi = (float(v) for v in p["u_range"])
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < 0.0 < hi):
        raise DimensionError(f"u_range must be finite with lower < 0 < upper; got "
                             f"{p['u_range']!r}")
    return lo, hi


def transition_residual(model: Any, **overrides: Any) -> Any:
    """The proven feedforward residual bound over the transition box X x (U widened by the
    inlet disturbance) and the model's whole parameter box (a BedErrorBound; memoised by
    :func:`tubempc.plants.bed_enclosure.cached_bed_bound`, about 30 s the first time)."""
    from tubempc.plants.bed_feedforward import feedforward_residual_bound

    p = _params(overrides)
    xb = np.asarray(p["x_box"], dtype=float)
    lo, hi = _input_range(p)
    inlet = float(p["inlet_K"])
    return feedforward_residual_bound(model, -xb, xb, [lo - inlet], [hi + inlet])


def transition_system(model: Any = None, *, W: Polytope | None = None,
                      **overrides: Any) -> LPVSystem:
    """The design system: the bed's vertex models at 70 C, C = [0 1], X the transition box,
    U = u_range, V = +-noise_K, and W = the proven residual over X x U (plus the inlet range)
    + B_j [-inlet_K, inlet_K] (or the given ``W``, which :func:`require_residual` then checks
    when the design is made)."""
    p = _params(overrides)
    m = transition_model(p["spread"]) if model is None else model
    xb = np.asarray(p["x_box"], dtype=float)
    lo, hi = _input_range(p)
    if W is None:
        res = transition_residual(m, **overrides)
        w_in = np.max(np.abs(m.B[:, :, 0]), axis=0) * float(p["inlet_K"])
        # 2 CERTIFICATE_MARGIN more on every side: the budget check then has a margin of at
        # least CERTIFICATE_MARGIN after the LP read-back of W's box (docs/theory.md, numerical
        # soundness) instead of the 0 of an exact copy.
        pad = 2.0 * CERTIFICATE_MARGIN
        W = Polytope.box(res.lb - w_in - pad, res.ub + w_in + pad)
    noise = float(p["noise_K"])
    return LPVSystem(list(m.A), list(m.B), list(m.C), X=Polytope.box(-xb, xb),
                     U=Polytope.box([lo], [hi]), W=W, V=Polytope.box([-noise], [noise]),
                     nominal=m.box.weights(m.box.centre))


def residual_margin(system: LPVSystem, model: Any, **overrides: Any) -> float:
    """Smallest margin (mol/m3 or K) by which W's bounding box holds the proven residual over
    ``system``'s X x U plus the inlet disturbance through every B_j; negative: W too small."""
    p = _params(overrides)
    res = transition_residual(model, **overrides)
    need = np.max(np.abs(model.B[:, :, 0]), axis=0) * float(p["inlet_K"])
    lb, ub = system.W.bounding_box()
    return float(min(np.min(ub - (res.ub + need)), np.min((res.lb - need) - lb)))


def require_residual(system: LPVSystem, model: Any, **overrides: Any) -> float:
    """:func:`residual_margin`, raising InfeasibleDesignError (condition "W-residual") when W
    does not hold the proven residual of the transition box: a W proven over a smaller box
    (case 3's) does not certify the twin over the grades."""
    margin = residual_margin(system, model, **overrides)
    if margin < -SUBSET_TOL:  # W's bounding box comes from LPs (SUBSET_TOL of noise)
        raise InfeasibleDesignError(
            f"W does not hold the proven feedforward residual over the transition box "
            f"(x_box {_params(overrides)['x_box']}, u_range {_params(overrides)['u_range']}): "
            f"short by {-margin:.4g}; build W with transition_system()",
            condition="W-residual", margin=margin)
    return margin


def transition_tubes(system: LPVSystem | None = None, **overrides: Any) -> Any:
    """The certified stationary tube stage of TRANSITION on ``system`` (default
    :func:`transition_system`): L, K = -dlqr(Abar, Bbar, Q, R), the region box |x_M| <= 1.3,
    |x_T| <= 7 K (the mismatch is bounded over it)."""
    from tubempc.synthesis import dlqr
    from tubempc.tubes import design_tubes

    p = _params(overrides)
    s = transition_system(**overrides) if system is None else system
    K = -np.asarray(dlqr(s.A_nominal, s.B_nominal, p["Q"], p["R"])[0])
    rm, rt = (float(v) for v in p["region"])
    ie = np.asarray(p["initial_error"], dtype=float)
    return design_tubes(s, p["Q"], p["R"], p["stages"], Polytope.box(-ie, ie),
                        observer_gains=[np.array(p["L"], dtype=float)] * p["stages"],
                        feedback_gains=K, regions=[Polytope.box([-rm, -rt], [rm, rt])],
                        horizon=p["horizon"])


def transition_design(progress: Any = None, *, model: Any = None,
                      system: LPVSystem | None = None, **overrides: Any) -> Any:
    """The certified tracking design of the grade transition (a TrackingDesign).

    The residual proof is checked first ("W-residual"), then the tube conditions and the
    tracking conditions (TR-*) by :meth:`TrackingTubeMPC.design`; any failure raises
    :class:`~tubempc.errors.InfeasibleDesignError` naming the condition and its margin.
    """
    from tubempc.tracking import TrackingTubeMPC

    p = _params(overrides)
    m = transition_model(p["spread"]) if model is None else model
    s = transition_system(m, **overrides) if system is None else system
    require_residual(s, m, **overrides)
    tubes = transition_tubes(s, **overrides)
    lo, hi = (float(v) for v in p["reference_range"])
    return TrackingTubeMPC.design(
        s, p["Q"], p["R"], reference_range=Polytope.box([lo], [hi]),
        offset_weight=[[float(p["offset_weight"])]], tracked=[[0.0, 1.0]], tubes=tubes,
        horizon=p["horizon"], terminal_fraction=p["terminal_fraction"], progress=progress)
