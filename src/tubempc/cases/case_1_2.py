"""Case study 1.2 of the report (sec. 4 (1), eqs. 4.4-4.5): the CSTR of Wan & Kothare (2002).

What is sound, and what is not (docs/cases.md):

* The report's setting (Euler design model, alpha, beta in [1, 5], |w|, |v| <= 0.01) cannot be
  certified in docs/theory.md's reading: :func:`report_setting_failures` records the failing
  condition and margin, for the Euler model as the report has it and for the exact-ZOH corner
  models with W enlarged by the proven design-model error bound (what the guarantee needs
  when the plant is the exact ZOH model).
* Fig. 4.7 is reproduced with a clearly labelled *certified variant*
  (:data:`tubempc.cases.designs.CASE_1_2_ZOH`): the same start (-0.3, -1), noise, U, initial
  error and horizon, but the parameter box narrowed to alpha, beta in [2.7, 3.3] (+-10 % about
  the report's 3, 3), the exact-ZOH corner models as design model, W = the report's W plus the
  proven model-error bound, and X bounded below (x1 >= -0.4, x2 >= -3) where that bound holds.
* The simulated plant is the exact ZOH model at the true (alpha, beta), varying every sample
  within the box (:class:`CSTRScenario`, or the adversary at the corners), never the Euler
  model; it is a :class:`~tubempc.sim.plants.CallablePlant`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.cases import designs
from tubempc.cases.figures import scheduled_trajectory_figure, trajectory_figure
from tubempc.control import Design, OfflineTubeMPC
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants import cstr_euler_error_bound, cstr_lpv_system, cstr_zoh
from tubempc.plants import cstr_parameter_box as plant_box
from tubempc.sets import Polytope
from tubempc.sim import CallablePlant, LPVPlant, simulate
from tubempc.systems import ParameterBox

__all__ = ["STEPS", "SEED", "INITIAL_ERROR", "Case12", "CSTRScenario", "build", "cstr_plant",
           "run", "report_setting_failures", "reproduce", "scheduled_certified_range",
           "widest_certified_box", "zoh_limits", "ZOH_RCI_PROBES"]

#: Closed-loop length (0.15 min samples): 30 samples = 4.5 min, long enough for the nominal
#: state to reach the terminal set from (-0.3, -1).
STEPS = 30
SEED = 20200502
#: x0 = xhat0 + this: a point of the initial error box (0.01), as the report's Fig. 4.7.
INITIAL_ERROR = np.array([0.008, -0.008])


@dataclass(frozen=True)
class Case12:
    """The certified variant's design and its parameter box."""

    design: Design
    box: ParameterBox


def build(progress: Callable[..., None] | None = None) -> Case12:
    """Design the certified variant from the recorded parameters (off-line work only)."""
    p = designs.CASE_1_2_ZOH
    system = designs.case_1_2_zoh_system()
    design = OfflineTubeMPC.design(system, p["Q"], p["R"], p["horizon"],
                                   tubes=designs.case_1_2_zoh_tubes(system), progress=progress)
    return Case12(design=design, box=plant_box(*p["alpha_beta"]))


def cstr_plant(design: Design, box: ParameterBox, noise: float) -> CallablePlant:
    """The exact ZOH CSTR at the true (alpha, beta) = ``lam @ corners`` (exact for bilinear
    weights), x+ = Ad(theta) x + Bd(theta) u + w, y = x + v; W, V the report's boxes of
    half-width ``noise``; X, U the design's; the design model for the adversary."""
    if not (np.isfinite(noise) and noise > 0):
        raise DimensionError(f"noise must be a finite number > 0; got {noise!r}")
    corners = np.asarray(box.corners, dtype=float)

    def step(x: np.ndarray, u: np.ndarray, lam: np.ndarray, w: np.ndarray) -> np.ndarray:
        a, b = lam @ corners
        Ad, Bd = cstr_zoh(a, b)
        return Ad @ x + Bd @ u + w

    def output(x: np.ndarray, lam: np.ndarray, v: np.ndarray) -> np.ndarray:
        return x + v

    n = Polytope.box([-noise, -noise], [noise, noise])
    system = design.system
    return CallablePlant(step, output, 2, 1, 2, X=system.X, U=system.U, W=n, V=n, model=system)


