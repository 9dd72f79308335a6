"""``tubempc hil --case case-3.1 --target cortex-m4 --out DIR``: arguments and implementation;
``tubempc hil --design DESIGN.json`` runs a scheduled or tracking design against its LPV plant
instead (a tracking design with ``--reference=LEVELS`` and ``--reference-period``, or the
design's default jump sequence).

:mod:`tubempc.cli` registers it with ``add_parser(sub)`` and dispatches the
``hil`` command to :func:`run` (through :func:`tubempc.exitcodes.run_command`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from tubempc.exitcodes import EXIT_OK, EXIT_VIOLATION

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``hil`` and its arguments on ``subparsers`` (of argparse)."""
    from tubempc.hil.runner import CASE_NAMES

    p = subparsers.add_parser(
        "hil", help="hardware-in-the-loop: the bed twin against the firmware in an emulator",
        description="Run a case-3 study with the generated controller firmware in QEMU "
                    "(mps2-an386, Cortex-M4F) or simavr (ATmega328P) and the nonlinear "
                    "fluidized-bed digital twin in Python, over an emulated UART (framed "
                    "protocol, CRC-16). Writes hil-log.jsonl, the case's figure and "
                    "summary.json. See docs/hil.md.")
    p.add_argument("--case", choices=CASE_NAMES, default="case-3.1",
                   help="the case study (default case-3.1)")
    p.add_argument("--target", choices=("cortex-m4", "avr"), default="cortex-m4",
                   help="the emulated controller: cortex-m4 (QEMU mps2-an386) or avr "
                        "(ATmega328P in simavr); default cortex-m4")
    p.add_argument("--out", type=Path, default=Path("out/hil"),
                   help="output folder (default out/hil)")
    p.add_argument("--steps", type=int, default=None,
                   help="samples per scenario (default 90: 90 min of the bed)")
    p.add_argument("--realtime", type=float, default=None, metavar="FACTOR",
                   help="pace the loop at FACTOR x real time (one 60 s sample every 60/FACTOR "
                        "s) and count deadline misses; default: as fast as possible")
    p.add_argument("--deadline", type=float, default=None, metavar="SECONDS",
                   help="per-sample deadline (default: the pacing period)")
    p.add_argument("--stall-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="stop the emulator after this long without a valid reply (default 10)")
    p.add_argument("--design", type=Path, default=None, metavar="DESIGN",
                   help="a scheduled-tube or tracking-tube design file: run its firmware "
                        "against the design's LPV plant and check the family's theorem at "
                        "every sample (replaces --case; see tubempc.hil.scheduled and "
                        "tubempc.hil.tracking)")
    p.add_argument("--reference", default=None, metavar="LEVELS",
                   help="with a tracking --design: reference levels, ';' between levels and "
                        "',' between the components of one, e.g. --reference=-10,3,-25,0 "
                        "(one tracked output) or --reference='1,2;3,4'; each held for "
                        "--reference-period samples, the last to the end. Default: the "
                        "range's middle, its vertices, the middle again")
    p.add_argument("--reference-period", type=int, default=None, metavar="SAMPLES",
                   help="samples per reference level (default: steps / number of levels)")
    p.add_argument("--seed", type=int, default=0,
                   help="with --design: seed of the weights, noise and initial error")
    p.add_argument("--parameter-information", choices=("measured", "estimated"),
                   default="measured",
                   help="with --case: measured (the feedforward design told k_p, dH; default) "
                        "or estimated (the offset-free design that sees T only; cortex-m4; "
                        "tubempc.hil.estimated)")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.set_defaults(hil_run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the loop; 0, or EXIT_VIOLATION when a constraint was violated or the firmware's
    trajectory left the float32 tolerance of the all-Python loop."""
    if getattr(args, "design", None) is not None:
        if getattr(args, "parameter_information", "measured") == "estimated":
            from tubempc.errors import DimensionError

            raise DimensionError("--parameter-information estimated is for --case (the bed's "
                                 f"offset-free design); {args.design} is a saved design")
        return _run_design(args)
    if getattr(args, "parameter_information", "measured") == "estimated":
        from tubempc.hil.estimated import run_hil_estimated

        s = run_hil_estimated(args.case, args.target, args.out, steps=args.steps,
                              stall_timeout=args.stall_timeout)
        return _report(args, s, f"{s['case']} (estimated) on {s['target']}: {s['samples']} "
                       f"samples, max deviation from the Python loop {s['max_deviation_x']:.2e}"
                       f" (x) / {s['max_deviation_u']:.2e} (u), {s['constraint_violations']} "
                       f"violations in the certified scenarios; written to {args.out}",
                       "constraint_violations")
    from tubempc.hil.runner import run_hil

    res = run_hil(args.case, args.target, args.out, steps=args.steps,
                  realtime_factor=args.realtime, deadline_s=args.deadline,
                  stall_timeout=args.stall_timeout)
    s = res.summary
    return _report(args, s, f"{s['case']} on {s['target']}: {s['samples']} samples, "
                   f"{s['frames_sent']} frames, {s['bad_frames_detected']} bad frames detected, "
                   f"{s['deadline_misses']} deadline misses, max deviation from the Python loop "
                   f"{s['max_deviation_x']:.2e} (x) / {s['max_deviation_u']:.2e} (u), "
                   f"{s['constraint_violations']} constraint violations; written to {args.out}",
                   "constraint_violations")


def _report(args: argparse.Namespace, summary: dict, line: str, violations: str) -> int:
    """Print ``summary`` as JSON (``--json``) or ``line``; EXIT_OK when the firmware stayed
    within the tolerance of the Python reference and ``summary[violations]`` is 0."""
    if args.json:
        from tubempc._json import dumps

        print(dumps(summary))
    else:
        print(line)
    ok = summary["within_tolerance"] and summary[violations] == 0
    return EXIT_OK if ok else EXIT_VIOLATION


def _run_design(args: argparse.Namespace) -> int:
    """``--design``: the scheduled loop; EXIT_VIOLATION on a theorem violation or a firmware
    trajectory outside HIL_TRAJECTORY_TOL of the Python controller's."""
    from tubempc.control.storage import load_any_design
    from tubempc.hil.scheduled import run_hil_scheduled

    design = load_any_design(args.design)
    steps = 100 if args.steps is None else args.steps
    if getattr(design, "kind", None) == "tracking-tube":
        from tubempc.hil.tracking import run_hil_tracking

        res = run_hil_tracking(design, args.target, args.out, steps=steps, seed=args.seed,
                               reference=_reference(args, design, steps),
                               stall_timeout=args.stall_timeout)
    else:
        if getattr(args, "reference", None) is not None:
            from tubempc.errors import DimensionError

            raise DimensionError("--reference needs a tracking-tube design; "
                                 f"{args.design} is of kind {design.kind!r}")
        res = run_hil_scheduled(design, args.target, args.out, steps=steps, seed=args.seed,
                                stall_timeout=args.stall_timeout)
    s = res.summary
    return _report(args, s, f"{s['family']} design on {s['target']}: {s['samples']} samples, "
                   f"{s['stages']} stages (regions per stage {s['regions_per_stage']}), "
                   f"{s['theorem_violations']} theorem violations, max deviation from the Python "
                   f"controller {s['max_deviation_u']:.2e} (u) / {s['max_deviation_xhat']:.2e} "
                   f"(xhat), statuses {s['statuses']}; written to {args.out}",
                   "theorem_violations")


def _reference(args: argparse.Namespace, design: Any, steps: int) -> Any:
    """The (steps, nr) reference of ``--reference``/``--reference-period`` (None: default)."""
    import numpy as np

    from tubempc.errors import DimensionError

    if args.reference is None:
        if args.reference_period is not None:
            raise DimensionError("--reference-period needs --reference")
        return None
    nr = design.n_reference
    try:
        levels = [[float(v) for v in level.split(",")] for level in
                  str(args.reference).split(";") if level.strip()]
    except ValueError as exc:
        raise DimensionError(f"--reference must be numbers, ',' within a level and ';' "
                             f"between levels; got {args.reference!r}") from exc
    if nr == 1 and len(levels) == 1 and len(levels[0]) > 1:
        levels = [[v] for v in levels[0]]  # one tracked output: -10,3,-25,0 are levels
    if not levels or any(len(lv) != nr for lv in levels):
        raise DimensionError(f"--reference levels must have {nr} component(s) each; got "
                             f"{args.reference!r}")
    period = args.reference_period or max(1, steps // len(levels))
    if period < 1:
        raise DimensionError(f"--reference-period must be >= 1; got {period}")
    L = np.array(levels, dtype=float)
    return L[np.minimum(np.arange(steps) // period, len(levels) - 1)]
