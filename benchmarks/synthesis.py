"""Synthesis benchmark (issues 12 and 13): both design families' default synthesis on the
library of LPV systems.

For every system of :mod:`tubempc.systems.library` (and the report's case 3, from
:mod:`tubempc.cases`) this runs, in a subprocess of its own with a timeout,

* ``offline``: ``OfflineTubeMPC.design(system, Q, R, horizon, stages, initial_error)`` with the
  default tube synthesis, timed apart: the tube synthesis (``design_tubes``: gains, tubes,
  regions, certificate) and the explicit laws (the mpQP solves);
* ``scheduled``: ``ScheduledTubeMPC.design(system, Q, R, initial_error)`` with the automatic
  observer gains and transient length (:mod:`tubempc.scheduled.search`; its explicit laws are
  part of the synthesis, so its time includes them); where B varies with lambda, on the model
  of :func:`tubempc.scheduled.with_common_input` (one common B, the input's spread in W; the
  row's family reads "scheduled (common B)");

and prints a Markdown table, one row per system and family: certified or not (the failing
condition if not), wall and CPU time, the stage-1 domain of attraction (D_1 for the scheduled
family), its ratio to the maximal robust control invariant set
(:func:`tubempc.tubes.maximal_rci_outer`, an upper bound no design of either family can beat;
computed once per system before the designs, not included in their times), the smallest
certificate margin and the regions of the explicit law per stage.

A benchmark, not a test: nothing is asserted; the figures are this run's, on this machine.

Run::

    .venv/bin/python benchmarks/synthesis.py [--only NAME ...] [--family F] [--timeout S]
        [--bound-time S] [--markdown FILE] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

#: Design settings per system: Q = I and R = r I unless said, horizon 10; the initial error box
#: half-width; a bounding box for the bound where X is unbounded (the CSTR).
DEFAULTS: dict[str, Any] = {"stages": 3, "horizon": 10, "r": 0.01}
SETTINGS: dict[str, dict[str, Any]] = {
    "kothare1996-angular": {"initial_error": 0.02},
    "kothare1996-angular-4v": {"initial_error": 0.02},
    "kothare1996-two-mass": {"initial_error": 0.005},
    "two-mass-two-inputs": {"initial_error": 0.01},
    "mayne2006-double-integrator": {"initial_error": 0.5, "stages": 5},
    "rakovic2005-two-vertex": {"initial_error": 1.0},
    "mass-spring-damper": {"initial_error": 0.05},
    "uncertain-third-pole": {"initial_error": 0.005},
    "triple-integrator-gain": {"initial_error": 0.05},
    "coupled-integrators": {"initial_error": 0.2},
    "report-case-1.1": {"initial_error": 0.5, "stages": 5},
    "report-case-1.2": {"initial_error": 0.01, "stages": 5,
                        "bound_box": ([-1.0, -3.0], [0.08, 1.0])},
    "report-case-3": {"initial_error": [0.5, 0.2], "stages": 1, "q": [0.01, 1.0], "r": 0.1},
}


def _system(name: str):
    if name == "report-case-3":
        from tubempc.cases.designs import case_3_system

        return case_3_system()
    from tubempc.systems.library import LIBRARY

    return LIBRARY[name]()


def _settings(name: str) -> dict[str, Any]:
    return {**DEFAULTS, **SETTINGS.get(name, {})}


def _bound(system: Any, cfg: dict[str, Any], bound_time: float, out: dict[str, Any]) -> Any:
    from tubempc.tubes import maximal_rci_outer

    t0 = time.perf_counter()
    bound = maximal_rci_outer(system, bounding_box=cfg.get("bound_box"), time_limit=bound_time)
    out.update(bound_volume=bound.volume, bound_iterations=bound.iterations,
               bound_converged=bound.converged, bound_seconds=time.perf_counter() - t0,
               bound_note=bound.note)
    print(json.dumps(out), flush=True)  # the bound survives a design timeout
    return bound


def worker(name: str, bound_time: float) -> dict[str, Any]:
    """Design one system with the offline family (in this process) and describe the result
    as a JSON-able dict."""
    from tubempc.control import OfflineTubeMPC
    from tubempc.errors import InfeasibleDesignError
    from tubempc.sets import Polytope
    from tubempc.tubes import design_quality

    cfg = _settings(name)
    system = _system(name)
    out: dict[str, Any] = {"name": name, "family": "offline", "nx": system.nx,
                           "nu": system.nu, "J": system.n_vertices}
    bound = _bound(system, cfg, bound_time, out)
    Q = np.diag(np.broadcast_to(np.asarray(cfg.get("q", 1.0), dtype=float), (system.nx,)))
    R = cfg["r"] * np.eye(system.nu)
    e = np.broadcast_to(np.asarray(cfg["initial_error"], dtype=float), (system.nx,))
    from tubempc.tubes import design_tubes

    w0, c0 = time.perf_counter(), time.process_time()
    try:
        # the synthesis (gains, tubes, regions, certificate) timed apart from the mpQP
        tubes = design_tubes(system, Q, R, cfg["stages"], Polytope.box(-e, e),
                             horizon=cfg["horizon"])
    except InfeasibleDesignError as exc:
        out.update(wall=time.perf_counter() - w0, cpu=time.process_time() - c0,
                   certified=False, condition=exc.condition, margin=exc.margin,
                   stage=getattr(exc, "stage", None), vertex=getattr(exc, "vertex", None),
                   feasible_scale=getattr(exc, "feasible_scale", None),
                   message=str(exc).splitlines()[0][:200])
        return out
    out.update(wall=time.perf_counter() - w0, cpu=time.process_time() - c0, certified=True,
               builds=tubes.parameters.get("evaluations"))
    print(json.dumps(out), flush=True)  # the synthesis survives an mpQP timeout
    w1, c1 = time.perf_counter(), time.process_time()
    design = OfflineTubeMPC.design(system, Q, R, cfg["horizon"], tubes=tubes, quality=False)
    out.update(law_wall=time.perf_counter() - w1, law_cpu=time.process_time() - c1,
               regions=list(design.info.get("regions", [])), min_margin=design.min_margin)
    t1 = time.perf_counter()
    q = design_quality(design, bound=bound)
    out.update(domain=q.domain_volume, ratio_to_bound=q.ratio_to_bound, ratio_to_X=q.ratio_to_X,
               warning=q.warning, summary=q.summary(), domain_seconds=time.perf_counter() - t1)
    return out


def scheduled_worker(name: str, bound_time: float,
                     known_bound: dict[str, Any] | None = None) -> dict[str, Any]:
    """Design one system with the scheduled family (in this process); ``known_bound``: the
    bound fields of the offline run of the same system (else the bound is computed here)."""
    from tubempc.errors import InfeasibleDesignError
    from tubempc.scheduled import ScheduledTubeMPC
    from tubempc.sets import Polytope

    cfg = _settings(name)
    system = _system(name)
    out: dict[str, Any] = {"name": name, "family": "scheduled", "nx": system.nx,
                           "nu": system.nu, "J": system.n_vertices}
    B = [np.asarray(b, dtype=float) for b in system.B]
    if known_bound and known_bound.get("bound_volume") is not None:
        out.update(known_bound)
        print(json.dumps(out), flush=True)
    else:  # the bound of the real system, whatever the design model
        _bound(system, cfg, bound_time, out)
    if any(not np.array_equal(b, B[0]) for b in B[1:]):
        # B varies: design for one common B with the input's spread in W (docs/theory.md,
        # "B(theta) varying"); the design holds for the original system
        from tubempc.scheduled import with_common_input

        system = with_common_input(system)
        out.update(family="scheduled (common B)")
    Q = np.diag(np.broadcast_to(np.asarray(cfg.get("q", 1.0), dtype=float), (system.nx,)))
    R = cfg["r"] * np.eye(system.nu)
    e = np.broadcast_to(np.asarray(cfg["initial_error"], dtype=float), (system.nx,))
    # where X is unbounded the sets are computed in the bound's box (the same region)
    box = cfg.get("bound_box")
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        design = ScheduledTubeMPC.design(
            system, Q, R, Polytope.box(-e, e),
            state_bounds=None if box is None else Polytope.box(*box))
    except InfeasibleDesignError as exc:
        out.update(wall=time.perf_counter() - w0, cpu=time.process_time() - c0,
                   certified=False, condition=exc.condition, margin=exc.margin,
                   stage=exc.stage, vertex=exc.vertex, feasible_scale=exc.feasible_scale,
                   message=str(exc).splitlines()[0][:200])
        return out
    domain = float(design.stages[0].domain.volume)
    bv = out.get("bound_volume")
    out.update(wall=time.perf_counter() - w0, cpu=time.process_time() - c0, certified=True,
               domain=domain, min_margin=design.min_margin,
               ratio_to_bound=None if not bv or not math.isfinite(bv) else domain / bv,
               regions=list(design.info.get("regions", [])),
               observer=design.info.get("observer"), gain_scale=design.info.get("gain_scale"),
               transient=design.info.get("transient"))
    return out


def run_one(name: str, timeout: float, bound_time: float, family: str = "offline",
            known_bound: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run :func:`worker` (or :func:`scheduled_worker`) in a subprocess; a timeout or crash is
    reported, not raised."""
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", name,
           "--bound-time", str(bound_time), "--worker-family", family]
    if known_bound:
        cmd += ["--known-bound", json.dumps(known_bound)]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        partial = _last_json(exc.stdout) or {"name": name}
        partial.update(timeout=True, total_wall=time.perf_counter() - t0, family=family)
        return partial
    result = _last_json(proc.stdout)
    if result is not None and ("domain" in result or result.get("certified") is False
                               or result.get("applicable") is False):
        return result
    tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    result = result or {"name": name, "family": family}
    result.update(crashed=True, message=tail[:200], wall=time.perf_counter() - t0)
    return result


