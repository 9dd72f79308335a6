"""The ``tubempc`` command: design, simulate, reproduce, info, report, codegen, campaign, hil.

Exit codes are those of :mod:`tubempc.exitcodes` (0 ok, 1 internal error, 2 bad usage or
input, 3 infeasible design or failed certificate, 4 solver failure, 5 a theorem condition
violated in a simulation, 6 hardware-in-the-loop failure, 130 interrupted).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from tubempc._files import check_output_dir, check_output_files
from tubempc._json import dumps
from tubempc._progress import Progress
from tubempc.errors import DimensionError
from tubempc.exitcodes import (  # noqa: F401  (re-exported: tests and scripts use them here)
    EXIT_BUG,
    EXIT_HIL,
    EXIT_INFEASIBLE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SOLVER,
    EXIT_USAGE,
    EXIT_VIOLATION,
    run_command,
)

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

    from tubempc.control import Design

__all__ = ["main", "CASES", "Progress"]

#: case name -> module with ``reproduce(out_dir, progress=None) -> dict`` (paths written).
CASES: dict[str, str] = {
    "case-1.1": "tubempc.cases.case_1_1",
    "case-1.2": "tubempc.cases.case_1_2",
    "case-3": "tubempc.cases.case_3",
    "case-3-transition": "tubempc.cases.case_3_transition",
}


def _vector(text: str) -> list[float]:
    try:
        return [float(t) for t in text.replace(" ", "").split(",") if t]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") \
            from exc


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tubempc",
        description="Off-line output-feedback tube-based robust MPC for uncertain LPV systems.",
        epilog="exit codes: 0 ok, 1 internal error, 2 bad usage or input, 3 infeasible design "
               "or failed certificate, 4 solver failure, 5 theorem violated in a simulation or "
               "campaign, 6 hardware-in-the-loop failure, 130 interrupted",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    from tubempc import __version__

    p.add_argument("--version", action="version", version=f"tubempc {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = sub.add_parser("design", help="design a controller from a TOML spec file")
    d.add_argument("spec", type=Path, help="the TOML spec (see tubempc.spec)")
    d.add_argument("--out", type=Path, default=Path("out/design"),
                   help="output folder (default out/design): design.json + design.npz")
    d.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="spread the tube synthesis's candidate screening over a running Dask "
                        "scheduler (e.g. tcp://127.0.0.1:8786)")

    s = sub.add_parser("simulate", help="simulate a saved design (any family) on its LPV "
                                        "model")
    s.add_argument("design", type=Path, help="a design.json")
    s.add_argument("--x0", type=_vector, required=True,
                   help="true initial state, e.g. --x0=-3.4,-7.6 (use '=' before a negative "
                        "value)")
    s.add_argument("--xhat0", type=_vector, help="initial estimate (default: x0)")
    s.add_argument("--steps", type=int, default=30, help="number of samples (default 30)")
    s.add_argument("--scenario", default="random",
                   choices=["constant", "random", "vertex", "adversarial"],
                   help="uncertainty scenario for lam, w, v (default random)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--reference", type=_vector, default=None,
                   help="tracking designs only (and required for them): the reference levels, "
                        "nr numbers per level, e.g. --reference=-10,3,-25,0 (one tracked "
                        "output: four levels)")
    s.add_argument("--reference-period", type=int, default=None, metavar="N",
                   help="samples per reference level (default: the steps spread evenly over "
                        "the levels; the last level holds to the end)")
    s.add_argument("--out", type=Path, default=Path("out/simulate"),
                   help="output folder (default out/simulate): summary.json, trajectory.csv, "
                        "trajectory.png")

    r = sub.add_parser("reproduce", help="reproduce a case study of the report")
    r.add_argument("case", choices=sorted(CASES), help="the case study")
    r.add_argument("--out", type=Path, help="output folder (default out/CASE)")
    r.add_argument("--format", default="png", choices=["png", "pdf", "svg"],
                   help="format of the figure files (default png; pdf, svg for papers)")

    i = sub.add_parser("info", help="describe a saved design: sets, regions, certificate")
    i.add_argument("design", type=Path, help="a design.json")
    i.add_argument("--json", action="store_true", help="print JSON instead of text")

    rp = sub.add_parser("report", help="write a self-contained HTML report of a saved design")
    rp.add_argument("design", type=Path, help="a design.json")
    rp.add_argument("--out", type=Path, default=Path("out/report"),
                    help="output folder (default out/report): report.html and fig-*.FORMAT")
    rp.add_argument("--x0", type=_vector, help="true initial state of the closed loop "
                                               "(default: xhat0)")
    rp.add_argument("--xhat0", type=_vector, help="initial estimate of the closed loop "
                                                  "(default: a point far out in the domain)")
    rp.add_argument("--steps", type=int, default=30, help="closed-loop steps (default 30)")
    rp.add_argument("--scenario", default="random",
                    choices=["constant", "random", "vertex", "adversarial"],
                    help="uncertainty scenario of the closed loop (default random)")
    rp.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    rp.add_argument("--format", default="svg", choices=["svg", "pdf", "png"],
                    help="format of the figure files (the page embeds SVG; default svg)")

    from tubempc.codegen import cli as codegen_cli
    from tubempc.hil import cli as hil_cli
    from tubempc.sim.campaign import cli as campaign_cli

    codegen_cli.add_parser(sub)
    campaign_cli.add_parser(sub)
    hil_cli.add_parser(sub)
    return p


def _cmd_design(args: argparse.Namespace) -> int:
    from tubempc.spec import read_spec

    check_output_files(args.out, ("design.json", "design.npz"))
    spec = read_spec(args.spec)
    progress = Progress("mpQP")
    synthesis = Progress("design")
    client = None
    try:
        mapper = None
        if args.scheduler is not None:
            from tubempc.sim.campaign.runner import _connect  # the campaigns' connection

            client = _connect(args.scheduler, 0, True, None)[0]

            def mapper(f, items):  # noqa: ANN001, ANN202 - the builtin map's signature
                return client.gather(client.map(f, list(items), pure=False))
        import warnings

        from tubempc.control import DesignQualityWarning

        with warnings.catch_warnings():
            # the quality line below says it, once, with the numbers
            warnings.simplefilter("ignore", DesignQualityWarning)
            design = spec.build(progress=progress, synthesis_progress=synthesis,
                                mapper=mapper)
    finally:
        synthesis.close()
        progress.close()
        if client is not None:
            client.close()
    path = design.save(args.out / "design.json")
    print(f"design written to {path} (min certificate margin {design.min_margin:.3e})")
    quality = design.info.get("quality")
    if quality is not None:
        print(f"quality: {quality['summary']}")
    if spec.family == "tracking":
        V = design.theta_set.vertices @ design.steady.G.T
        print(f"tracking: {design.n_stages} stages (horizon {design.horizon}), regions "
              f"{[st.law.n_regions for st in design.stages]}; reference range box "
              f"{[b.tolist() for b in design.reference_range.bounding_box()]}; admissible "
              f"tracked outputs G theta in {V.min(axis=0).tolist()} .. "
              f"{V.max(axis=0).tolist()}")
    if spec.family == "scheduled":
        D1 = design.stages[0].domain
        volume = f", D_1 volume {D1.volume:.4g}" if D1.dim <= 3 else ""
        print(f"scheduled: {design.n_stages} stages ({design.n_stages - design.horizon - 1} "
              f"transient, horizon {design.horizon}), regions "
              f"{[st.law.n_regions for st in design.stages]}{volume}")
    return EXIT_OK


_SIM_FILES = ("summary.json", "trajectory.csv", "trajectory.png")


def _start_vectors(args: argparse.Namespace, design: Design) -> tuple[np.ndarray, np.ndarray]:
    """``--x0`` and ``--xhat0`` checked under their own names; x0 must lie in X."""
    import numpy as np

    from tubempc._validation import as_vector

    system = design.system
    x0 = as_vector(args.x0, "--x0", system.nx)
    xhat0 = x0.copy() if args.xhat0 is None else as_vector(args.xhat0, "--xhat0", system.nx)
    A, b = system.X.normalised
    excess = A @ x0 - b
    if np.max(excess) > 0:
        row = int(np.argmax(excess))
        raise DimensionError(f"--x0 {x0.tolist()} is outside the state constraint set X "
                             f"(row {row} of X's normalised H-representation exceeded by "
                             f"{float(excess[row]):.3g}); the theorem assumes x0 in X")
    return x0, xhat0


def _reference_levels(args: argparse.Namespace, design: Design) -> tuple[np.ndarray, int]:
    """``--reference`` as levels (L, nr), each checked to lie in the design's reference range,
    and ``--reference-period`` (default: the steps spread evenly over the levels)."""
    import numpy as np

    tracking = getattr(design, "kind", None) == "tracking-tube"
    if not tracking:
        if args.reference is not None or args.reference_period is not None:
            raise DimensionError(f"--reference and --reference-period are for tracking "
                                 f"designs; {args.design} is a {design.kind} design")
        return np.zeros((0, 0)), 0
    nr = design.n_reference
    if not args.reference:
        raise DimensionError(f"--reference is required for a tracking design ({nr} number(s) "
                             "per level, e.g. --reference=-10,3,-25,0 for one tracked output)")
    values = np.asarray(args.reference, dtype=float)
    if values.size % nr:
        raise DimensionError(f"--reference must hold {nr} number(s) per level (the tracked "
                             f"outputs); got {values.size}: {values.tolist()}")
    levels = values.reshape(-1, nr)
    A, b = design.reference_range.normalised
    for i, r in enumerate(levels):
        excess = float(np.max(A @ r - b))
        if excess > 0:
            lo, hi = design.reference_range.bounding_box()
            raise DimensionError(f"--reference level {i + 1} = {r.tolist()} is outside the "
                                 f"design's reference range (box {lo.tolist()} .. "
                                 f"{hi.tolist()}) by {excess:.3g}; the laws are solved only "
                                 "over that range")
    if args.reference_period is None:
        period = -(-args.steps // len(levels))
    elif not 1 <= args.reference_period <= 100_000:
        raise DimensionError(f"--reference-period must be in 1..100000, got "
                             f"{args.reference_period}")
    else:
        period = args.reference_period
    return levels, period


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from tubempc.control.storage import load_any_design
    from tubempc.sim import LPVPlant, simulate
    from tubempc.sim.outputs import (
        family_notes,
        plot_run,
        run_summary,
        tracking_notes,
        write_trajectory_csv,
    )
    from tubempc.sim.scenarios import scenario_for

    check_output_files(args.out, _SIM_FILES)
    if args.steps < 1 or args.steps > 100_000:
        raise DimensionError(f"--steps must be in 1..100000, got {args.steps}")
    design = load_any_design(args.design)
    levels, period = _reference_levels(args, design)
    x0, xhat0 = _start_vectors(args, design)
    controller = design.controller(xhat0)
    loop = None
    if levels.size:
        from tubempc.tracking import ReferenceLoop

        signal = levels[np.minimum(np.arange(args.steps) // period, len(levels) - 1)]
        controller = loop = ReferenceLoop(controller, signal)
    sc = scenario_for(args.scenario, design, controller)
    result = simulate(LPVPlant(design.system), controller, x0, xhat0, args.steps, sc,
                      rng=np.random.default_rng(args.seed))
    summary = run_summary(result, design.Q, design.R, design=str(args.design),
                          kind=design.kind, scenario=args.scenario, seed=args.seed, x0=x0,
                          xhat0=xhat0, files=dict(zip(("summary", "trajectory", "figure"),
                                                      _SIM_FILES, strict=True)))
    summary.update(family_notes(design, result, xhat0))
    if loop is not None:
        summary.update(tracking_notes(design, result, loop, levels, period))
    args.out.mkdir(parents=True, exist_ok=True)
    from tubempc._json import write_json

    write_json(args.out / "summary.json", summary)
    write_trajectory_csv(result, args.out / "trajectory.csv", loop=loop)
    plot_run(result, args.out / "trajectory.png",
             title=f"{args.scenario} scenario, seed {args.seed}", loop=loop)
    short = {k: v for k, v in summary.items()
             if k not in ("status", "stage", "files", "reference", "theta")}
    print(dumps(short))
    print(f"written to {args.out}: {', '.join(_SIM_FILES)}")
    start = summary.get("start_margin")
    if start is not None and start < 0:
        # the scheduled family's start condition, xhat0 in D_1 (docs/theory.md's theorem)
        print(f"tubempc simulate: infeasible start: xhat0 = {xhat0.tolist()} is outside the "
              f"stage-1 set D_1 by {-start:.3g} (its feasible starts, `tubempc info`); the "
              "theorem's guarantees do not apply to this run", file=sys.stderr)
        return EXIT_INFEASIBLE
    if result.n_steps and result.status[0] == "infeasible":
        print(f"tubempc simulate: infeasible start: the stage-1 problem has no solution at "
              f"xhat0 = {xhat0.tolist()} (outside the domain of attraction); the loop stopped "
              "after the safe input of step 0", file=sys.stderr)
        return EXIT_INFEASIBLE
    if result.initial_error_in_tube is False:
        print("tubempc simulate: note: x0 - xhat0 is outside the estimation tube St_1, so the "
              "start breaks an assumption of Theorem 1 (give --xhat0 closer to --x0)",
              file=sys.stderr)
    if not result.all_hold:
        print(f"tubempc simulate: a condition of Theorem 1 failed: "
              f"{ {k: v for k, v in result.violations().items() if v} }"
              + (f"; {result.stop_reason}" if result.stop_reason else ""), file=sys.stderr)
        return EXIT_VIOLATION
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace) -> int:
    module = importlib.import_module(CASES[args.case])
    out = args.out if args.out is not None else Path("out") / args.case
    check_output_dir(out)
    progress = Progress(args.case)
    try:
        from tubempc.cases.figures import figure_format

        with figure_format(args.format):
            written = module.reproduce(out, progress=progress)
    finally:
        progress.close()
    for name, path in written.items():
        print(f"{name}: {path}")
    return EXIT_OK


def _cmd_info(args: argparse.Namespace) -> int:
    from tubempc.control.report import describe
    from tubempc.control.storage import load_any_design

    design = load_any_design(args.design)
    info = describe(design)
    if info["family"] == "tube" and not info["info"].get("quality"):
        # a design saved without it (older files, quality=False): computed now, not stored
        import warnings

        from tubempc.control.design import assess_quality

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            info["info"]["quality"] = assess_quality(design)
    if args.json:
        print(dumps(info))
    else:
        from tubempc.control.report import format_description

        print(format_description(info))
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from tubempc.control.storage import load_any_design
    from tubempc.report import build_report

    check_output_files(args.out, ("report.html",))
    design = load_any_design(args.design)
    written = build_report(design, args.out, x0=args.x0, xhat0=args.xhat0, steps=args.steps,
                           scenario=args.scenario, seed=args.seed, fmt=args.format,
                           design_path=str(args.design))
    for name, path in written.items():
        print(f"{name}: {path}")
    return EXIT_OK


def _cmd_codegen(args: argparse.Namespace) -> int:
    from tubempc.codegen import cli as codegen_cli

    check_output_dir(args.out)
    return codegen_cli.run(args)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from tubempc.sim.campaign import cli as campaign_cli

    # tracking designs run with random reference steps (tubempc.sim.campaign.tracking)
    return campaign_cli.run(args)


def _cmd_hil(args: argparse.Namespace) -> int:
    from tubempc.hil import cli as hil_cli

    check_output_dir(args.out)
    return hil_cli.run(args)


_COMMANDS = {"design": _cmd_design, "simulate": _cmd_simulate, "reproduce": _cmd_reproduce,
             "info": _cmd_info, "report": _cmd_report, "codegen": _cmd_codegen,
             "campaign": _cmd_campaign, "hil": _cmd_hil}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (see :mod:`tubempc.exitcodes`)."""
    args = _parser().parse_args(argv)
    return run_command(args.command, _COMMANDS[args.command], args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
