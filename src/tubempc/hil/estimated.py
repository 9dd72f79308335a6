"""HIL run of the bed's ``estimated`` design: ``tubempc hil --case case-3.x --parameter-information
estimated``.

The firmware is the linear offset-free law of :mod:`tubempc.codegen._c_estimated` (float32) in
QEMU (mps2-an386, Cortex-M4F) behind the HIL main loop and protocol of the feedforward design
(:mod:`tubempc.codegen._c_uart`, docs/hil.md); the frame carries y = T - 70 C + v and one
ignored weight, the reply u and the augmented estimate.  The plant is the nonlinear twin with
the scenarios of :data:`tubempc.cases.case_3_estimated.ESTIMATED_FIGURES` (the report's start,
67 C, dhat_0 the centre of the d range), and each run is compared with the all-Python loop
(:func:`~tubempc.plants.bed_offset_free_loop.simulate_offset_free` on the same w, v).  The
certificate's flags (the estimation and control sets, the T bound of every sample) and the
physical limits are counted on the firmware's trajectory for the certified scenarios; the
uncertified ones (+-2 % noise, the +-2 % inlet's transient) are reported apart.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tubempc._json import write_json
from tubempc.codegen.build import QEMU_TICKS_PER_INSTRUCTION
from tubempc.errors import DimensionError
from tubempc.tolerances import HIL_TRAJECTORY_TOL

__all__ = ["build_estimated_firmware", "run_hil_estimated"]


def build_estimated_firmware(model: Any, st: Any, outdir: str | Path) -> Path:
    """Write the estimated controller (float32), the HIL main loop and the Cortex-M platform
    into ``outdir`` and build ``build/hil/hil.elf`` with the flags of the feedforward HIL
    firmware (-Wall -Wextra -Werror -pedantic).  CodegenError on a missing tool or a failed
    build (the compiler's output quoted)."""
    from tubempc.codegen import _c_platform as plat
    from tubempc.codegen._c_estimated import estimated_sources
    from tubempc.codegen._c_uart import HIL_MAIN_C
    from tubempc.hil.link import cortex_m4_build_steps, require_build_tools, run_build_steps

    require_build_tools("cortex-m4")
    out = Path(outdir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    files = dict(estimated_sources(model, st, precision="float32"), **{
        "hil_main.c": HIL_MAIN_C, "platform.h": plat.PLATFORM_H,
        "platform_cortexm.c": plat.PLATFORM_CORTEXM_C, "cortexm.ld": plat.CORTEXM_LD})
    for name, text in files.items():
        (out / name).write_text(text)
    bdir = out / "build" / "hil"
    bdir.mkdir(parents=True, exist_ok=True)
    run_build_steps(cortex_m4_build_steps(bdir), out)
    return bdir / "hil.elf"


def _physical_margin(model: Any, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    from tubempc.plants import DEFAULT_FLUIDIZED_BED as p

    T = x[:-1, 1] + model.x_s[1]
    t_in = model.u_s + u + w
    return np.minimum.reduce([p.bed_safe_limit_K - T, T - p.ambient_K,
                              p.inlet_max_K - t_in, t_in - p.ambient_K])


def run_hil_estimated(case: str = "case-3.2", target: str = "cortex-m4",
                      out: str | Path = "hil-out", *, steps: int | None = None,
                      variants: Any = None, stall_timeout: float = 10.0,
                      figures: bool = True, estimated: dict | None = None) -> dict[str, Any]:
    """Run the case's estimated scenarios with the firmware in the loop; return the summary
    (also written to ``out/summary.json``; the figure ``fig-4-1x-estimated.png``).

    ``estimated``: :func:`tubempc.cases.case_3.estimated_designs`'s result to reuse.  Only the
    Cortex-M4 target is supported (DimensionError otherwise, and on a bad case or steps)."""
    from tubempc.cases import case_3
    from tubempc.cases.case_3_estimated import (
        ESTIMATED_FIGURES,
        estimated_panels,
        estimated_series,
        estimated_start,
        variant_design,
    )
    from tubempc.cases.figures import time_series_figure
    from tubempc.hil.link import Emulator, Link
    from tubempc.hil.protocol import Layout
    from tubempc.plants.bed_offset_free import equilibrium_defect
    from tubempc.plants.bed_offset_free_loop import OffsetFreeRun, simulate_offset_free
    from tubempc.plants.fluidized_bed import FluidizedBedPlant

    name = case.removeprefix("case-")
    if name not in ESTIMATED_FIGURES:
        raise DimensionError(f"case must be one of case-3.1 .. case-3.4; got {case!r}")
    if target != "cortex-m4":
        raise DimensionError(f"the estimated design's HIL runs on cortex-m4 only; got "
                             f"{target!r}")
    steps = case_3.STEPS if steps is None else steps
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise DimensionError(f"steps must be a positive integer; got {steps!r}")
    fig, title, key, specs = ESTIMATED_FIGURES[name]
    idx = list(range(len(specs))) if variants is None else [int(i) for i in variants]
    if not idx or any(not 0 <= i < len(specs) for i in idx):
        raise DimensionError(f"variants must be indices in 0..{len(specs) - 1}; got {variants!r}")
    estimated = case_3.estimated_designs() if estimated is None else estimated
    m, st0, tc0 = estimated[key]
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(case_3.SEED + 1)
    _, d_of = equilibrium_defect(m)
    per, series, elfs = [], [], {}
    for i in idx:
        label, factors, inlet, noise = specs[i]
        st, tc, note, cert = variant_design(m, st0, tc0, inlet, noise)
        x0, zhat0 = estimated_start(st, tc)
        w = inlet * np.where(rng.random(steps) < 0.5, -1.0, 1.0)
        v = noise * np.where(rng.random(steps) < 0.5, -1.0, 1.0)
        ref = simulate_offset_free(m, st, factors, steps, rng, transient=tc,
                                   start=(x0, zhat0), inputs=(w, v))
        key_st = id(st)
        if key_st not in elfs:
            elfs[key_st] = build_estimated_firmware(m, st, outdir / f"firmware-{len(elfs)}")
        plant = FluidizedBedPlant(k_p_factor=factors[0], dH_factor=factors[1])
        x, us, zs, ins, statuses = [x0.copy()], [], [zhat0.copy()], [], []
        with Emulator(elfs[key_st], outdir / "emulator.log", target=target) as emu:
            link = Link(emu.sock, Layout(3, 1, 1, 1), stall_timeout=stall_timeout,
                        emulator=emu)
            link.init(zhat0)
            for k in range(steps):
                rep = link.step([x[-1][1] + v[k]], [1.0])
                u = float(rep.u[0])
                x.append(plant.step(m.x_s + x[-1], m.u_s + u, w[k], m.dt_s) - m.x_s)
                us.append(u)
                zs.append(np.asarray(rep.xhat, dtype=float))
                ins.append(rep.ticks / QEMU_TICKS_PER_INSTRUCTION)
                statuses.append(rep.status_name)
        x_a, u_a, z_a = np.array(x), np.array(us), np.array(zs)
        # the certified sets along the firmware's own trajectory (as simulate_offset_free)
        d = np.array([float(d_of(*factors).mid)] * (steps + 1))
        flags = 0
        for k in range(steps + 1):
            tr = tc is not None and k < tc.steps
            Zk, Xk = (tc.Z[k], tc.Xi[k]) if tr else (st.St, st.Sb)
            Tk = tc.T_bounds[k] if tr else st.setpoint_bound
            held = (bool(np.r_[x_a[k], d[k]] - z_a[k] in Zk)
                    and bool(z_a[k, :2] - st.a * z_a[k, 2] in Xk) and abs(x_a[k, 1]) <= Tk)
            flags += int(not held)
        phys = int(np.count_nonzero(_physical_margin(m, x_a, u_a, w) < 0.0))
        dev_x = float(np.max(np.abs(x_a - ref.x)))
        dev_u = float(np.max(np.abs(u_a - ref.u)))
        per.append({"scenario": label + note, "certified": cert, "samples": steps,
                    "flags_failed": flags, "physical_violations": phys,
                    "max_deviation_x": dev_x, "max_deviation_u": dev_u,
                    "python_loop_flags_failed": ref.violations,
                    "max_abs_T_after_30min_K": float(np.abs(x_a[case_3.SETTLE_STEPS:, 1]).max())
                    if steps > case_3.SETTLE_STEPS else None,
                    "instructions_per_step_max": float(max(ins)),
                    "statuses": sorted(set(statuses))})
        run = OffsetFreeRun(x=x_a, u=u_a, w=w, v=v, d=d, held=ref.held, dhat=z_a[:, 2])
        series.append((label + ("" if cert else " (not certified)"), estimated_series(m, run)))
    certified = [r for r in per if r["certified"]]
    summary = {"case": case, "parameter_information": "estimated", "target": target,
               "design": key, "samples": int(sum(r["samples"] for r in per)),
               "constraint_violations": int(sum(r["flags_failed"] + r["physical_violations"]
                                                for r in certified)),
               "uncertified_flags_failed": int(sum(r["flags_failed"] for r in per
                                                   if not r["certified"])),
               "max_deviation_x": max(r["max_deviation_x"] for r in per),
               "max_deviation_u": max(r["max_deviation_u"] for r in per),
               "deviation_tolerance": HIL_TRAJECTORY_TOL,
               "within_tolerance": bool(max(max(r["max_deviation_x"], r["max_deviation_u"])
                                            for r in per) <= HIL_TRAJECTORY_TOL),
               "per_scenario": per}
    if figures:
        t_min = np.arange(steps) * m.dt_s / 60.0
        summary["figure"] = str(time_series_figure(
            t_min, series, outdir / f"{fig}.png",
            title=f"{title} (case study {name}, firmware on {target}, HIL)",
            time_label="time (min)", panels=estimated_panels(m, st0, tc0, steps)))
    write_json(outdir / "summary.json", summary)
    return summary
