"""Case 3, grade transition (issue 17): the pilot fluidized bed 70 -> 76 -> 64 -> 70 C.

The plant in the loop is the nonlinear digital twin
(:class:`~tubempc.plants.fluidized_bed.FluidizedBedPlant`, through
:func:`tubempc.cases.case_3.bed_plant`: 60-s RK4 samples, the 70-C equilibrium feedforward
u_ff(theta) from the measured weights), with k_p and dH uncertain by +-20 % as in cases 3.1
and 3.2, the inlet disturbance +-0.2 K and the noise +-0.1 K of Table 3.1. The controller is
the certified tracking design of :mod:`tubempc.cases.designs_transition`
(:class:`tubempc.tracking.TrackingTubeMPC`, Limon et al. 2008, Automatica 44:2382-2387;
Limon et al. 2010, J. Process Control 20:248-260; the sound reading of docs/theory.md,
"Tracking"), one explicit law in (xhat, r) with the reference r = T_grade - 70 C.

What is certified, and so what the run prints (docs/cases.md, "Case 3: grade transition"):
W holds the residual of the LPV model *proven* (interval arithmetic) over the transition box
X x U for every k_p, dH in the box, so the twin is, exactly, an LPV system with w in W as long
as x_k in X and u_k in U, which the theorem keeps. For every x_0 - xhat_0 in X0_err and every
sequence of factors (time-varying included), inlet disturbances and noise in their sets, and
every piecewise-constant reference in [-6, 6] K: the law stays feasible, x_k in X, u_k in U,
T_k lies in the certified tube xbar_0,k + (Sb + St) along T, and for a reference held
constant the nominal state converges to the steady state theta_s(r) = r (every grade is
admissible), so T ends in r + (Sb + St)_T. It does *not* claim that T reaches the grade
exactly: with the factors unknown to the nominal model the plant's own steady state differs
(docs/tracking.md: no offset-free claim). The physical limits (bed 25..85 C, inlet 25..90 C)
hold with margins the table reports.

``python -m tubempc.cases.case_3_transition [--out DIR] [--runs R]`` and
``tubempc reproduce case-3-transition`` write the figure, the table and the design.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.cases import designs_transition as dt
from tubempc.cases.case_3 import KELVIN, BedScenario, bed_plant
from tubempc.cases.figures import _save
from tubempc.errors import DimensionError
from tubempc.plants import DEFAULT_FLUIDIZED_BED, FluidizedBedPlant
from tubempc.plants.bed_feedforward import bed_feedforward_input, bed_theta_from_weights
from tubempc.sim.scenarios import Adversarial

__all__ = ["SEGMENTS", "SETTLE_BAND_K", "reference_signal", "initial_state", "TimeVaryingBed",
           "scenarios", "run", "certified_tube", "SegmentSummary", "segment_summaries",
           "certificate_rows", "reproduce", "main"]

#: (grade in C, minutes held): 10 min at 70 C, then the transition; each grade is held long
#: enough for the slowest scenario to settle into the certified ultimate band (the table).
SEGMENTS: tuple[tuple[float, int], ...] = tuple(zip(dt.GRADES_C, (10, 50, 60, 50),
                                                    strict=True))
#: The practical settling band (K) reported beside the certified one.
SETTLE_BAND_K = 0.5
SEED = 20261218


def reference_signal(segments: tuple[tuple[float, int], ...] = SEGMENTS) -> np.ndarray:
    """r_k = grade - 70 C per sample (K), shape (steps, 1)."""
    if not segments or any(int(n) < 1 for _, n in segments):
        raise DimensionError(f"segments must be (grade C, minutes >= 1) pairs; got {segments!r}")
    r = np.concatenate([np.full(int(n), float(g) - 70.0) for g, n in segments])
    return r.reshape(-1, 1)


def initial_state(model: Any, k_p_factor: float, dH_factor: float) -> np.ndarray:
    """The bed at rest at 70 C under the feedforward: T = 70 C and [M] at *its* equilibrium for
    these factors (-0.70..+0.73 mol/m3 from M_s over the box), in deviations. The estimate
    starts at 0 (the nominal [M]): the [M] offset is the initial error, inside X0_err."""
    plant = FluidizedBedPlant(DEFAULT_FLUIDIZED_BED, k_p_factor, dH_factor)
    return np.array([plant.monomer_at(float(model.x_s[1])) - float(model.x_s[0]), 0.0])


class TimeVaryingBed:
    """Factors (k_p, dH) drawn uniformly in the box every ``period`` samples (lam = their
    bilinear weights, the only weights the bed's residual proof is about), the inlet
    disturbance and the noise uniform in their bounds each sample."""

    def __init__(self, model: Any, inlet_K: float, noise_K: float, period: int = 1) -> None:
        if int(period) < 1:
            raise DimensionError(f"period must be >= 1; got {period!r}")
        self.model, self.inlet_K, self.noise_K = model, float(inlet_K), float(noise_K)
        self.period = int(period)
        self._lam: np.ndarray | None = None

    def sample(self, k: int, info: Any, rng: np.random.Generator):
        if self._lam is None or k % self.period == 0:
            f = rng.uniform(self.model.box.lower, self.model.box.upper)
            self._lam = np.asarray(self.model.weights(f[0], f[1]), dtype=float)
        d = rng.uniform(-self.inlet_K, self.inlet_K)
        v = rng.uniform(-self.noise_K, self.noise_K)
        return self._lam.copy(), np.array([0.0, d]), np.array([v])


def scenarios(model: Any) -> list[tuple[str, Any, tuple[float, float]]]:
    """(label, scenario, factors the bed starts at rest with) of the figure and the table:
    the k_p and dH corners of cases 3.1/3.2, the two joint corners, and the adversary
    (factors at time-varying corners, inlet and noise at their vertices, chosen each sample to
    push the tubes outward). Inlet and noise are random in their certified bounds."""
    p = dt.TRANSITION
    inlet, noise = p["inlet_K"], p["noise_K"]
    out: list[tuple[str, Any, tuple[float, float]]] = []
    for label, fk, fh in (("k_p x0.8", 0.8, 1.0), ("k_p x1.2", 1.2, 1.0),
                          ("dH x0.8", 1.0, 0.8), ("dH x1.2", 1.0, 1.2),
                          ("k_p, dH x0.8", 0.8, 0.8), ("k_p, dH x1.2", 1.2, 1.2)):
        out.append((label, BedScenario(model, fk, fh, inlet, noise), (fk, fh)))
    return out


def run(design: Any, model: Any, scenario: Any, start_factors: tuple[float, float], *,
        seed: int = SEED, reference: np.ndarray | None = None) -> tuple[Any, Any]:
    """One transition of the nonlinear twin under ``design``; returns (SimulationResult,
    ReferenceLoop). ``scenario="adversarial"`` builds the adversary on the twin."""
    from tubempc.sets import Polytope
    from tubempc.tracking import simulate_tracking

    p = dt.TRANSITION
    plant = bed_plant(design, model, p["inlet_K"])
    plant.V = Polytope.box([-p["noise_K"]], [p["noise_K"]])
    if isinstance(scenario, str) and scenario == "adversarial":
        scenario = Adversarial(plant)
    ref = reference_signal() if reference is None else reference
    x0 = initial_state(model, *start_factors)
    return simulate_tracking(plant, design, x0, np.zeros(2), ref.shape[0], scenario, ref,
                             rng=np.random.default_rng(seed), stop_on_failure=False)


def certified_tube(design: Any) -> tuple[float, float]:
    """(lo, hi) of T - xbar_0,T the certificate allows: h of Sb_N + St_N along -e_T, +e_T."""
    last = design.stages[-1]
    tube = last.control_tube + last.estimation_tube
    h = tube.support(np.array([[0.0, -1.0], [0.0, 1.0]]))
    return -float(h[0]), float(h[1])


def _inlet_C(model: Any, result: Any) -> np.ndarray:
    theta = bed_theta_from_weights(model, np.asarray(result.lam))
    return (model.u_s + bed_feedforward_input(model, theta) + np.asarray(result.u)[:, 0]
            + np.asarray(result.w)[:, 1]) - KELVIN


@dataclass(frozen=True)
class SegmentSummary:
    """One transition (a constant-reference segment after a jump) of one run.

    settling_min: first minute (after the jump) from which T stays in r + the certified
    ultimate band (Sb_N + St_N along T) to the end of the segment; settling_05_min: the same
    for |T - r| <= SETTLE_BAND_K (NaN if never). overshoot_K: the largest excursion of T past
    the new grade in the direction of the step. offset_K: T - grade at the segment's end.
    x_margin, u_margin: min distance to X, U (theorem sets, normalised rows);
    physical_margin_K: to bed 25..85 C and inlet 25..90 C; violations: theorem flags failed
    plus physical limits crossed.
    """

    scenario: str
    transition: str
    settling_min: float
    settling_05_min: float
    overshoot_K: float
    offset_K: float
    x_margin: float
    u_margin: float
    physical_margin_K: float
    violations: int


def _settling(err: np.ndarray, lo: float, hi: float, dt_min: float) -> float:
    inside = (err >= lo) & (err <= hi)
    if not inside[-1]:
        return float("nan")
    bad = np.flatnonzero(~inside)
    return float((bad[-1] + 1 if bad.size else 0) * dt_min)


def segment_summaries(design: Any, model: Any, label: str, result: Any) -> list[SegmentSummary]:
    """The table rows of one run: the first hold, then one per reference jump (their
    violations add up to the run's)."""
    p = DEFAULT_FLUIDIZED_BED
    lo, hi = certified_tube(design)
    r = reference_signal()[:, 0]
    steps = len(result.u)
    T = np.asarray(result.x)[:steps, 1]
    T_abs = T + model.x_s[1]
    t_in = _inlet_C(model, result) + KELVIN
    phys = np.minimum.reduce([p.bed_safe_limit_K - T_abs, T_abs - p.ambient_K,
                              p.inlet_max_K - t_in, t_in - p.ambient_K])
    flags = np.zeros(steps, dtype=int)
    for name in ("x_in_X", "u_in_U", "estimation_error_in_tube", "control_error_in_tube",
                 "feasible", "stage_monotone"):
        f = getattr(result, name)
        if f is not None:
            flags += ~np.asarray(f)[:steps]
    flags += phys < 0.0
    dt_min = model.dt_s / 60.0
    starts = np.concatenate([[0], np.flatnonzero(np.diff(r)) + 1, [steps]])
    rows = []
    for a, b in zip(starts[:-1], starts[1:], strict=True):
        err = T[a:b] - r[a]
        before = r[a - 1] if a > 0 else r[a]  # the first segment: the bed at rest, held
        step = np.sign(r[a] - before)
        g0, g1 = before + 70.0, r[a] + 70.0
        rows.append(SegmentSummary(
            label, f"{g0:.0f} -> {g1:.0f} C" if a > 0 else f"hold {g1:.0f} C",
            _settling(err, lo, hi, dt_min),
            _settling(err, -SETTLE_BAND_K, SETTLE_BAND_K, dt_min),
            float(max(0.0, np.max(step * err))), float(err[-1]),
            float(np.min(np.asarray(result.x_margin)[a:b])),
            float(np.min(np.asarray(result.u_margin)[a:b])), float(np.min(phys[a:b])),
            int(np.sum(flags[a:b]))))
    return rows


def certificate_rows(design: Any, residual_margin: float) -> list[tuple[str, Any, float]]:
    """(condition, vertex, LP margin) of everything the claim rests on: the proven-residual
    budget of W (W-residual) and the design's certificate (tube and TR-* conditions)."""
    return [("W-residual", None, residual_margin)] + [
        (c.name, c.vertex, float(c.margin)) for c in design.certificate]


def _figure(design: Any, model: Any, runs: list[tuple[str, Any]], path: Path) -> Path:
    """Figs. 4.10-4.13 style: [M], bed T with the reference and the certified tubes (union over
    the runs shown), inlet air T with its limits; legends right of the panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = DEFAULT_FLUIDIZED_BED
    lo, hi = certified_tube(design)
    r = reference_signal()[:, 0]
    t = np.arange(r.size) * model.dt_s / 60.0
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 8.0), sharex=True)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, len(runs)))
    tube_lo = np.min([np.asarray(res.xbar)[:, 1] for _, res in runs], axis=0) + lo
    tube_hi = np.max([np.asarray(res.xbar)[:, 1] for _, res in runs], axis=0) + hi
    T_s = model.x_s[1] - KELVIN
    axes[1].fill_between(t, tube_lo + T_s, tube_hi + T_s, step="post", color="green",
                         alpha=0.15, linewidth=0,
                         label=f"certified tube xbar$_0$ + (Sb+St): T - xbar in "
                               f"[{lo:.2f}, +{hi:.2f}] K (union over runs)")
    axes[1].step(t, r + 70.0, where="post", color="k", linestyle="--", linewidth=0.9,
                 label="reference (grade)")
    xb = dt.TRANSITION["x_box"][1]
    for s in (1, -1):
        axes[1].axhline(T_s + s * xb, color="tab:red", linestyle=":", linewidth=1.0,
                        label=f"X: 70 °C ± {xb:g} K (proven-residual box)" if s == 1 else None)
    for (label, res), c in zip(runs, colours, strict=True):
        x = np.asarray(res.x)[:-1]
        axes[0].plot(t, x[:, 0] + model.x_s[0], color=c, linewidth=1.1, label=label)
        axes[1].plot(t, x[:, 1] + T_s, color=c, linewidth=1.1)
        axes[2].plot(t, _inlet_C(model, res), color=c, linewidth=1.1)
    u_lo, u_hi = p.ambient_K - KELVIN, p.inlet_max_K - KELVIN
    axes[2].axhspan(u_hi, u_hi + 5.0, color="magenta", alpha=0.3, linewidth=0,
                    label="infeasible region")
    axes[2].axhspan(u_lo - 5.0, u_lo, color="magenta", alpha=0.3, linewidth=0)
    axes[2].set_ylim(u_lo - 3.0, u_hi + 3.0)
    axes[0].set_ylabel("[M] (mol/m$^3$)")
    axes[1].set_ylabel("bed temperature (°C)")
    axes[2].set_ylabel("inlet air temperature (°C)")
    axes[2].set_xlabel("time (min)")
    for ax, name in zip(axes, ("(a) reactant concentration", "(b) reactor temperature",
                               "(c) manipulated air temperature"), strict=True):
        ax.set_title(name, fontsize=9, loc="left")
        ax.grid(True, linewidth=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    fig.suptitle("Case 3, grade transition 70 → 76 → 64 → 70 °C (nonlinear twin, k_p and ΔH "
                 "± 20 %)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _write_table(out: Path, rows: list[SegmentSummary], band: tuple[float, float]) -> None:
    cols = list(SegmentSummary.__dataclass_fields__)
    with open(out / "table-case-3-transition.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([f"{v:.4g}" if isinstance(v, float) else v for v in asdict(r).values()])
    lines = ["# Case 3, grade transition on the nonlinear twin", "",
             f"Settling = first minute after the jump from which T stays in the grade + the "
             f"certified ultimate band [{band[0]:.2f}, +{band[1]:.2f}] K (Sb_N + St_N along T) "
             f"/ within ±{SETTLE_BAND_K} K, to the end of the segment. Overshoot = largest "
             "excursion past the new grade. Offset = T - grade at the segment's end. Margins: "
             "X, U (theorem sets, normalised), physical (K to bed 25..85 C, inlet 25..90 C). "
             "Violations = theorem flags failed + physical limits crossed.", "",
             "| scenario | transition | settling (min) | to ±0.5 K (min) | overshoot (K) | "
             "offset (K) | X margin | U margin | physical (K) | violations |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.scenario} | {r.transition} | {r.settling_min:.0f} | "
                     f"{r.settling_05_min:.0f} | {r.overshoot_K:.3f} | {r.offset_K:+.3f} | "
                     f"{r.x_margin:.3f} | {r.u_margin:.3f} | {r.physical_margin_K:.2f} | "
                     f"{r.violations} |")
    (out / "table-case-3-transition.md").write_text("\n".join(lines) + "\n")


def _random_runs(design: Any, model: Any, runs: int, seed: int) -> tuple[int, int]:
    """``runs`` transitions with factors redrawn every 10 min (time-varying), random start
    factors: (steps, violations)."""
    rng = np.random.default_rng(seed)
    p, steps, bad = dt.TRANSITION, 0, 0
    for i in range(runs):
        f0 = rng.uniform(model.box.lower, model.box.upper)
        scen = TimeVaryingBed(model, p["inlet_K"], p["noise_K"], period=10)
        res, _ = run(design, model, scen, (float(f0[0]), float(f0[1])), seed=seed + 1 + i)
        rows = segment_summaries(design, model, "random", res)
        steps += len(res.u)
        # x_in_X has one entry more than the steps (the last state): counted here
        bad += sum(r.violations for r in rows) + int(not np.asarray(res.x_in_X)[-1])
    return steps, bad


def reproduce(out_dir: str | Path, progress: Callable[..., None] | None = None, *,
              runs: int = 20) -> dict[str, Path]:
    """Design (certify), run the transition on the twin, write the figure
    ``fig-case-3-transition.png``, ``table-case-3-transition.csv/.md``, ``design.json`` and
    ``summary.json``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = print
    t0 = time.perf_counter()
    model = dt.transition_model()
    system = dt.transition_system(model)
    margin = dt.require_residual(system, model)
    design = dt.transition_design(progress, model=model, system=system)
    t_design = time.perf_counter() - t0
    res_bound = dt.transition_residual(model)
    band = certified_tube(design)
    say(f"design: {t_design:.1f} s wall, {design.stages[0].law.n_regions} regions in (xhat, r);"
        f" residual proven in [{res_bound.lb[1]:.3f}, {res_bound.ub[1]:.3f}] K (T), "
        f"[{res_bound.lb[0]:.3f}, {res_bound.ub[0]:.3f}] mol/m3 ([M])")
    cert = certificate_rows(design, margin)
    say(f"certificate: {len(cert)} conditions, min margin {min(c[2] for c in cert):.3g}; "
        + ", ".join(f"{n}{'' if v is None else v}={m:.3g}" for n, v, m in cert
                    if n.startswith("TR") or n == "W-residual"))
    theta = design.theta_set.bounding_box()
    say(f"admissible steady states T - 70 C in [{theta[0][0]:.3f}, {theta[1][0]:.3f}] K; "
        f"certified band T - xbar in [{band[0]:.3f}, +{band[1]:.3f}] K")
    lo_r, hi_r = (float(v) for v in dt.TRANSITION["reference_range"])
    say(f"claim (certified): for factors on k_p in [{model.box.lower[0]:.2f}, "
        f"{model.box.upper[0]:.2f}] and on dH in [{model.box.lower[1]:.2f}, "
        f"{model.box.upper[1]:.2f}] (time-varying included), inlet "
        f"+-{dt.TRANSITION['inlet_K']} K, noise +-{dt.TRANSITION['noise_K']} K, x0 - xhat0 in "
        f"the initial error box and every piecewise-constant r in [{lo_r:g}, {hi_r:g}] K: "
        f"feasible at every sample, x in X, u in U, T - xbar_0,T in [{band[0]:.3f}, "
        f"+{band[1]:.3f}] K, and for r held, T -> r + that band (no offset-free claim)")
    rows: list[SegmentSummary] = []
    shown: list[tuple[str, Any]] = []
    for label, scen, f0 in scenarios(model) + [("adversarial (time-varying corners)",
                                                "adversarial", (1.0, 1.0))]:
        res, _ = run(design, model, scen, f0)
        rows += segment_summaries(design, model, label, res)
        if not label.startswith("k_p, dH"):
            shown.append((label, res))
        say(f"  {label}: violations {sum(r.violations for r in rows[-len(SEGMENTS):])}, "
            f"x in X at the end {bool(np.asarray(res.x_in_X)[-1])}")
    steps, bad = _random_runs(design, model, runs, SEED + 7) if runs else (0, 0)
    say(f"random time-varying factors: {runs} runs, {steps} steps, {bad} violations")
    written = {"figure": _figure(design, model, shown, out / "fig-case-3-transition.png")}
    _write_table(out, rows, band)
    written["table-csv"] = out / "table-case-3-transition.csv"
    written["table-md"] = out / "table-case-3-transition.md"
    written["design"] = design.save(out / "design.json")
    summary = {"grades_C": [g for g, _ in SEGMENTS], "segments_min": [n for _, n in SEGMENTS],
               "design_seconds": t_design, "regions": design.stages[0].law.n_regions,
               "residual_T_K": [float(res_bound.lb[1]), float(res_bound.ub[1])],
               "residual_M": [float(res_bound.lb[0]), float(res_bound.ub[0])],
               "theta_s_K": [float(theta[0][0]), float(theta[1][0])],
               "certified_band_K": list(band),
               "certificate": [{"condition": n, "vertex": v, "margin": m} for n, v, m in cert],
               "random_runs": runs, "random_steps": steps, "random_violations": bad,
               "rows": [asdict(r) for r in rows]}
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    written["summary"] = out / "summary.json"
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/case-3-transition")
    ap.add_argument("--runs", type=int, default=20,
                    help="random time-varying transitions beside the table's scenarios")
    a = ap.parse_args(argv)
    for name, path in reproduce(a.out, runs=a.runs).items():
        print(f"{name}: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