class CSTRScenario:
    """(alpha, beta) uniform in the box every sample (lam = its bilinear weights, so the plant
    and the controller see the same parameter), w and v uniform in the report's boxes."""

    def __init__(self, box: ParameterBox, noise: float) -> None:
        self.box, self.noise = box, float(noise)

    def sample(self, k: int, info: Any, rng: np.random.Generator):
        theta = rng.uniform(self.box.lower, self.box.upper)
        lam = np.asarray(self.box.weights(theta), dtype=float)
        return lam, rng.uniform(-self.noise, self.noise, 2), rng.uniform(-self.noise,
                                                                          self.noise, 2)


def run(case: Case12, scenario: Any, *, steps: int = STEPS, seed: int = SEED,
        start: Any = None, initial_error: Any = INITIAL_ERROR) -> Any:
    """One closed loop of the exact ZOH plant with the certified variant."""
    p = designs.CASE_1_2_ZOH
    xhat0 = np.asarray(p["start"] if start is None else start, dtype=float)
    plant = cstr_plant(case.design, case.box, p["noise"])
    return simulate(plant, case.design.controller(xhat0), xhat0 + initial_error, xhat0, steps,
                    scenario, rng=np.random.default_rng(seed))


def _failure(label: str, build_fn: Callable[[], Any]) -> dict[str, Any]:
    try:
        build_fn()
    except InfeasibleDesignError as exc:
        return {"setting": label, "certified": False, "condition": exc.condition,
                "margin": exc.margin, "message": str(exc)}
    return {"setting": label, "certified": True}


def report_setting_failures() -> list[dict[str, Any]]:
    """The report's setting, tried in two readings; each entry names the failing condition.

    1. Euler design model, alpha, beta in [1, 5], W = V = 0.01 (designs.case_1_2_tubes).
    2. Exact-ZOH corner models of [1, 5], W = 0.01 + the proven ZOH model-error bound over the
       variant's X x U (what covering the simulated plant needs), with the variant's gains and
       regions.
    """
    out = [_failure("report: Euler model, alpha, beta in [1, 5], |w|, |v| <= 0.01",
                    designs.case_1_2_tubes)]
    p = dict(designs.CASE_1_2_ZOH, alpha_beta=((1.0, 5.0), (1.0, 5.0)))

    def zoh_full() -> Any:
        system = designs.case_1_2_zoh_system(p)
        return designs.case_1_2_zoh_tubes(system)

    out.append(_failure("exact-ZOH corners of alpha, beta in [1, 5], W = 0.01 + model-error "
                        "bound", zoh_full))
    return out


def _box_ok(build: Callable[[float], Any], lower: float
            ) -> tuple[bool, float | None, float | None]:
    """(certified with the start feasible, min margin, start margin) of ``build(lower)``."""
    try:
        d = build(lower)
    except InfeasibleDesignError:
        return False, None, None
    start = d.start_margin(designs.CASE_1_2_SCHEDULED["start"])
    return start >= 0.0, d.min_margin, start