def _last_json(text: str | bytes | None) -> dict[str, Any] | None:
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    for line in reversed((text or "").splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    return None


def _bound_text(r: dict[str, Any]) -> str:
    if "bound_volume" not in r:
        return "-"
    return (f"{_num(r['bound_volume'])} ({r['bound_iterations']} it"
            + ("" if r["bound_converged"] else ", not converged") + ")")


def _num(x: Any, fmt: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return format(x, fmt)


def row(r: dict[str, Any], timeout: float) -> str:
    dims = f"{r.get('nx', '?')}/{r.get('nu', '?')}/{r.get('J', '?')}"
    head = f"| {r['name']} | {r.get('family', 'offline')} | {dims}"
    bound = _bound_text(r)
    if r.get("applicable") is False:
        return (f"{head} | not applicable: B varies with lambda | - | - | - | - | {bound} | "
                "- | - | - |")
    if (r.get("timeout") or r.get("crashed")) and r.get("certified"):
        # the synthesis certified; the explicit laws (mpQP) did not finish
        laws = (f"> {timeout - r['wall'] - r.get('bound_seconds', 0.0):.0f} (timeout)"
                if r.get("timeout") else f"crashed ({r.get('message', '')[:60]})")
        return (f"{head} | yes | {r['wall']:.1f} | {r['cpu']:.1f} | {laws} | "
                f"- | {bound} | - | - | - |")
    if r.get("timeout"):
        return (f"{head} | no: timeout after {timeout:g} s | "
                f"> {timeout:g} | - | - | - | {bound} | - | - | - |")
    if r.get("crashed"):
        return (f"{head} | no: crashed ({r['message']}) | - | - | - | - | "
                f"{bound} | - | - | - |")
    if r["certified"]:
        status = "yes"
        ratio = _num(None if r["ratio_to_bound"] is None else 100 * r["ratio_to_bound"], ".3g")
        ratio = ratio if ratio == "-" else ratio + " %"
        domain, regions = _num(r["domain"]), ", ".join(str(k) for k in r["regions"])
    else:
        where = "".join(f" {k} {r[k]}" for k in ("stage", "vertex") if r.get(k) is not None)
        status = (f"no: {r.get('condition') or 'failed'}{where}"
                  + (f" by {-r['margin']:.3g}" if r.get("margin") is not None else "")
                  + (f"; W, V x {r['feasible_scale']:.3g} certifies"
                     if r.get("feasible_scale") is not None else ""))
        ratio = domain = regions = "-"
    law = ("incl." if str(r.get("family")).startswith("scheduled") and r.get("certified")
           else _num(r.get("law_wall"), ".1f"))
    margin = _num(r.get("min_margin"), ".2g")
    return (f"{head} | {status} | {r['wall']:.1f} | {r['cpu']:.1f} | "
            f"{law} | {domain} | {bound} | {ratio} | {margin} | {regions} |")


HEADER = ("| system | family | states/inputs/vertices | certified | synthesis wall (s) | "
          "synthesis CPU (s) | explicit laws wall (s) | domain of attraction | maximal RCI "
          "bound (iterations) | domain / bound | min margin | regions per stage |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|")
FAMILIES = ("offline", "scheduled")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", metavar="NAME", help="systems to run (default: all)")
    p.add_argument("--timeout", type=float, default=300.0,
                   help="seconds per system (bound and design together), default 300")
    p.add_argument("--bound-time", type=float, default=60.0,
                   help="time limit of the maximal RCI bound per system, default 60 s")
    p.add_argument("--markdown", metavar="FILE", help="also write the table to FILE")
    p.add_argument("--json", metavar="FILE", help="also write the raw results to FILE")
    p.add_argument("--family", choices=FAMILIES + ("both",), default="both",
                   help="design family to run (default: both)")
    p.add_argument("--worker", metavar="NAME", help=argparse.SUPPRESS)
    p.add_argument("--worker-family", choices=FAMILIES, default="offline",
                   help=argparse.SUPPRESS)
    p.add_argument("--known-bound", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        if args.worker_family == "scheduled":
            known = json.loads(args.known_bound) if args.known_bound else None
            print(json.dumps(scheduled_worker(args.worker, args.bound_time, known)),
                  flush=True)
        else:
            print(json.dumps(worker(args.worker, args.bound_time)), flush=True)
        return 0
    families = FAMILIES if args.family == "both" else (args.family,)
    from tubempc.systems.library import LIBRARY

    names = list(LIBRARY) + ["report-case-3"]
    if args.only:
        unknown = [n for n in args.only if n not in names]
        if unknown:
            p.error(f"unknown system(s) {unknown}; choose from {names}")
        names = args.only
    results, lines = [], [HEADER]
    print(HEADER, flush=True)
    for name in names:
        known: dict[str, Any] | None = None
        for family in families:
            r = run_one(name, args.timeout, args.bound_time, family, known)
            # the bound is the system's, not the family's: computed once
            known = {k: r[k] for k in ("bound_volume", "bound_iterations", "bound_converged",
                                       "bound_seconds", "bound_note") if k in r} or known
            results.append(r)
            lines.append(row(r, args.timeout))
            print(lines[-1], flush=True)
    notes = [f"- {r['name']} ({r.get('family', 'offline')}): {r['warning']}"
             for r in results if r.get("warning")]
    notes += [f"- {r['name']} ({r.get('family', 'offline')}): {r['message']}" for r in results
              if r.get("certified") is False and r.get("message")]
    text = "\n".join(lines) + ("\n\n" + "\n".join(notes) if notes else "") + "\n"
    if notes:
        print("\n" + "\n".join(notes))
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(text)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
