"""``tubempc codegen DESIGN``: the command's arguments and implementation.

The lead's :mod:`tubempc.cli` wires it in with ``add_parser(sub)`` and by dispatching the
``codegen`` command to :func:`run`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tubempc.codegen.emit import TARGETS, LoopScenario, default_layout, export_c
from tubempc.codegen.tables import PRECISIONS, CodegenError

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``codegen`` and its arguments on ``subparsers`` (of argparse)."""
    p = subparsers.add_parser(
        "codegen", help="generate the C99 firmware of a saved design",
        description="Generate portable C99 firmware of the on-line step of a saved design "
                    "(observer, stage schedule, explicit law, status, safe output), with a "
                    "Makefile for host, Cortex-M4F, Cortex-M3 and ATmega328P.")
    p.add_argument("design", type=Path,
                   help="a design.json written by Design.save, ScheduledDesign.save or "
                        "TrackingDesign.save (any family with explicit laws)")
    p.add_argument("--target", choices=TARGETS, default="host",
                   help="default target of the generated Makefile (default host)")
    p.add_argument("--precision", choices=PRECISIONS, default="float32",
                   help="working precision (default float32; float64 is not available on avr)")
    p.add_argument("--out", type=Path, default=Path("out/codegen"),
                   help="output folder (default out/codegen)")
    p.add_argument("--layout", choices=("regions", "domain", "lattice"), default=None,
                   help="tables: 'regions' checks every region's rows exactly as the Python "
                        "law does; 'domain' checks the stage domain for single-candidate "
                        "leaves (about half the flash); 'lattice' (one input) stores the law "
                        "as a max-min of its pieces, no tree (smallest). Default: domain on "
                        "avr, else regions")
    p.add_argument("--steps", type=int, default=200,
                   help="closed-loop steps of the test harness (default 200)")
    p.add_argument("--report", action="store_true",
                   help="build and measure: flash/RAM, instructions (QEMU) or cycles "
                        "(simavr) per step, host time per step; needs the toolchains")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(codegen_run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Export (and with ``--report`` build and measure) the firmware; returns 0."""
    from tubempc.codegen.report import default_scenario, format_report, measure_target
    from tubempc.control.storage import load_any_design

    design = load_any_design(args.design)  # any family: dispatched on the recorded kind
    if not 1 <= int(args.steps) <= 100_000:
        raise CodegenError(f"--steps must be in 1..100000, got {args.steps}")
    sc: LoopScenario = default_scenario(design, steps=int(args.steps))
    layout = args.layout or default_layout(args.target)
    result = export_c(design, args.out, target=args.target, precision=args.precision,
                      scenario=sc, layout=layout)
    t = result.tables
    print(f"firmware written to {result.outdir} ({t.family}, {args.precision}, layout {layout}, "
          f"{t.n_stages} stages, "
          f"{t.n_regions} regions, {result.compact.n_nodes} tree nodes, "
          f"{len(result.compact.law_f)} laws, {result.compact.n_hyperplanes} "
          f"hyperplanes); build with: make -C {result.outdir} {args.target}")
    _warn_avr_flash(result)
    if not args.report:
        return 0
    dims = (t.nx, t.nu, t.ny, t.nv)
    targets = ["host"] + [args.target] if args.target != "host" else ["host"]
    reports = [measure_target(result.outdir, "host", dims, tables=t)]
    if args.target != "host":
        from tubempc.codegen.build import run_loop

        host_raw = run_loop(result.outdir, "host", dims).raw
        reports.append(measure_target(result.outdir, args.target, dims, host_raw, tables=t))
    if args.json:
        print(json.dumps([r.to_dict() for r in reports], indent=1))
    else:
        print(format_report(reports, header=f"report ({', '.join(targets)}):"))
    return 0


#: The ATmega328P's flash (the avr target).
_AVR_FLASH = 32 * 1024


def _warn_avr_flash(result: Any) -> None:
    """Say before building when the tables alone exceed the ATmega328P's flash (the linker
    would fail with "region `text' overflowed"), with the numbers and what to do."""
    import sys

    from tubempc.codegen.emit import _index_bits

    if result.target != "avr":
        return
    tables = result.compact.flash_bytes(4, _index_bits(result.tables, result.compact) // 8)
    if tables > _AVR_FLASH:
        print(f"warning: the tables alone take ~{tables} B ({result.tables.n_regions} regions, "
              f"{result.compact.n_nodes} tree nodes), over the ATmega328P's {_AVR_FLASH} B of "
              f"flash by ~{tables - _AVR_FLASH} B: `make avr` will not link; use a Cortex-M "
              "target or a design with fewer regions (docs/codegen.md)", file=sys.stderr)