def widest_certified_box(build: Callable[[float], Any], lo_ok: float, lo_bad: float, *,
                         tol: float = 0.01, design_model: str = "euler",
                         method: str = "scheduled", verbose: bool = False) -> dict[str, Any]:
    """The widest box alpha, beta in [lo, 6 - lo] (about the report's 3, 3) for which
    ``build(lo)`` returns a certified design with the report's start feasible, by bisection on
    lo between ``lo_ok`` (certified) and ``lo_bad`` (not) to ``tol``.

    Returns ``{design_model, method, alpha, beta, start_feasible, min_margin, start_margin,
    steps}``; ``steps`` lists every (lo, certified) tried.

    Raises
    ------
    InfeasibleDesignError
        When ``lo_ok`` itself is not certified with the start feasible.
    """
    ok, margin, start = _box_ok(build, lo_ok)
    if not ok:
        raise InfeasibleDesignError(f"the {method} design ({design_model}) is not certified "
                                    f"with the start feasible on [{lo_ok}, {6.0 - lo_ok}]",
                                    condition="range")
    good, m, st = _box_ok(build, lo_bad)
    steps = [(lo_ok, True), (lo_bad, good)]
    if good:  # the wider end is certified already
        lo_ok, margin, start = lo_bad, m, st
    while lo_ok - lo_bad > tol:
        mid = 0.5 * (lo_ok + lo_bad)
        good, m, st = _box_ok(build, mid)
        steps.append((mid, good))
        if verbose:
            print(f"{design_model}: alpha, beta in [{mid:.4f}, {6.0 - mid:.4f}]: "
                  f"{'certified, start feasible' if good else 'not certified'}", flush=True)
        if good:
            lo_ok, margin, start = mid, m, st
        else:
            lo_bad = mid
    lo_rec = math.ceil(lo_ok * 1e6) / 1e6  # rounded inward: the recorded box lies inside
    box = [lo_rec, 6.0 - lo_rec]
    return {"design_model": design_model, "method": method, "alpha": box, "beta": box,
            "start_feasible": True, "min_margin": margin, "start_margin": start,
            "steps": steps}


def scheduled_certified_range(lo_ok: float = 1.2, lo_bad: float = 1.0, *, tol: float = 0.01,
                              scales: Any = None, transient: int | None = None,
                              design_model: str = "euler",
                              verbose: bool = False) -> dict[str, Any]:
    """:func:`widest_certified_box` of the scheduled family with the report's W, V, U, start
    and initial error: on the Euler design model with the gains and transient stages of
    designs.CASE_1_2_SCHEDULED (``design_model="euler"``), or on the exact-ZOH reading of
    designs.CASE_1_2_SCHEDULED_ZOH (``"zoh"``); ``scales`` and ``transient`` replace the
    recorded gains and transient count (``transient`` for the Euler reading only)."""
    if design_model == "euler":
        def build(lo: float) -> Any:
            return designs.case_1_2_scheduled_design(lo, 6.0 - lo, scales, transient)
    elif design_model == "zoh":
        if transient is not None:
            raise DimensionError("transient is recorded for the ZOH reading "
                                 "(CASE_1_2_SCHEDULED_ZOH); pass transient=None")

        def build(lo: float) -> Any:
            return designs.case_1_2_scheduled_zoh_design(lo, 6.0 - lo, scales)
    else:
        raise DimensionError(f"design_model must be 'euler' or 'zoh'; got {design_model!r}")
    return widest_certified_box(build, lo_ok, lo_bad, tol=tol, design_model=design_model,
                                verbose=verbose)


#: Boxes [lo, 6 - lo] at which :func:`zoh_limits` evaluates the maximal RCI set of the ZOH
#: reading: the report's box, and the two ends of the bracket (found by bisection to 0.0034 with
#: `python -m tubempc.cases.case_1_2`) where the start leaves it.
ZOH_RCI_PROBES = (1.0, 1.7782, 1.7816)


