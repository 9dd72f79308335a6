"""Figs. 4.10-4.13 of the bed's ``estimated`` design: the controller sees the bed temperature only.

docs/theory.md, "Bed without the oracle"; docs/cases.md, "Case 3 without the oracle".  The
certified offset-free designs are :func:`tubempc.cases.case_3.estimated_designs` (3.1: k_p
+-20 %, stationary stage certified; 3.2: dH +-20 %, certified from the report's start 67 C).
Every run here starts where the report's do: the estimate at 67 C with ``dhat_0`` the centre of
the proven d range (nothing known about theta) and the true state ``INITIAL_ERROR`` off it.

* Fig. 4.10 (k_p x 0.8 .. 1.2): the 3.1 design.  Its transient from 67 C is *not* certified
  (docs/theory.md: the reachable sets do not enter the stationary tubes), so the figure's band
  is the stationary bound, guaranteed once inside the stationary tubes, and says so.
* Fig. 4.11 (dH x 0.8 .. 1.2): the 3.2 design, certified from 67 C: the band is the certified
  funnel |T_k - 70 C| <= T_bounds[k] until the hand-over, the stationary bound after it.
* Figs. 4.12 (noise) and 4.13 (inlet disturbance): nominal k_p and dH, which both designs
  cover; the 3.2 design is used because its transient is certified.  The +-2 % noise (1.4 K)
  has no certified estimated design (its stationary stage fails from 0.7 K, docs/cases.md): it
  is run with the 3.2 design and labelled as outside its certificate.  The +-2 % inlet
  disturbance (1.04 K) has a certified stationary stage of its own (bound 2.38 K) but no
  certified transient from 67 C; it is labelled so.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tubempc.cases import designs
from tubempc.cases.figures import time_series_figure
from tubempc.errors import InfeasibleDesignError
from tubempc.plants import DEFAULT_FLUIDIZED_BED, BedDesignModel

__all__ = ["ESTIMATED_FIGURES", "estimated_start", "estimated_run", "estimated_series",
           "estimated_panels", "estimated_summary", "estimated_figures",
           "inlet_2pct_estimated_design", "variant_design"]

KELVIN = 273.15

#: case -> (figure file, title, design key of case_3.ESTIMATED, list of (label, factors
#: (k_p, dH), inlet_K, noise_K)).
ESTIMATED_FIGURES: dict[str, tuple[str, str, str, list[tuple[str, tuple[float, float],
                                                             float, float]]]] = {
    "3.1": ("fig-4-10-estimated", "Fig. 4.10: uncertain $k_p$, estimated from T only", "3.1",
            [(f"k_p x{f:.1f}", (f, 1.0), 0.0, 0.0) for f in (0.8, 0.9, 1.0, 1.1, 1.2)]),
    "3.2": ("fig-4-11-estimated", r"Fig. 4.11: uncertain $\Delta H$, estimated from T only",
            "3.2", [(f"dH x{f:.1f}", (1.0, f), 0.0, 0.0) for f in (0.8, 0.9, 1.0, 1.1, 1.2)]),
    "3.3": ("fig-4-12-estimated", "Fig. 4.12: measurement noise, theta estimated from T only",
            "3.2", [("noise +-0.1 K", (1.0, 1.0), 0.0, 0.1),
                    ("noise +-2 % (1.4 K)", (1.0, 1.0), 0.0, designs.CASE_3_NOISE_2PCT_K)]),
    "3.4": ("fig-4-13-estimated", "Fig. 4.13: inlet disturbance, theta estimated from T only",
            "3.2", [("inlet +-0.2 K", (1.0, 1.0), 0.2, 0.0),
                    ("inlet +-2 % (1.04 K)", (1.0, 1.0), designs.CASE_3_INLET_2PCT_K, 0.0)]),
}


def estimated_start(st: Any, tc: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, zhat0)`` of the report's start: estimate at START (67 C), dhat0 the centre of
    the proven d range, true state START + INITIAL_ERROR (the transient's own start if any)."""
    from tubempc.cases.case_3 import INITIAL_ERROR, START

    if tc is not None:
        zhat0 = np.r_[tc.xhat0, tc.dhat0]
    else:
        zhat0 = np.r_[START, 0.5 * (st.d_range[0] + st.d_range[1])]
    return zhat0[:2] + INITIAL_ERROR, zhat0


