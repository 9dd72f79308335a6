"""Embedded benchmark of the generated firmware (issue 7): sizes, per-step counts, host times.

    .venv/bin/python benchmarks/embedded.py [DESIGN.json ...] [--steps 200] [--out DIR]
        [--layout regions domain lattice]

For every design given (default: every ``out/*/design.json`` found, e.g. case 1.1, the CSTR
and the fluidized bed once their designs are saved) it exports float32 firmware, builds and runs
the closed-loop harness on the host, QEMU Cortex-M4F / M3 and simavr ATmega328P, and prints per
target: flash and RAM (``*-size`` of the minimal image), stack (``-fstack-usage``),
*instructions* per step on Cortex-M (QEMU ``-icount``: not cycles), exact *cycles* per step on
the AVR and the time at 16 MHz, host nanoseconds per step. Side by side, in the same run: the
on-line QP of the Mayne et al. (2006) baseline, on the stage-N problem of the same design (the
baseline's QP has the same size) at the states of the closed loop, solved by daqp two ways:
``daqp_quadprog`` of daqp's C solver called through ctypes (the C symbols of the installed
wheel; checked against the Python result at every state; the ctypes call overhead, measured on
a no-op call, is reported beside it) and ``daqp.solve`` from Python. Ratios are from this one
run.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import time
from pathlib import Path

import numpy as np

from tubempc.codegen import CodegenError, export_c
from tubempc.codegen.build import run_loop
from tubempc.codegen.report import default_scenario, format_report, measure_target
from tubempc.control import Design


def _qp_seconds(design: Design, states: np.ndarray, reps: int = 5) -> tuple[float, str]:
    """Median seconds per on-line QP (daqp from Python) at ``states``."""
    law = design.stages[-1].law
    if getattr(law, "kind", "") == "online-qp":
        problem, what = law.problem, "baseline design's own QP"
    else:
        problem, what = design.stage_problem(design.n_stages), "stage-N QP of this design"
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for x in states:
            problem.online_qp(x)
        times.append((time.perf_counter() - t0) / len(states))
    return float(np.median(times)), what


_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)


class _DAQPProblem(ctypes.Structure):
    # leading fields of daqp's DAQPProblem (types.h); later fields zero (no binaries/levels)
    _fields_ = [("n", ctypes.c_int), ("m", ctypes.c_int), ("ms", ctypes.c_int), ("H", _DP),
                ("f", _DP), ("A", _DP), ("bupper", _DP), ("blower", _DP), ("sense", _IP),
                ("reserved", ctypes.c_char * 256)]


class _DAQPResult(ctypes.Structure):
    _fields_ = [("x", _DP), ("lam", _DP), ("fval", ctypes.c_double),
                ("soft_slack", ctypes.c_double), ("exitflag", ctypes.c_int),
                ("iter", ctypes.c_int), ("solve_time", ctypes.c_double),
                ("setup_time", ctypes.c_double), ("reserved", ctypes.c_char * 256)]


def _daqp_c_seconds(problem, states: np.ndarray, reps: int = 5) -> tuple[float, float] | None:
    """Median seconds per ``daqp_quadprog`` (C, through ctypes) and the ctypes overhead of a
    no-op call; None if the C API does not reproduce the Python solution."""
    import daqp

    lib = ctypes.CDLL(daqp.__file__)
    lib.daqp_quadprog.restype = None
    Aeq = problem.Aeq if problem.Aeq is not None else np.zeros((0, problem.H.shape[0]))
    meq = Aeq.shape[0]
    H = np.ascontiguousarray(problem.H, dtype=float)
    A = np.ascontiguousarray(np.vstack([Aeq, problem.A]), dtype=float)
    n, m = H.shape[0], A.shape[0]
    sense = np.concatenate([np.full(meq, 5), np.zeros(m - meq)]).astype(np.intc)
    keep, calls = [], []
    for th in states:
        f = np.ascontiguousarray(problem.f + problem.F @ th)
        eq = problem.beq + problem.Beq @ th if meq else np.zeros(0)
        ub = np.ascontiguousarray(np.concatenate([eq, problem.b + problem.B @ th]))
        lb = np.ascontiguousarray(np.concatenate([eq, np.full(m - meq, -1e30)]))
        x, lam = np.zeros(n), np.zeros(m)
        qp = _DAQPProblem(n, m, 0, H.ctypes.data_as(_DP), f.ctypes.data_as(_DP),
                          A.ctypes.data_as(_DP), ub.ctypes.data_as(_DP), lb.ctypes.data_as(_DP),
                          sense.ctypes.data_as(_IP))
        res = _DAQPResult()
        res.x, res.lam = x.ctypes.data_as(_DP), lam.ctypes.data_as(_DP)
        keep.append((f, ub, lb, x, lam))
        calls.append((ctypes.byref(res), ctypes.byref(qp), res, x, th))
    checked = 0
    for r_ref, q_ref, res, x, th in calls:  # the layout is right only if the answers agree
        lib.daqp_quadprog(r_ref, q_ref, None)
        z, _ = problem.online_qp(th)  # None also outside Theta, which daqp does not know
        if z is None:
            continue
        checked += 1
        if res.exitflag not in (1, 2) or np.max(np.abs(z - x)) > 1e-6 * max(1.0, np.abs(z).max()):
            return None
    if checked == 0:
        return None
    times, noop = [], []
    nop = lib.daqp_default_settings  # void f(DAQPSettings*): a cheap C call of one argument
    settings = ctypes.create_string_buffer(512)
    for _ in range(reps):
        t0 = time.perf_counter()
        for r_ref, q_ref, *_ in calls:
            lib.daqp_quadprog(r_ref, q_ref, None)
        times.append((time.perf_counter() - t0) / len(calls))
        t0 = time.perf_counter()
        for _c in calls:
            nop(settings)
        noop.append((time.perf_counter() - t0) / len(calls))
    return float(np.median(times)), float(np.median(noop))


def _measure_layout(design: Design, out: Path, sc, layout: str):
    from tubempc.codegen.report import TargetReport

    res = export_c(design, out, precision="float32", scenario=sc, layout=layout)
    t = res.tables
    dims = (t.nx, t.nu, t.ny, t.nv)
    host_run = run_loop(res.outdir, "host", dims)
    reports = [measure_target(res.outdir, "host", dims)]
    for target in ("cortex-m4", "cortex-m3", "avr"):
        try:
            reports.append(measure_target(res.outdir, target, dims, host_run.raw))
        except CodegenError as exc:  # e.g. the tables do not fit the ATmega328P's 32 KB
            msg = str(exc)
            over = [ln for ln in msg.splitlines() if "overflowed by" in ln]
            note = (f"does not fit: {over[0].split(': ', 1)[-1]}" if over
                    else msg.splitlines()[-1][:160])
            reports.append(TargetReport(target, False, note))
    return res, host_run, reports


def bench(path: Path, out: Path, steps: int,
          layouts: tuple[str, ...] = ("regions", "domain", "lattice")) -> None:
    design = Design.load(path)
    name = path.parent.name or path.stem
    if design.kind != "offline-tube":
        print(f"\n== {path}: a {design.kind} design (on-line QP), nothing to export")
        return
    sc = default_scenario(design, steps=steps)
    host_ns = float("nan")
    for layout in layouts:
        try:
            res, host_run, reports = _measure_layout(design, out / name / layout, sc, layout)
        except CodegenError as exc:  # e.g. "lattice" needs one input and a continuous law
            print(f"\n== {path} [layout {layout}]: not exported ({exc})")
            continue
        if layout == "regions":  # the ratio below is against the default layout
            host_ns = reports[0].per_step_median or float("nan")
        t = res.tables
        print(f"\n== {path} [layout {layout}]: {t.n_stages} stages, {t.n_regions} regions "
              f"{list(t.regions_per_stage)}, {res.compact.n_nodes} tree nodes, "
              f"{res.compact.n_hyperplanes} shared hyperplanes, {len(res.compact.law_f)} laws, "
              f"{steps}-step closed loop from xhat0 = {np.round(sc.xhat0, 3).tolist()}")
        print(format_report(reports))
    xs = np.vstack([np.asarray(sc.xhat0)[None], _states(host_run)])
    states = xs[: min(len(xs), 100)]
    qp_s, what = _qp_seconds(design, states)
    law = design.stages[-1].law
    problem = law.problem if getattr(law, "kind", "") == "online-qp" else \
        design.stage_problem(design.n_stages)
    c = _daqp_c_seconds(problem, states)
    print(f"on-line QP ({what}, {problem.H.shape[0]} variables, {problem.A.shape[0]} "
          "inequalities) at the loop's states:")
    if c is None:
        print("  daqp C API: layout not recognised (answers differ), C timing not available")
    else:
        print(f"  daqp C solver (daqp_quadprog via ctypes): {c[0] * 1e6:.2f} us per solve "
              f"(of which ~{c[1] * 1e6:.2f} us ctypes call overhead)")
        print(f"  ratio daqp C / firmware step on the host: {c[0] * 1e9 / host_ns:,.0f}x, "
              f"without the ctypes overhead {(c[0] - c[1]) * 1e9 / host_ns:,.0f}x "
              "(goal >= 20x)")
    print(f"  daqp from Python (problem.online_qp, incl. the wrapper): {qp_s * 1e6:.1f} us; "
          f"ratio {qp_s * 1e9 / host_ns:,.0f}x")


def _states(run) -> np.ndarray:
    return run.xhat_next[:-1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("designs", nargs="*", type=Path, help="design.json files")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", type=Path, default=Path("out/benchmarks/embedded"))
    p.add_argument("--layout", nargs="+", default=["regions", "domain", "lattice"],
                   choices=["regions", "domain", "lattice"], help="table layouts to measure")
    args = p.parse_args(argv)
    designs = args.designs or sorted(Path("out").glob("*/design.json"))
    print("designs available:", ", ".join(str(d) for d in designs) or "none")
    if not designs:
        print("no design.json found: save one (e.g. `tubempc reproduce case-1.1`) or pass paths")
        return 1
    for path in designs:
        bench(path, args.out, args.steps, tuple(args.layout))
    return 0


if __name__ == "__main__":
    sys.exit(main())