def zoh_limits(probes: Sequence[float] = ZOH_RCI_PROBES) -> list[dict[str, Any]]:
    """What no controller can do in the exact-ZOH reading, by computation.

    For each lower end lo, the outer bound of the maximal robust control invariant set
    (:func:`tubempc.tubes.bounds.maximal_rci_outer`: state feedback, lam measured, B varying
    as the corner models have it, w in the reading's W = noise + the proven interpolation
    bound; so an upper bound on every output-feedback design of either family) of
    designs.case_1_2_zoh_reading_system(lo, 6 - lo): empty, or whether the report's start lies
    in it. An empty bound, or a start outside it, proves that no controller is certifiable on
    that box in this reading.
    """
    from tubempc.tubes.bounds import maximal_rci_outer

    start = np.asarray(designs.CASE_1_2_SCHEDULED_ZOH["start"], dtype=float)
    out = []
    for lo in probes:
        bound = maximal_rci_outer(designs.case_1_2_zoh_reading_system(lo, 6.0 - lo))
        empty = bool(bound.set.is_empty)
        out.append({"alpha": [lo, 6.0 - lo], "beta": [lo, 6.0 - lo],
                    "maximal_rci_empty": empty, "iterations": bound.iterations,
                    "converged": bool(bound.converged),
                    "area": None if empty else float(bound.volume),
                    "start_in_maximal_rci": (not empty) and bool(bound.set.contains(start))})
    return out


def _error_bound(p: dict) -> dict[str, Any]:
    box = plant_box(*p["alpha_beta"])
    u_lb, u_ub = cstr_lpv_system().U.bounding_box()
    err = cstr_euler_error_bound(p["x_lb"], p["x_ub"], u_lb, u_ub, box=box, design="zoh",
                                 grid_points=p["error_grid_points"])
    return {"lb": err.lb.tolist(), "ub": err.ub.tolist()}