def estimated_run(model: BedDesignModel, st: Any, tc: Any, factors: Any, inlet_K: float,
                  noise_K: float, rng: np.random.Generator, steps: int | None = None) -> Any:
    """One loop of the estimated design on the twin from the report's start (inlet and noise
    at random vertices of their bounds); ``held`` checks the transient's sets where ``tc``
    certifies them, the stationary sets otherwise (which an uncertified start need not meet)."""
    from tubempc.cases.case_3 import STEPS
    from tubempc.plants.bed_offset_free_loop import simulate_offset_free

    return simulate_offset_free(model, st, factors, STEPS if steps is None else steps, rng,
                                noise_K=noise_K, inlet_K=inlet_K, transient=tc,
                                start=estimated_start(st, tc))


def estimated_series(model: BedDesignModel, run: Any) -> np.ndarray:
    """Columns [M] (mol/m3), T (C), T_in (C), dhat (K of inlet air) per sample (steps, 4)."""
    x = np.asarray(run.x)[:-1]
    t_in = model.u_s + np.asarray(run.u) + np.asarray(run.w)
    return np.column_stack([x[:, 0] + model.x_s[0], x[:, 1] + model.x_s[1] - KELVIN,
                            t_in - KELVIN, np.asarray(run.dhat)[:-1]])


def estimated_panels(model: BedDesignModel, st: Any, tc: Any, steps: int
                     ) -> list[dict[str, Any]]:
    """The four panels of the estimated figures: [M], T with the guaranteed band (the
    certified funnel, or the stationary bound when the transient is not certified), T_in, and
    the estimate dhat of the equilibrium shift with its proven range."""
    p = DEFAULT_FLUIDIZED_BED
    T_s = model.x_s[1] - KELVIN
    if tc is not None:
        half = np.array([tc.T_bound(k, st.setpoint_bound) for k in range(steps)])
        band: Any = (T_s - half, T_s + half)
        band_label = (f"guaranteed (certified runs): funnel until the\nhand-over at {tc.steps} "
                      f"min, then 70 °C ± {st.setpoint_bound:.2f} K")
    else:
        band = (T_s - st.setpoint_bound, T_s + st.setpoint_bound)
        band_label = (f"70 °C ± {st.setpoint_bound:.2f} K: guaranteed inside the\nstationary "
                      "tubes; the transient from\n67 °C is not certified")
    d_lo, d_hi = st.d_range
    return [{"ylabel": "[M] (mol/m$^3$)", "label": "(a) reactant concentration"},
            {"ylabel": "bed temperature (°C)", "label": "(b) reactor temperature",
             "setpoint": T_s, "band": band, "band_label": band_label,
             "limits": (p.ambient_K - KELVIN, p.bed_safe_limit_K - KELVIN)},
            {"ylabel": "inlet air temperature (°C)", "label": "(c) manipulated air temperature",
             "limits": (p.ambient_K - KELVIN, p.inlet_max_K - KELVIN)},
            {"ylabel": r"$\hat d$ (K of inlet air)",
             "label": "(d) estimated equilibrium shift (observer)",
             "hlines": [(d_hi, f"proven range of d:\n[{d_lo:.2f}, {d_hi:.2f}] K"),
                        (d_lo, "")]}]


