"""Measure exported firmware: flash, RAM, instructions or cycles per step, host time per step.

Used by ``tubempc codegen --report`` and ``benchmarks/embedded.py``. Each report states the
design family (offline-, scheduled- or tracking-tube) and the regions per stage; every number
says what it is:
QEMU counts *instructions* (SysTick under ``-icount``; QEMU does not model cycles), simavr
counts exact ATmega328P *cycles*, the host benchmark measures wall-clock nanoseconds.
"""

from __future__ import annotations

import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.codegen.build import AVR_HZ, build, missing_tools, run_loop, sizes
from tubempc.codegen.emit import LoopScenario
from tubempc.codegen.tables import (
    SCHEDULED_FAMILY,
    TRACKING_FAMILY,
    CodegenError,
    FirmwareTables,
)

__all__ = ["TargetReport", "measure_target", "host_ns_per_step", "default_scenario",
           "format_report"]


@dataclass(frozen=True)
class TargetReport:
    """One target's measurements (``None`` where the target has no such number)."""

    target: str
    available: bool
    note: str = ""
    flash_bytes: int | None = None
    ram_bytes: int | None = None
    stack_bytes: int | None = None
    table_bytes: int | None = None
    unit: str | None = None  # "instructions" (QEMU), "cycles" (simavr), "ns" (host)
    per_step_median: float | None = None
    per_step_max: float | None = None
    us_at_16mhz_max: float | None = None
    matches_host: bool | None = None
    steps: int | None = None
    statuses: dict[str, int] | None = None
    family: str | None = None  # the design's kind: offline-, scheduled- or tracking-tube
    regions_per_stage: tuple[int, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def default_scenario(design: Any, steps: int = 200, seed: int = 12345) -> LoopScenario:
    """Start at the mean of the stage-1 law's region vertices (inside its convex domain, so
    feasible), with no initial estimation error. Scheduled family: the mean of the vertices
    of D_1, the set a feasible estimate starts in (the law's domain P_1 holds the vertex
    points p_j, not the estimate)."""
    if getattr(design, "kind", "") == SCHEDULED_FAMILY:
        V = np.asarray(design.stages[0].domain.vertices, dtype=float)
        x = tuple(float(v) for v in V.mean(axis=0))
        return LoopScenario(xhat0=x, x0=x, steps=steps, seed=seed)
    sol = design.stages[0].law.solution
    V = np.vstack([np.asarray(r.vertices) for r in sol.regions])
    if getattr(design, "kind", "") == TRACKING_FAMILY:
        return _tracking_scenario(design, V, steps, seed)
    x = tuple(float(v) for v in V.mean(axis=0))
    return LoopScenario(xhat0=x, x0=x, steps=steps, seed=seed)


def _tracking_scenario(design: Any, V: np.ndarray, steps: int, seed: int) -> LoopScenario:
    """Tracking family: the start is the x-part of the mean of the stage-1 law's vertices in
    (xhat, r) (the feasible set does not depend on r, so any reference of the range may go
    with it); the reference jumps every steps // (2 + range vertices) steps through the
    middle of the range, each vertex of the range (the far ends, usually unreachable on
    purpose: the loop must go to the closest admissible steady state) and the middle again."""
    nx = design.system.nx
    x = tuple(float(v) for v in V[:, :nx].mean(axis=0))
    corners = np.asarray(design.reference_range.vertices, dtype=float)
    mid = corners.mean(axis=0)
    levels = (mid, *corners, mid)
    period = max(1, steps // len(levels))
    return LoopScenario(xhat0=x, x0=x, steps=steps, seed=seed,
                        reference=tuple(tuple(float(v) for v in lv) for lv in levels),
                        reference_period=period)


def host_ns_per_step(outdir: str | Path) -> float:
    """Nanoseconds per ``tmpc_step`` on the host (best of 7 runs of the recorded loop)."""
    bdir = build(outdir, "host")
    proc = subprocess.run([str(Path(bdir).resolve() / "bench")], capture_output=True,
                          text=True, timeout=120, check=False)
    fields = proc.stdout.split()
    if proc.returncode != 0 or len(fields) < 2 or fields[0] != "ns_per_step":
        raise CodegenError(f"the host benchmark failed: {proc.stdout} {proc.stderr}")
    return float(fields[1])


def _counts(status: np.ndarray) -> dict[str, int]:
    names = {0: "ok", 1: "infeasible", 2: "bad_input"}
    return {names[int(s)]: int(np.sum(status == s)) for s in np.unique(status)}


def measure_target(outdir: str | Path, target: str, dims: tuple[int, int, int, int],
                   host_raw: tuple[str, ...] | None = None,
                   tables: FirmwareTables | None = None) -> TargetReport:
    """Build and run ``target``; a missing toolchain gives ``available=False`` and a note.
    With the export's ``tables`` the report also states the family and the regions per
    stage."""
    what: dict[str, Any] = {} if tables is None else {
        "family": tables.family, "regions_per_stage": tuple(tables.regions_per_stage)}
    missing = missing_tools(target)
    if missing:
        return TargetReport(target, False, f"missing {', '.join(missing)} (make toolchains)",
                            **what)
    if target == "host":
        run = run_loop(outdir, "host", dims)
        ns = host_ns_per_step(outdir)
        return TargetReport("host", True, "wall clock, -O2", unit="ns", per_step_median=ns,
                            steps=len(run.raw), statuses=_counts(run.status), **what)
    run = run_loop(outdir, target, dims)
    sz = sizes(outdir, target)
    per = run.per_step if run.per_step is not None else np.zeros(0)
    unit = "cycles" if target == "avr" else "instructions"
    us = float(per.max()) / AVR_HZ * 1e6 if target == "avr" and per.size else None
    note = ("exact cycles (simavr), ATmega328P at 16 MHz" if target == "avr" else
            "instructions (QEMU -icount SysTick), not cycles")
    return TargetReport(
        target, True, note, flash_bytes=sz.flash, ram_bytes=sz.ram, stack_bytes=sz.stack,
        table_bytes=sz.tables, unit=unit,
        per_step_median=float(np.median(per)) if per.size else None,
        per_step_max=float(per.max()) if per.size else None, us_at_16mhz_max=us,
        matches_host=None if host_raw is None else run.raw == host_raw, steps=len(run.raw),
        statuses=_counts(run.status), **what)


def format_report(reports: list[TargetReport], header: str = "") -> str:
    """A plain-text table of ``reports`` (after a line naming the family and the regions per
    stage, when the reports carry them)."""
    lines = [header] if header else []
    described = [r for r in reports if r.family is not None]
    if described:
        r0 = described[0]
        per = list(r0.regions_per_stage or ())
        lines.append(f"family {r0.family}: {len(per)} stages, {sum(per)} regions, regions per "
                     f"stage {per}")
    lines.append(f"{'target':<10} {'flash B':>8} {'RAM B':>6} {'stack B':>7} {'per step':>22} "
                 f"{'max':>10} {'max @16MHz':>11} {'= host':>6}")
    for r in reports:
        if not r.available:
            lines.append(f"{r.target:<10} not available: {r.note}")
            continue
        per = "-" if r.per_step_median is None else f"{r.per_step_median:,.1f} {r.unit}"
        mx = "-" if r.per_step_max is None else f"{r.per_step_max:,.0f}"
        us = "-" if r.us_at_16mhz_max is None else f"{r.us_at_16mhz_max:,.1f} us"
        same = "-" if r.matches_host is None else ("yes" if r.matches_host else "NO")
        lines.append(f"{r.target:<10} {r.flash_bytes or '-':>8} {r.ram_bytes or '-':>6} "
                     f"{r.stack_bytes or '-':>7} {per:>22} {mx:>10} {us:>11} {same:>6}")
    return "\n".join(lines)