def reproduce(out_dir: str | Path, progress: Callable[..., None] | None = None
              ) -> dict[str, Path]:
    """Write fig-4-7.png, design.json and summary.json (the variant and the failures)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = designs.CASE_1_2_ZOH
    case = build(progress)
    result = run(case, CSTRScenario(case.box, p["noise"]))
    written: dict[str, Path] = {}
    (a0, a1), (b0, b1) = p["alpha_beta"]
    written["fig-4-7"] = trajectory_figure(
        result, case.design, out / "fig-4-7.png",
        title=("Fig. 4.7 (certified variant): CSTR from $\\hat{x}_0$ = (-0.3, -1), exact ZOH "
               f"plant,\n$\\alpha, \\beta \\in$ [{a0:g}, {a1:g}] x [{b0:g}, {b1:g}] "
               "(report: [1, 5]$^2$), W = 0.01 + model-error bound"),
        axis_labels=("$x_1 = C_A - C_{As}$ (kmol/m$^3$)", "$x_2 = T - T_s$ (K)"),
        window=((p["x_lb"][0], 0.12), (-1.9, 1.4)))
    written["design"] = case.design.save(out / "design.json")
    last = case.design.stages[-1]
    summary = {
        "variant": {k: (np.asarray(v).tolist() if isinstance(v, (tuple, np.ndarray)) else v)
                    for k, v in p.items() if k not in ("Q", "R")},
        "differs_from_report": {
            "parameter_box": "alpha, beta in [2.7, 3.3] (report: [1, 5])",
            "design_model": "exact-ZOH corner models (report: Euler at 0.15 min)",
            "W": "report's |w| <= 0.01 plus the proven model-error bound "
                 f"{_error_bound(p)}",
            "X": "report's X with x1 >= -0.4, x2 >= -3 added (the error bound's region)"},
        "W": [b.tolist() for b in case.design.system.W.bounding_box()],
        "report_setting": report_setting_failures(),
        "closed_loop": {"steps": STEPS, "seed": SEED, "initial_error": INITIAL_ERROR.tolist(),
                        "violations": result.violations(), "all_hold": result.all_hold,
                        "final_x": np.asarray(result.x[-1]).tolist()},
        "stationary_tubes_bbox": {
            "estimation": [b.tolist() for b in last.estimation_tube.bounding_box()],
            "control": [b.tolist() for b in last.control_tube.bounding_box()]},
        "regions_per_stage": [s.law.n_regions for s in case.design.stages],
    }
    scheduled, sched_summary = _scheduled_part(out, written)
    summary["scheduled"] = sched_summary
    zoh_summary = _scheduled_zoh_part(out, written)
    summary["scheduled_zoh"] = zoh_summary
    summary["certified_ranges"] = [
        {"design_model": "zoh", "method": "offline-tube",
         "alpha": list(p["alpha_beta"][0]), "beta": list(p["alpha_beta"][1]),
         "start_feasible": True, "min_margin": case.design.min_margin},
        {k: v for k, v in sched_summary["certified_range"].items() if k != "steps"},
        sched_summary["uniform_gain_range"],
        zoh_summary["certified_range"]]
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    written["summary"] = out / "summary.json"
    return written


def _scheduled_part(out: Path, written: dict[str, Path]) -> tuple[Any, dict[str, Any]]:
    """The scheduled family on the report's Euler reading: the widest certified box (the
    recorded one, re-certified), its closed loop on the design model from the report's start
    under the adversary, fig-4-7-scheduled.png."""
    from tubempc.scheduled.adversary import ScheduledAdversary

    p = designs.CASE_1_2_SCHEDULED
    d = designs.case_1_2_scheduled_design()
    start = np.asarray(p["start"], dtype=float)
    ctrl = d.controller(start)
    loop = simulate(LPVPlant(d.system), ctrl, start + INITIAL_ERROR, start, STEPS,
                    ScheduledAdversary(d, ctrl, random_fraction=0.5),
                    rng=np.random.default_rng(SEED))
    (a0, a1), _ = p["alpha_beta"]
    written["fig-4-7-scheduled"] = scheduled_trajectory_figure(
        loop, d, out / "fig-4-7-scheduled.png",
        title=("Fig. 4.7 (scheduled tubes): CSTR from $\\hat{x}_0$ = (-0.3, -1), Euler model "
               f"as the report,\n$\\alpha, \\beta \\in$ [{a0:g}, {a1:g}]$^2$, "
               "|w|, |v| <= 0.01 (the report's), adversarial lam, w, v"),
        axis_labels=("$x_1 = C_A - C_{As}$ (kmol/m$^3$)", "$x_2 = T - T_s$ (K)"),
        window=((-0.35, 0.12), (-8.0, 1.5)))
    try:
        full = designs.case_1_2_scheduled_design(1.0, 5.0)
        fs = full.start_margin(start)
        report_box = {"alpha": [1.0, 5.0], "beta": [1.0, 5.0], "certified": True,
                      "min_margin": full.min_margin, "start_margin": fs,
                      "start_feasible": fs >= 0}
    except InfeasibleDesignError as exc:
        report_box = {"alpha": [1.0, 5.0], "beta": [1.0, 5.0], "certified": False,
                      "condition": exc.condition, "margin": exc.margin,
                      "start_feasible": False}
    rng_box = {"design_model": "euler", "method": "scheduled", "alpha": [a0, a1],
               "beta": [a0, a1], "start_feasible": True, "min_margin": d.min_margin,
               "start_margin": d.start_margin(start)}
    uni = designs.CASE_1_2_SCHEDULED_UNIFORM
    (u0, u1), _ = uni["alpha_beta"]
    du = designs.case_1_2_scheduled_design(u0, u1, uni["observer_scales"])
    uniform = {"design_model": "euler", "method": "scheduled (one gain g11 = 0.05)",
               "alpha": [u0, u1], "beta": [u0, u1],
               "start_feasible": du.start_margin(start) >= 0, "min_margin": du.min_margin,
               "start_margin": du.start_margin(start)}
    return d, {
        "certified_range": rng_box, "uniform_gain_range": uniform,
        "report_box": report_box,
        "estimation_tube_bbox": [b.tolist() for b in d.estimation_tube.bounding_box()],
        "terminal_set_bbox": [b.tolist() for b in d.terminal_set.bounding_box()],
        "regions_per_stage": [st.law.n_regions for st in d.stages],
        "closed_loop": {"steps": STEPS, "seed": SEED, "scenario": "ScheduledAdversary "
                        "(half the steps random)", "violations": loop.violations(),
                        "all_hold": loop.all_hold,
                        "final_x": np.asarray(loop.x[-1]).tolist()},
        "stages": d.n_stages, "transient_stages": p["transient"],
        "observer_scales": list(p["observer_scales"]),
        "bisection": "python -m tubempc.cases.case_1_2 (scheduled_certified_range)",
    }


def _scheduled_zoh_part(out: Path, written: dict[str, Path]) -> dict[str, Any]:
    """The scheduled family in the exact-ZOH reading: the widest certified box (the recorded
    one, re-certified), its closed loop on the exact ZOH plant from the report's start, the
    computed limits of the reading (:func:`zoh_limits`), fig-4-7-scheduled-zoh.png."""
    p = designs.CASE_1_2_SCHEDULED_ZOH
    d = designs.case_1_2_scheduled_zoh_design()
    start = np.asarray(p["start"], dtype=float)
    box = plant_box(*p["alpha_beta"])
    loop = simulate(cstr_plant(d, box, p["noise"]), d.controller(start),
                    start + INITIAL_ERROR, start, STEPS, CSTRScenario(box, p["noise"]),
                    rng=np.random.default_rng(SEED))
    (a0, a1), _ = p["alpha_beta"]
    written["fig-4-7-scheduled-zoh"] = scheduled_trajectory_figure(
        loop, d, out / "fig-4-7-scheduled-zoh.png",
        title=("Fig. 4.7 (scheduled tubes, exact-ZOH plant): CSTR from $\\hat{x}_0$ = "
               f"(-0.3, -1),\n$\\alpha, \\beta \\in$ [{a0:g}, {a1:g}]$^2$ (report: [1, 5]$^2$), "
               "W = 0.01 + proven model-error bounds"),
        axis_labels=("$x_1 = C_A - C_{As}$ (kmol/m$^3$)", "$x_2 = T - T_s$ (K)"),
        window=((p["x_lb"][0], 0.12), (-3.0, 1.4)))
    rng_box = {"design_model": "zoh", "method": "scheduled", "alpha": [a0, a1],
               "beta": [a0, a1], "start_feasible": d.start_margin(start) >= 0,
               "min_margin": d.min_margin, "start_margin": d.start_margin(start)}
    return {
        "certified_range": rng_box,
        "limits": zoh_limits(),
        "W": [b.tolist() for b in d.system.W.bounding_box()],
        "estimation_tube_bbox": [b.tolist() for b in d.estimation_tube.bounding_box()],
        "terminal_set_bbox": [b.tolist() for b in d.terminal_set.bounding_box()],
        "regions_per_stage": [st.law.n_regions for st in d.stages],
        "closed_loop": {"steps": STEPS, "seed": SEED, "plant": "exact ZOH at the true "
                        "(alpha, beta), uniform in the box every sample",
                        "violations": loop.violations(), "all_hold": loop.all_hold,
                        "final_x": np.asarray(loop.x[-1]).tolist()},
        "bisection": "python -m tubempc.cases.case_1_2 (scheduled_certified_range, "
                     "design_model='zoh')",
    }


if __name__ == "__main__":  # the scheduled family's certified boxes, printed
    u = designs.CASE_1_2_SCHEDULED_UNIFORM
    print("uniform gain g11 = 0.05 (bisection):")
    print(scheduled_certified_range(1.023071, 1.0, tol=0.004, scales=u["observer_scales"],
                                    verbose=True))
    print("per-vertex gains of CASE_1_2_SCHEDULED:")
    print(scheduled_certified_range(1.0, 1.0, verbose=True))
    print("exact-ZOH reading, g11 = 0.25 (bisection):")
    print(scheduled_certified_range(1.975, 1.75, tol=0.01, design_model="zoh", verbose=True))
    print("maximal RCI set of the ZOH reading (bisection on its lower end):")
    ok, bad = 1.8625, 1.0
    while ok - bad > 0.005:
        mid = 0.5 * (ok + bad)
        (limit,) = zoh_limits((mid,))
        print(limit, flush=True)
        ok, bad = (mid, bad) if limit["start_in_maximal_rci"] else (ok, mid)
