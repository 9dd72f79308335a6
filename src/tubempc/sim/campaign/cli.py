"""``tubempc campaign``: the Monte Carlo campaign command.

:func:`run` returns the codes of :mod:`tubempc.exitcodes` (0 ok, 5 a theorem condition was
violated in some run; 130 when interrupted, the finished chunks kept) and raises the typed
errors that :func:`tubempc.exitcodes.run_command` maps to exit code 2 (bad usage or input).
Every argument is checked before anything is written, so a bad request leaves no file behind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tubempc._files import check_output_dir
from tubempc._json import dumps
from tubempc._progress import Progress
from tubempc.errors import DimensionError
from tubempc.exitcodes import EXIT_INTERRUPTED, EXIT_OK, EXIT_VIOLATION

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``campaign`` command to an ``argparse`` sub-parser collection."""
    from tubempc.sim.campaign.families import FAMILIES
    from tubempc.sim.campaign.registry import CASES, CONTROLLERS, SEPARATE_CAMPAIGNS
    from tubempc.sim.campaign.tracking import (
        DEFAULT_REFERENCE_PERIOD,
        DEFAULT_SETTLE,
        DEFAULT_UNREACHABLE,
    )

    c = subparsers.add_parser(
        "campaign", help="Monte Carlo campaign of a design: many runs, every Theorem 1 flag",
        description="Simulate many closed-loop runs of a design (vectorised, on Dask) and "
                    "count the violations of every condition of Theorem 1. Results stream to "
                    "Parquet files in --out; running the same command again resumes.")
    names = sorted(CASES) + sorted(SEPARATE_CAMPAIGNS)
    c.add_argument("case", nargs="?", help=f"a case study ({', '.join(names)}); "
                                           "or use --design")
    c.add_argument("--design", type=Path, help="a saved design.json to campaign instead")
    c.add_argument("--controller", default="proposed", choices=CONTROLLERS,
                   help="with CASE: the proposed design or the mayne2006 baseline")
    c.add_argument("--runs", type=int, required=True, help="number of runs")
    c.add_argument("--steps", type=int, required=True, help="steps per run")
    c.add_argument("--out", type=Path, required=True, help="campaign folder (resumable)")
    c.add_argument("--scheduler", help="address of a running Dask scheduler "
                                       "(default: a local cluster)")
    c.add_argument("--workers", type=int, default=2, help="local cluster workers (default 2)")
    c.add_argument("--threads", action="store_true",
                   help="local cluster of threads instead of processes")
    c.add_argument("--chunk-size", type=int, default=2000, help="runs per chunk (default 2000)")
    c.add_argument("--families", default=",".join(FAMILIES),
                   help=f"comma-separated scenario families (default all: "
                        f"{','.join(FAMILIES)})")
    c.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    c.add_argument("--no-plots", action="store_true", help="skip the figures")
    t = c.add_argument_group(
        "tracking designs", "each run draws a random piecewise-constant reference: levels "
        "uniform in the design's reference range (a share among its unreachable references), "
        "held for geometric times (docs/campaigns.md, 'Tracking designs')")
    t.add_argument("--reference-period", type=float, default=None, metavar="P",
                   help=f"mean number of steps a reference level is held (>= 1; default "
                        f"{DEFAULT_REFERENCE_PERIOD:g})")
    t.add_argument("--settle-steps", type=int, default=None, metavar="S",
                   help=f"a segment held at least S steps is checked at its end for x in the "
                        f"tube of the closest admissible steady state (default {DEFAULT_SETTLE})")
    t.add_argument("--unreachable-fraction", type=float, default=None, metavar="F",
                   help=f"share of levels drawn among the unreachable references of the range "
                        f"(0..1; default {DEFAULT_UNREACHABLE:g})")
    return c


def _design(args: argparse.Namespace) -> tuple[Any, dict[str, Any], Any]:
    from tubempc.sim.campaign.registry import case_design, case_plant

    if (args.case is None) == (args.design is None):
        raise DimensionError("give either CASE or --design path/design.json (not both)")
    if args.design is not None:
        from tubempc.control.storage import load_any_design

        return load_any_design(args.design), {"design_file": str(args.design)}, None
    return (case_design(args.case, args.controller),
            {"case": args.case, "controller": args.controller}, case_plant(args.case))


def run(args: argparse.Namespace) -> int:
    """Run the ``campaign`` command; returns the exit code."""
    from tubempc.sim.campaign.registry import SEPARATE_CAMPAIGNS
    from tubempc.sim.campaign.runner import CampaignConfig, run_campaign

    if args.case in SEPARATE_CAMPAIGNS:
        import importlib

        return int(importlib.import_module(SEPARATE_CAMPAIGNS[args.case]).run_cli(args))

    families = tuple(f for f in str(args.families).replace(" ", "").split(",") if f)
    config = CampaignConfig(runs=args.runs, steps=args.steps, chunk_size=args.chunk_size,
                            families=families, seed=args.seed,
                            reference_period=getattr(args, "reference_period", None),
                            settle=getattr(args, "settle_steps", None),
                            unreachable=getattr(args, "unreachable_fraction", None))
    if args.workers < 1 or args.workers > 1024:
        raise DimensionError(f"--workers must be in 1..1024, got {args.workers}")
    check_output_dir(args.out)
    design, meta, plant = _design(args)
    bar = Progress("campaign")

    def progress(done: int, total: int) -> None:
        bar(f"{done}/{total} chunks")

    try:
        summary = run_campaign(design, args.out, config, scheduler=args.scheduler,
                               n_workers=args.workers, processes=not args.threads,
                               progress=progress, plots=not args.no_plots, design_meta=meta,
                               plant=plant)
    except KeyboardInterrupt:
        bar.close()
        sys.stderr.write(f"campaign interrupted: the finished chunks are in {args.out}; "
                         "run the same command again to resume\n")
        return EXIT_INTERRUPTED
    except BaseException:
        bar.close()
        raise
    bar.done()
    keys = ("runs", "steps", "violations", "violations_by_condition", "margin_convention",
            "worst_margin", "steps_per_second")
    keys += ("tracking",) if "tracking" in summary else ()
    print(dumps({k: summary[k] for k in keys}))
    print(f"summary written to {args.out / 'summary.json'}")
    return EXIT_OK if summary["violations"] == 0 else EXIT_VIOLATION