def estimated_summary(case: str, label: str, model: BedDesignModel, run: Any,
                      certified: bool) -> Any:
    """The table row of one estimated run: set-point error after SETTLE_STEPS, margin to the
    physical limits, certified-set flags failed plus physical limits crossed."""
    from tubempc.cases.case_3 import SETTLE_STEPS, RunSummary

    p = DEFAULT_FLUIDIZED_BED
    T = run.x[:-1, 1] + model.x_s[1]
    t_in = model.u_s + run.u + run.w
    margin = np.minimum.reduce([p.bed_safe_limit_K - T, T - p.ambient_K,
                                p.inlet_max_K - t_in, t_in - p.ambient_K])
    err = np.abs(run.x[:, 1])
    return RunSummary(case, label, float(err[SETTLE_STEPS:].max()), float(margin.min()),
                      run.violations + int(np.count_nonzero(margin < 0.0)), certified,
                      float(err.max()), "estimated")


def inlet_2pct_estimated_design(model: BedDesignModel) -> Any:
    """The stationary stage of the 3.2 design for the +-2 % inlet disturbance (1.04 K),
    certified on the region (1.0 mol/m3, 2.5 K); InfeasibleDesignError if it is not."""
    from tubempc.plants.bed_offset_free import stationary_offset_free

    st = stationary_offset_free(model, x_region=(1.0, 2.5),
                                inlet_K=designs.CASE_3_INLET_2PCT_K)
    if not st.ok:
        raise InfeasibleDesignError(f"the +-2 % inlet stationary stage is not certified "
                                    f"({st.margins})", condition=min(st.margins,
                                                                     key=st.margins.get))
    return st


def variant_design(model: BedDesignModel, st: Any, tc: Any, inlet_K: float, noise_K: float
                   ) -> tuple[Any, Any, str, bool]:
    """``(stationary stage, transient or None, label note, certified)`` a scenario of the
    estimated figures runs with: the design's own within its noise and inlet bounds; beyond
    the noise, the same design, not certified (no estimated design exists there); beyond the
    inlet bound, the +-2 % inlet's own stationary stage, its transient not certified."""
    if noise_K > designs.CASE_3["noise_K"]:
        return st, tc, " (not certified: no estimated design at this noise)", False
    if inlet_K > designs.CASE_3["inlet_K"]:
        return (inlet_2pct_estimated_design(model), None,
                "; transient from 67 C not certified", False)
    return st, tc, "", True


def estimated_figures(out: Path, estimated: dict[str, tuple[BedDesignModel, Any, Any]],
                      seed: int) -> tuple[dict[str, Path], list[Any]]:
    """Write the four estimated figures; return them and the rows of Figs. 4.12/4.13's runs
    (3.1 and 3.2's rows are :func:`tubempc.cases.case_3.estimated_rows`)."""
    from tubempc.cases.case_3 import STEPS, estimated_bound

    rng = np.random.default_rng(seed)
    written: dict[str, Path] = {}
    rows: list[Any] = []
    t_min = np.arange(STEPS) * next(iter(estimated.values()))[0].dt_s / 60.0
    for name, (fig, title, key, variants) in ESTIMATED_FIGURES.items():
        m, st, tc = estimated[key]
        series = []
        for label, factors, inlet, noise in variants:
            run_st, run_tc, note, cert = variant_design(m, st, tc, inlet, noise)
            res = estimated_run(m, run_st, run_tc, factors, inlet, noise, rng)
            if name in ("3.3", "3.4"):
                bound = estimated_bound(run_st, run_tc)
                which = "3.2 design" if run_st is st else "own stationary stage, 3.2 box"
                rows.append(estimated_summary(
                    name, f"{label}, theta estimated ({which}, from 67 C, bound "
                          f"{bound:.2f} K after 30 min){note}", m, res, cert))
            legend = label.replace("+-", "±")
            if not cert:
                legend += ("\n(not certified: no design at this noise)" if noise > 0 else
                           f"\n(own stationary stage, ± {run_st.setpoint_bound:.2f} K;"
                           "\ntransient not certified)")
            series.append((legend, estimated_series(m, res)))
        written[fig] = time_series_figure(
            t_min, series, out / f"{fig}.png", title=f"{title} (case study {name})",
            time_label="time (min)", panels=estimated_panels(m, st, tc, STEPS))
    return written, rows
