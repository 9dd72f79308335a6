"""Case studies 3.1-3.4 of the report (sec. 4 (3)): tube MPC of the pilot fluidized-bed reactor.

The plant in closed loop is the nonlinear digital twin
(:class:`~tubempc.plants.fluidized_bed.FluidizedBedPlant`), not the LPV design model: a
:class:`~tubempc.sim.plants.CallablePlant` in deviation coordinates ``x = ([M] - M_s, T - T_s)``
integrates the ODE over each 60 s sample.  The controller is the off-line tube MPC of
docs/theory.md designed on the bed's LPV model (:func:`tubempc.cases.designs.case_3_system`),
acting on top of the equilibrium feedforward ``u_ff(theta)`` of
:mod:`tubempc.plants.bed_feedforward` (theta known from the measured weights lam): the applied
inlet air temperature is ``T_in = u_s + u_ff(theta) + u + d`` with ``u`` the tube controller's
output and ``d`` the inlet disturbance.  W holds the sampled bound of everything the design
model leaves out over the design box X x U, and X *is* that box, so the theorem's ``x_k in X``
keeps the plant where the bound was computed (docs/cases.md).  That residual bound is proven
(interval arithmetic on the twin's RK4 map, :mod:`tubempc.plants.bed_enclosure`), and a design
whose W does not hold it is refused (:func:`require_residual_budget`).

Case studies (the report isolates one uncertainty per case; all start from the same
estimate, 67 C, 3 K below the set point):

* 3.1 k_p x 0.8 .. 1.2, 3.2 dH x 0.8 .. 1.2 (constant over a run, no noise or disturbance);
* 3.3 bed temperature noise: Table 3.1's +-0.1 K and the report's "+-2 %" (of 70 C: 1.4 K);
* 3.4 inlet air disturbance: Table 3.1's +-0.2 K and "+-2 %" (of 52.1 C: 1.04 K);
* per case, the worst case: the adversarial scenario (time-varying k_p and dH at the corners,
  w and v at the vertices of their sets, chosen each step to push the tubes outward).

The +-2 % variants lie outside the W and V the design is certified for (no certified design
was found for them, docs/cases.md); they are simulated with the certified design anyway and
reported as such, with their own numbers.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.cases import designs
from tubempc.cases.figures import time_series_figure
from tubempc.control import Design, OfflineTubeMPC
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants import DEFAULT_FLUIDIZED_BED, BedDesignModel, FluidizedBedPlant
from tubempc.plants.bed_feedforward import (
    bed_feedforward_input,
    bed_theta_from_weights,
    feedforward_residual_bound,
)
from tubempc.sets import Polytope
from tubempc.sim import CallablePlant, simulate
from tubempc.sim.scenarios import Adversarial
from tubempc.tolerances import SUBSET_TOL

__all__ = ["STEPS", "SETTLE_STEPS", "START", "INITIAL_ERROR", "Case3", "BedScenario", "build",
           "bed_plant", "run", "setpoint_bound", "reproduce", "CASES", "RunSummary",
           "summarise", "certified", "physical_margin", "residual_budget_margin",
           "require_residual_budget", "ESTIMATED", "estimated_designs", "estimated_rows",
           "estimated_bound"]

#: Closed-loop length: 90 samples of 60 s = 90 min (the thermal time constant is 24 min).
STEPS = 90
#: The set-point error is measured after this many samples (30 min): the transient from the
#: start is not an error of regulation.
SETTLE_STEPS = 30
#: Initial estimate (deviations: [M] at its nominal value, bed at 67 C) and the true state's
#: offset from it (inside the initial error box of CASE_3: [M] +-0.5 mol/m3, T +-0.2 K).
START = np.array([0.0, -3.0])
INITIAL_ERROR = np.array([0.3, 0.1])
SEED = 20200503
KELVIN = 273.15
ADVERSARIAL_LABEL = ("adversarial worst case: k_p and dH at time-varying corners, inlet +-0.2 K,"
                     " noise +-0.1 K")


@dataclass(frozen=True)
class Case3:
    """The certified designs and the bed's LPV model.

    ``design``: Table 3.1's W and V (inlet +-0.2 K, noise +-0.1 K), used for every run but
    case 3.4's +-2 % one; ``inlet_design``: certified for the +-2 % inlet disturbance
    (designs.CASE_3_INLET_2PCT).
    """

    design: Design
    model: BedDesignModel
    inlet_design: Design | None = None


def _design(model: BedDesignModel, progress: Callable[..., None] | None = None,
            **overrides: Any) -> Design:
    p = dict(designs.CASE_3, **overrides)
    system = designs.case_3_system(p["noise_K"], p["inlet_K"], model=model)
    require_residual_budget(system.W, model, p["inlet_K"])
    return OfflineTubeMPC.design(system, p["Q"], p["R"], p["horizon"],
                                 tubes=designs.case_3_tubes(system, **overrides),
                                 progress=progress)


def build(progress: Callable[..., None] | None = None, *, variants: bool = True) -> Case3:
    """Design the case-3 controllers from the recorded parameters (off-line work only)."""
    model = designs.case_3_model()
    inlet = _design(model, progress, **designs.CASE_3_INLET_2PCT) if variants else None
    return Case3(design=_design(model, progress), model=model, inlet_design=inlet)


def bed_plant(design: Design, model: BedDesignModel, inlet_K: float,
              params: Any = DEFAULT_FLUIDIZED_BED) -> CallablePlant:
    """The nonlinear bed in the loop's deviation coordinates, with the feedforward.

    ``step(x, u, lam, w)``: theta = the factors of ``lam``; the bed integrates 60 s with
    inlet ``u_s + u_ff(theta) + u + w[1]`` (``w[1]`` the inlet disturbance, K; ``w[0]`` must be
    0: the plant's W is ``{0} x [-inlet_K, inlet_K]``).  ``output``: ``y = T - T_s + v``.
    X, U are the design's (the flags measure the theorem's conditions); the LPV model is passed
    on for the adversarial scenario.
    """
    if not (np.isfinite(inlet_K) and inlet_K >= 0):
        raise DimensionError(f"inlet_K must be a finite number >= 0; got {inlet_K!r}")
    system = design.system
    x_s, u_s, dt = model.x_s, model.u_s, model.dt_s

    def step(x: np.ndarray, u: np.ndarray, lam: np.ndarray, w: np.ndarray) -> np.ndarray:
        fk, fh = bed_theta_from_weights(model, lam)
        t_in = u_s + float(bed_feedforward_input(model, (fk, fh), params)[0]) + u[0] + w[1]
        return FluidizedBedPlant(params, fk, fh).step(x_s + x, t_in, 0.0, dt) - x_s

    def output(x: np.ndarray, lam: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.array([x[1] + v[0]])

    W = Polytope.box([0.0, -inlet_K], [0.0, inlet_K])
    return CallablePlant(step, output, 2, 1, 1, X=system.X, U=system.U, W=W, V=system.V,
                         model=system)


class BedScenario:
    """Constant factors (k_p, dH), inlet disturbance and noise uniform in their bounds.

    ``sample`` returns (lam of the factors, (0, d), (v,)); d, v ~ U[-bound, bound] (zero when
    the bound is 0).  Deterministic given the generator.
    """

    def __init__(self, model: BedDesignModel, k_p_factor: float = 1.0, dH_factor: float = 1.0,
                 inlet_K: float = 0.0, noise_K: float = 0.0) -> None:
        self.lam = np.asarray(model.weights(k_p_factor, dH_factor), dtype=float)
        self.inlet_K, self.noise_K = float(inlet_K), float(noise_K)

    def sample(self, k: int, info: Any, rng: np.random.Generator):
        d = rng.uniform(-self.inlet_K, self.inlet_K) if self.inlet_K > 0 else 0.0
        v = rng.uniform(-self.noise_K, self.noise_K) if self.noise_K > 0 else 0.0
        return self.lam.copy(), np.array([0.0, d]), np.array([v])


def run(case: Case3, scenario: Any, *, inlet_K: float, noise_K: float, steps: int = STEPS,
        seed: int = SEED, start: Any = START, initial_error: Any = INITIAL_ERROR,
        design: Design | None = None) -> Any:
    """One closed loop of the nonlinear bed with ``design`` (default ``case.design``).

    ``inlet_K`` sets the plant's W (``{0} x [-inlet_K, inlet_K]``) and ``noise_K`` its V, so
    the result's ``admissible`` flag says whether the run stayed inside what the scenario was
    told; whether that lies inside the certified sets is :func:`certified`.
    """
    design = case.design if design is None else design
    plant = bed_plant(design, case.model, inlet_K)
    plant.V = Polytope.box([-noise_K], [noise_K]) if noise_K > 0 else design.system.V
    xhat0 = np.asarray(start, dtype=float)
    return simulate(plant, design.controller(xhat0), xhat0 + initial_error, xhat0, steps,
                    scenario, rng=np.random.default_rng(seed))


def bed_panels(model: Any, bound: float) -> list[dict[str, Any]]:
    """The three panels of Figs. 4.10-4.13 (reactant concentration, bed temperature with the
    guaranteed band and the certified region, manipulated inlet air temperature), for
    :func:`tubempc.cases.figures.time_series_figure`; shared with the HIL runner."""
    p = DEFAULT_FLUIDIZED_BED
    T_s = model.x_s[1] - KELVIN
    xb = designs.CASE_3["x_box"]
    return [{"ylabel": "[M] (mol/m$^3$)", "label": "(a) reactant concentration"},
            {"ylabel": "bed temperature (°C)", "label": "(b) reactor temperature",
             "setpoint": T_s, "band": (T_s - bound, T_s + bound),
             "band_label": f"70 °C ± {bound:.2f} K (guaranteed, ultimate)",
             "hlines": [(T_s + xb[1], f"certified region 70 °C ± {xb[1]:g} K (x in X)"),
                        (T_s - xb[1], "")],
             "limits": (p.ambient_K - KELVIN, p.bed_safe_limit_K - KELVIN)},
            {"ylabel": "inlet air temperature (°C)", "label": "(c) manipulated air temperature",
             "limits": (p.ambient_K - KELVIN, p.inlet_max_K - KELVIN)}]


def setpoint_bound(design: Design) -> float:
    """Guaranteed ultimate bound on |T - 70 C| (K): h of Sb_N + St_N along +-e_T.

    The theorem drives the nominal state to the origin and keeps x - xbar in Sb_N + St_N, so
    this is the set-point error that the certificate allows once the nominal has converged.
    """
    last = design.stages[-1]
    tube = last.control_tube + last.estimation_tube
    return float(np.max(tube.support(np.array([[0.0, 1.0], [0.0, -1.0]]))))


@dataclass(frozen=True)
class RunSummary:
    """The numbers of one run for the table."""

    case: str
    scenario: str
    max_abs_setpoint_error_K: float
    min_constraint_margin: float
    violations: int
    certified: bool
    max_abs_setpoint_error_whole_run_K: float
    #: "measured": the feedforward design told the true theta; "estimated": the offset-free
    #: design that estimates the equilibrium shift from the bed temperature alone.
    parameter_information: str = "measured"


#: The offset-free designs without the oracle (docs/theory.md, "Bed without the oracle"): case
#: -> (factor box lower, upper, the region |x_M - c_M|, |x_T| their g bound is proven on, the
#: varied factor's column, the g-bound levels of the certified transient from START or None).
#: 3.2's transient is certified: its runs start at START like every other row. 3.1's is not
#: (the reachable sets do not enter the stationary tubes within 250 samples), so its runs start
#: inside the stationary tubes (a random vertex of half St_N and half Sb_N).
ESTIMATED: dict[str, tuple] = {
    "3.1": ((0.8, 1.0), (1.2, 1.0 + 1e-9), (1.5, 1.5), 0, None),
    "3.2": ((1.0, 0.8), (1.0 + 1e-9, 1.2), (1.0, 2.5), 1,
            ((1.5, 4.0, 16.0), (2.0, 6.0, 22.0), (3.0, 8.0, 28.0))),
}


def estimated_designs() -> dict[str, tuple[BedDesignModel, Any, Any]]:
    """The certified offset-free designs of :data:`ESTIMATED`: (model, stationary stage,
    transient certificate from START or None)."""
    from tubempc.plants import bed_design_model
    from tubempc.plants.bed_offset_free import stationary_offset_free
    from tubempc.plants.bed_offset_free_loop import transient_offset_free
    from tubempc.systems.parameters import ParameterBox

    out = {}
    for name, (lo, hi, region, _, levels) in ESTIMATED.items():
        m = bed_design_model(box=ParameterBox(lo, hi))
        st = stationary_offset_free(m, x_region=region)
        if not st.ok:
            raise InfeasibleDesignError(f"case {name} without the oracle: the stationary "
                                        f"certificate fails ({st.margins})",
                                        condition=min(st.margins, key=st.margins.get),
                                        margin=min(st.margins.values()))
        tc = None if levels is None else transient_offset_free(
            m, st, START, np.abs(INITIAL_ERROR) + _INITIAL_ERROR_SLACK, levels)
        out[name] = (m, st, tc)
    return out


#: The transient is certified for true states within |x0 - xhat0| <= |INITIAL_ERROR| + this
#: (a box around the one start the runs use).
_INITIAL_ERROR_SLACK = 0.1


def estimated_bound(st: Any, tc: Any) -> float:
    """Guaranteed |T - 70 C| from SETTLE_STEPS on: the transient's bounds, then St/Sb's."""
    if tc is None:
        return float(st.setpoint_bound)
    return float(max(tc.T_bound(k, st.setpoint_bound) for k in range(SETTLE_STEPS, STEPS + 1)))


def estimated_rows(designs_: dict[str, tuple[BedDesignModel, Any]], seed: int = SEED
                   ) -> list[RunSummary]:
    """Closed loops of the offset-free designs on the nonlinear twin, factor 0.8, 1.0, 1.2 of
    the varied parameter, inlet +-0.2 K and noise +-0.1 K at their vertices, STEPS samples;
    from START where the transient is certified, else from inside the stationary tubes."""
    from tubempc.plants.bed_offset_free_loop import simulate_offset_free

    p, rng, rows = DEFAULT_FLUIDIZED_BED, np.random.default_rng(seed), []
    for name, (m, st, tc) in designs_.items():
        col = ESTIMATED[name][3]
        for f in (0.8, 1.0, 1.2):
            factors = np.ones(2)
            factors[col] = f
            run = simulate_offset_free(m, st, factors, STEPS, rng, transient=tc,
                                       initial_error=INITIAL_ERROR)
            T = run.x[:-1, 1] + m.x_s[1]
            t_in = m.u_s + run.u + run.w
            margin = np.minimum.reduce([p.bed_safe_limit_K - T, T - p.ambient_K,
                                        p.inlet_max_K - t_in, t_in - p.ambient_K])
            err = np.abs(run.x[:, 1])
            start = "from 67 C" if tc is not None else "stationary stage only"
            label = (f"{('k_p', 'dH')[col]} x{f:.1f}, theta estimated ({start}, bound "
                     f"{estimated_bound(st, tc):.2f} K after {SETTLE_STEPS} min)")
            rows.append(RunSummary(name, label, float(err[SETTLE_STEPS:].max()),
                                   float(margin.min()),
                                   run.violations + int(np.count_nonzero(margin < 0.0)), True,
                                   float(err.max()), "estimated"))
    return rows


def physical_margin(case: Case3, result: Any) -> np.ndarray:
    """Margin (K) of every sample to the physical limits: bed T in [25, 85] C, T_in in
    [25, 90] C (the applied inlet includes the feedforward and the disturbance)."""
    p, m = DEFAULT_FLUIDIZED_BED, case.model
    T = np.asarray(result.x)[:-1, 1] + m.x_s[1]
    theta = bed_theta_from_weights(m, np.asarray(result.lam))
    t_in = m.u_s + bed_feedforward_input(m, theta) + np.asarray(result.u)[:, 0] \
        + np.asarray(result.w)[:, 1]
    return np.minimum.reduce([p.bed_safe_limit_K - T, T - p.ambient_K,
                              p.inlet_max_K - t_in, t_in - p.ambient_K])


def summarise(case: Case3, label: str, scenario: str, result: Any, certified: bool
              ) -> RunSummary:
    """Set-point error after SETTLE_STEPS, physical margin, theorem + physical violations."""
    T_err = np.abs(np.asarray(result.x)[:, 1])
    margin = physical_margin(case, result)
    theorem = int(sum(result.violations().values()))
    # A run the controller stopped (no feasible stage problem: possible only outside the
    # certified W and V) counts as one more violation; before SETTLE_STEPS it has no settled
    # set-point error (NaN in the table).
    stopped = int(result.stop_reason is not None)
    settled = T_err[SETTLE_STEPS:]
    return RunSummary(label, scenario, float(settled.max()) if settled.size else float("nan"),
                      float(margin.min()),
                      theorem + int(np.count_nonzero(margin < 0.0)) + stopped, certified,
                      float(T_err.max()))


#: case -> (figure, title, list of (scenario label, BedScenario kwargs, inlet_K, noise_K)).
CASES: dict[str, tuple[str, str, list[tuple[str, dict[str, float], float, float]]]] = {
    "3.1": ("fig-4-10", "Fig. 4.10: uncertain reaction rate constant $k_p$",
            [(f"k_p x{f:.1f}", {"k_p_factor": f}, 0.0, 0.0) for f in (0.8, 0.9, 1.0, 1.1, 1.2)]),
    "3.2": ("fig-4-11", r"Fig. 4.11: uncertain heat of reaction $\Delta H$",
            [(f"dH x{f:.1f}", {"dH_factor": f}, 0.0, 0.0) for f in (0.8, 0.9, 1.0, 1.1, 1.2)]),
    "3.3": ("fig-4-12", "Fig. 4.12: bed temperature measurement noise",
            [("noise +-0.1 K", {"noise_K": 0.1}, 0.0, 0.1),
             ("noise +-2 % (1.4 K)", {"noise_K": designs.CASE_3_NOISE_2PCT_K}, 0.0,
              designs.CASE_3_NOISE_2PCT_K)]),
    "3.4": ("fig-4-13", "Fig. 4.13: inlet air temperature disturbance",
            [("inlet +-0.2 K", {"inlet_K": 0.2}, 0.2, 0.0),
             ("inlet +-2 % (1.04 K)", {"inlet_K": designs.CASE_3_INLET_2PCT_K},
              designs.CASE_3_INLET_2PCT_K, 0.0)]),
}


def residual_budget_margin(W: Polytope, model: BedDesignModel, inlet_K: float) -> float:
    """Smallest margin (in W's units, mol/m3 or K) by which the box of W holds the *proven*
    feedforward residual bound over the design box plus the inlet disturbance through every
    B_j; negative when the proof exceeds W's budget.

    The residual is bounded over |u| <= u_box + max(inlet_K, CASE_3's inlet): a bound over a
    larger input range holds on the smaller one, and it is the bound the design itself used.
    """
    p = designs.CASE_3
    xb = np.asarray(p["x_box"], dtype=float)
    ub = float(p["u_box"]) + max(float(inlet_K), float(p["inlet_K"]))
    res = feedforward_residual_bound(model, -xb, xb, [-ub], [ub])
    need = np.max(np.abs(model.B[:, :, 0]), axis=0) * inlet_K
    W_lb, W_ub = W.bounding_box()
    return float(min(np.min(W_ub - (res.ub + need)), np.min((res.lb - need) - W_lb)))


def require_residual_budget(W: Polytope, model: BedDesignModel, inlet_K: float) -> float:
    """:func:`residual_budget_margin`, raising InfeasibleDesignError (condition "W-residual")
    when it is negative: a design whose W does not hold the proven residual is refused."""
    margin = residual_budget_margin(W, model, inlet_K)
    # W's bounding box comes from LPs: a W built as exactly this bound reads back within
    # SUBSET_TOL of it, which is not a violation.
    if margin < -SUBSET_TOL:
        raise InfeasibleDesignError(
            f"the proven feedforward residual bound plus the inlet disturbance (+-{inlet_K} K) "
            f"exceeds W by {-margin:.4g}: W must grow, or the design box (CASE_3 x_box, u_box) "
            "shrink", condition="W-residual", margin=margin)
    return margin


def certified(design: Design, model: BedDesignModel, inlet_K: float, noise_K: float) -> bool:
    """Whether noise within +-noise_K lies in the design's V and the inlet disturbance
    within +-inlet_K, through every B_j, fits in its W beside the proven residual bound."""
    V_lb, V_ub = design.system.V.bounding_box()
    if noise_K > min(-V_lb[0], V_ub[0]):
        return False
    return residual_budget_margin(design.system.W, model, inlet_K) >= -SUBSET_TOL


def _series(case: Case3, result: Any) -> np.ndarray:
    """Columns: [M] (mol/m3), T (C), T_in (C) per sample (T, 3)."""
    m = case.model
    x = np.asarray(result.x)[:-1]
    theta = bed_theta_from_weights(m, np.asarray(result.lam))
    t_in = m.u_s + bed_feedforward_input(m, theta) + np.asarray(result.u)[:, 0] \
        + np.asarray(result.w)[:, 1]
    return np.column_stack([x[:, 0] + m.x_s[0], x[:, 1] + m.x_s[1] - KELVIN, t_in - KELVIN])


def reproduce(out_dir: str | Path, progress: Callable[..., None] | None = None
              ) -> dict[str, Path]:
    """Write Figs. 4.10-4.13 of both designs (``fig-4-1x-measured.png``: feedforward on the
    measured theta; ``fig-4-1x-estimated.png``: theta estimated from T only,
    :mod:`tubempc.cases.case_3_estimated`), table-case-3.csv/.md, design.json, summary.json."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    case = build(progress)
    design, m = case.design, case.model
    bound = setpoint_bound(design)
    written: dict[str, Path] = {}
    rows: list[RunSummary] = []
    t_min = np.arange(STEPS) * m.dt_s / 60.0
    for name, (fig, title, variants) in CASES.items():
        series = []
        for label, kw, inlet, noise in variants:
            use = design
            if inlet > designs.CASE_3["inlet_K"] and case.inlet_design is not None:
                use, label = case.inlet_design, label + ", its own design"
            res = run(case, BedScenario(m, **kw), inlet_K=inlet, noise_K=noise, design=use)
            cert = certified(use, m, inlet, noise)
            rows.append(summarise(case, name, label + ("" if cert else " (not certified)"),
                                  res, cert))
            series.append((label + ("" if cert else " (outside certified V/W)"),
                           _series(case, res)))
        # the feedforward design told theta ("measured"); case_3_estimated draws the
        # design that sees T only, as fig-4-1x-estimated.png
        written[f"{fig}-measured"] = time_series_figure(
            t_min, series, out / f"{fig}-measured.png",
            title=f"{title} (case study {name}, feedforward on the measured theta)",
            time_label="time (min)",
            panels=bed_panels(m, bound))
    # The worst case over the whole certified uncertainty (one run for all four cases):
    # time-varying k_p and dH at the corners, inlet +-0.2 K and noise +-0.1 K at their vertices.
    inlet, noise = designs.CASE_3["inlet_K"], designs.CASE_3["noise_K"]
    res = run(case, Adversarial(bed_plant(design, m, inlet)), inlet_K=inlet, noise_K=noise)
    rows.append(summarise(case, "3.1-3.4", ADVERSARIAL_LABEL, res, True))
    estimated = estimated_designs()
    rows += estimated_rows(estimated)
    from tubempc.cases.case_3_estimated import estimated_figures

    figures, figure_rows = estimated_figures(out, estimated, SEED + 1)
    written.update(figures)
    rows += figure_rows
    # the +-2 % cases with the instrumentation change that certifies them (a heater-power
    # meter; docs/theory.md "The +-2 % noise cases: instrumentation"): 300 twin runs each
    from tubempc.plants.bed_instrumentation_loop import engineered_variant_rows

    rows += engineered_variant_rows(seed=SEED + 2)
    _write_table(out, rows, bound)
    written["table-case-3.csv"] = out / "table-case-3.csv"
    written["table-case-3.md"] = out / "table-case-3.md"
    written["design"] = design.save(out / "design.json")
    if case.inlet_design is not None:
        written["design-inlet-2pct"] = case.inlet_design.save(out / "design-inlet-2pct.json")
    summary = {"setpoint_error_bound_K": bound,
               "setpoint_error_bound_inlet_2pct_K": None if case.inlet_design is None
               else setpoint_bound(case.inlet_design), "steps": STEPS, "settle_steps": SETTLE_STEPS,
               "dt_s": m.dt_s, "start": START.tolist(), "initial_error": INITIAL_ERROR.tolist(),
               "seed": SEED, "W": [b.tolist() for b in design.system.W.bounding_box()],
               "V": [b.tolist() for b in design.system.V.bounding_box()],
               "X": [b.tolist() for b in design.system.X.bounding_box()],
               "U": [b.tolist() for b in design.system.U.bounding_box()],
               "setpoint_error_bound_estimated_K": {k: estimated_bound(st, tc)
                                                    for k, (_, st, tc) in estimated.items()},
               "estimated_transient_steps": {k: None if tc is None else tc.steps
                                             for k, (_, _, tc) in estimated.items()},
               "rows": [r.__dict__ for r in rows]}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    written["summary"] = out / "summary.json"
    return written


def _write_table(out: Path, rows: list[RunSummary], bound: float) -> None:
    columns = ["case", "scenario", "parameter_information", "max_abs_setpoint_error_K",
               "min_constraint_margin", "violations"]
    with open(out / "table-case-3.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for r in rows:
            writer.writerow([r.case, r.scenario, r.parameter_information,
                             f"{r.max_abs_setpoint_error_K:.4f}",
                             f"{r.min_constraint_margin:.3f}", r.violations])
    lines = ["# Case 3: tube MPC of the nonlinear pilot fluidized bed (set point 70 C)", "",
             f"Set-point error = max |T - 70 C| after {SETTLE_STEPS} min of a {STEPS}-min run; "
             f"guaranteed ultimate bound {bound:.3f} K (Sb_N + St_N along T). Constraint margin"
             " = smallest distance (K) to bed T in [25, 85] C and inlet in [25, 90] C. "
             "Violations = theorem flags failed + physical limits crossed.", "",
             "| case | scenario | parameters | set-point error (K) | whole run (K) | margin (K) | "
             "violations | certified |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.case} | {r.scenario} | {r.parameter_information} | "
                     f"{r.max_abs_setpoint_error_K:.3f} | "
                     f"{r.max_abs_setpoint_error_whole_run_K:.3f} | "
                     f"{r.min_constraint_margin:.2f} | {r.violations} | "
                     f"{'yes' if r.certified else 'no'} |")
    (out / "table-case-3.md").write_text("\n".join(lines) + "\n")
