"""The hardware-in-the-loop run of a case-3 study (issue 8; the report's Fig. 3.2 loop).

The plant is the nonlinear fluidized-bed digital twin exactly as in the all-Python loop of
:mod:`tubempc.cases.case_3` (the same ``bed_plant``, the same ``BedScenario`` draws from the
same seed, the same start), except that ``u`` comes from the generated firmware running in
QEMU (mps2-an386, Cortex-M4F) or in simavr (ATmega328P) over the emulated UART. Every
exchange is logged to ``hil-log.jsonl`` (one JSON object a line, flushed at once, so the log
survives a crash), and the run writes the case's figure from the firmware's outputs and
``summary.json``.

This module imports :mod:`tubempc.cases` (it runs a case study); the protocol and link
modules do not.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from tubempc._json import dumps, write_json
from tubempc.codegen.build import QEMU_TICKS_PER_INSTRUCTION
from tubempc.errors import DimensionError
from tubempc.hil.link import Emulator, Faults, Link, build_firmware
from tubempc.hil.protocol import Layout
from tubempc.tolerances import HIL_TRAJECTORY_TOL

__all__ = ["run_hil", "HILResult", "VariantRun", "CASE_NAMES"]

CASE_NAMES = ("case-3.1", "case-3.2", "case-3.3", "case-3.4")


@dataclass(frozen=True)
class VariantRun:
    """One scenario of the case in the loop: the twin's states ``x (T+1, 2)``, the
    firmware's inputs ``u (T, 1)`` and statuses, the all-Python loop's ``x_python``,
    ``u_python``, the weights and disturbances, the firmware's instruction count per step."""

    label: str
    x: np.ndarray
    u: np.ndarray
    status: tuple[str, ...]
    lam: np.ndarray
    w: np.ndarray
    x_python: np.ndarray
    u_python: np.ndarray
    instructions: np.ndarray
    exchange_s: np.ndarray
    deadline_misses: int
    violations: int


@dataclass(frozen=True)
class HILResult:
    """What :func:`run_hil` measured: ``summary`` (as written to summary.json), the runs, and
    the files written (``log``, ``summary``, the figure)."""

    summary: dict
    runs: tuple[VariantRun, ...]
    files: dict


class _Log:
    """JSON lines, flushed line by line."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = open(path, "w", encoding="utf-8")

    def write(self, **row: Any) -> None:
        self._fh.write(dumps(row, indent=None) + "\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _log_attempts(log: _Log, link: Link, start: int, variant: str, k: int,
                  where: dict | None = None) -> int:
    for a in link.attempts[start:]:
        log.write(event="frame", variant=variant, k=k, seq=a.seq, fault=a.fault,
                  outcome=a.outcome, status=a.status, echo=a.echo, frame=a.frame.hex(),
                  tx=a.tx.hex(), rx=a.rx.hex(),
                  ms=round(a.seconds * 1e3, 4))
    if where is not None:
        where["logged"] = len(link.attempts)
    return len(link.attempts)


def _variants(case_name: str) -> tuple[str, str, list]:
    from tubempc.cases import case_3

    if case_name not in CASE_NAMES:
        raise DimensionError(f"case must be one of {', '.join(CASE_NAMES)}; got {case_name!r}")
    return case_3.CASES[case_name.removeprefix("case-")]


def run_hil(case: str = "case-3.1", target: str = "cortex-m4", out: str | Path = "hil-out",
            *, steps: int | None = None, variants: Any = None,
            realtime_factor: float | None = None, deadline_s: float | None = None,
            faults: Faults | None = None, reply_timeout: float = 0.05,
            stall_timeout: float = 10.0, figures: bool = True, built: Any = None,
            on_connected: Any = None) -> HILResult:
    """Run a case-3 study with the controller firmware in the loop.

    Parameters
    ----------
    case:
        ``"case-3.1"`` .. ``"case-3.4"`` (the scenarios of :data:`tubempc.cases.case_3.CASES`;
        all are run with the Table 3.1 design, so a +-2 % variant is outside its certified
        sets, as in ``reproduce case-3``).
    target:
        ``"cortex-m4"`` (QEMU mps2-an386) or ``"avr"`` (ATmega328P in libsimavr, through the
        generated UART-to-TCP bridge).
    out:
        Output folder: ``hil-log.jsonl``, ``emulator.log``, ``summary.json``, the figure,
        ``firmware/``.
    steps:
        Samples per scenario (default ``case_3.STEPS``, 90 min).
    variants:
        Indices of the case's scenarios to run (default all).
    realtime_factor:
        None: as fast as possible. r > 0: one sample every ``dt / r`` seconds of wall clock
        (scaled real time); a sample whose work (output, exchange, plant) takes longer than
        the deadline is a deadline miss.
    deadline_s:
        The per-sample deadline in seconds (default: the pacing period; None and unpaced:
        misses are not counted).
    faults:
        Injected link faults (tests, robustness runs).
    reply_timeout, stall_timeout:
        Seconds before a retransmission; seconds without a valid reply before the emulator is
        stopped and :class:`~tubempc.hil.EmulatorStalledError` raised.
    figures:
        Write the case's figure from the firmware's outputs.
    built:
        A :class:`~tubempc.cases.case_3.Case3` to reuse (default: ``case_3.build()``).
    on_connected:
        Called with the :class:`~tubempc.hil.link.Emulator` once connected (tests: kill it).

    Raises
    ------
    EmulatorStalledError, EmulatorExitedError
        The emulator stopped answering or died; the log is kept.
    CodegenError
        The toolchain is missing or the build failed.
    """
    from tubempc.cases import case_3
    from tubempc.errors import CodegenError
    from tubempc.hil.link import missing_tools

    fig, title, specs = _variants(case)
    missing = missing_tools(target)  # before the design is built: fail fast
    if missing:
        raise CodegenError(f"cannot run HIL on {target}: missing {', '.join(missing)} "
                           "(install them with `make toolchains`)")
    steps = case_3.STEPS if steps is None else steps
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise DimensionError(f"steps must be a positive integer; got {steps!r}")
    idx = list(range(len(specs))) if variants is None else [int(i) for i in variants]
    if not idx or any(not 0 <= i < len(specs) for i in idx):
        raise DimensionError(f"variants must be indices in 0..{len(specs) - 1}; got {variants!r}")
    if realtime_factor is not None and not realtime_factor > 0:
        raise DimensionError(f"realtime_factor must be > 0 or None; got {realtime_factor!r}")
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    cs = case_3.build(variants=False) if built is None else built
    design, model = cs.design, cs.model
    s = design.system
    layout = Layout(s.nx, s.nu, s.ny, s.n_vertices)
    elf = build_firmware(design, outdir / "firmware", target)
    period = None if realtime_factor is None else model.dt_s / realtime_factor
    deadline = deadline_s if deadline_s is not None else period
    log = _Log(outdir / "hil-log.jsonl")
    log.write(event="start", case=case, target=target, steps=int(steps), variants=idx,
              realtime_factor=realtime_factor, deadline_s=deadline,
              faults=None if faults is None else {k: v for k, v in faults.__dict__.items()
                                                   if k != "rng"})
    runs: list[VariantRun] = []
    link: Link | None = None
    where = {"variant": "", "k": -1}  # the sample in progress, for the log of a failed run
    try:
        with Emulator(elf, outdir / "emulator.log", target=target) as emu:
            if on_connected is not None:
                on_connected(emu)
            link = Link(emu.sock, layout, reply_timeout=reply_timeout,
                        stall_timeout=stall_timeout, faults=faults, emulator=emu)
            for i in idx:
                label, kw, inlet, noise = specs[i]
                where["variant"] = label
                runs.append(_run_variant(cs, link, log, label, kw, inlet, noise, int(steps),
                                         period, deadline, where))
    except BaseException as exc:
        if link is not None:  # the attempts of the exchange that failed
            _log_attempts(log, link, where["logged"] if "logged" in where else 0,
                          str(where["variant"]), int(where["k"]))
        log.write(event="error", type=type(exc).__name__, message=str(exc),
                  variant=where["variant"], k=where["k"])
        log.close()
        raise
    attempts = list(link.attempts)
    host_bad = link.parser.bad_crc + link.parser.bad_length
    last_rej = link.firmware_rejected
    files: dict[str, Path] = {"log": log.path, "emulator_log": outdir / "emulator.log", "elf": elf}
    if figures:
        files[fig] = _figure(cs, fig, title, case, target, runs, outdir)
    summary = {"family": str(design.kind),
               **_summary(case, target, runs, attempts, last_rej, host_bad, deadline, steps)}
    write_json(outdir / "summary.json", summary)
    files["summary"] = outdir / "summary.json"
    log.write(event="end", **{k: summary[k] for k in ("samples", "bad_frames_detected",
                                                      "deadline_misses")})
    log.close()
    return HILResult(summary, tuple(runs), files)


def _run_variant(cs: Any, link: Link, log: _Log, label: str, kw: dict, inlet: float,
                 noise: float, steps: int, period: float | None,
                 deadline: float | None, where: dict) -> VariantRun:
    from tubempc.cases import case_3

    design, model = cs.design, cs.model
    plant = case_3.bed_plant(design, model, inlet)
    scenario = case_3.BedScenario(model, **kw)
    rng = np.random.default_rng(case_3.SEED)
    xhat0 = np.asarray(case_3.START, dtype=float)
    x = xhat0 + case_3.INITIAL_ERROR
    n0 = len(link.attempts)
    where.update(k=-1, logged=n0)
    link.init(xhat0)
    n0 = _log_attempts(log, link, n0, label, -1, where)
    X, U = design.system.X, design.system.U
    xs, us, st, lams, ws, ins, ex = [x], [], [], [], [], [], []
    misses = violations = 0
    t_next = time.monotonic()
    for k in range(steps):
        where["k"] = k
        t0 = time.monotonic()
        lam, w, v = scenario.sample(k, None, rng)
        y = np.asarray(plant.output(x, lam, v), dtype=float)
        t1 = time.monotonic()
        rep = link.step(y, lam)
        t2 = time.monotonic()
        u = np.array(rep.u, dtype=float)
        x_next = np.asarray(plant.step(x, u, lam, w), dtype=float)
        work = time.monotonic() - t0
        miss = deadline is not None and work > deadline
        misses += int(miss)
        bad = not (X.contains(x) and U.contains(u))
        violations += int(bad)
        n0 = _log_attempts(log, link, n0, label, k, where)
        log.write(event="sample", variant=label, k=k, x=x.tolist(), y=y.tolist(),
                  lam=np.asarray(lam).tolist(), w=np.asarray(w).tolist(), u=u.tolist(),
                  status=rep.status_name, stage=rep.stage, xhat_next=rep.xhat.tolist(),
                  instructions=rep.ticks / QEMU_TICKS_PER_INSTRUCTION, n_steps=rep.n_steps,
                  n_rejected=rep.n_rejected, exchange_ms=round((t2 - t1) * 1e3, 4),
                  deadline_miss=bool(miss), violation=bool(bad))
        xs.append(x_next)
        us.append(u)
        st.append(rep.status_name)
        lams.append(np.asarray(lam, dtype=float))
        ws.append(np.asarray(w, dtype=float))
        ins.append(rep.ticks / QEMU_TICKS_PER_INSTRUCTION)
        ex.append(t2 - t1)
        x = x_next
        if period is not None:
            t_next += period
            time.sleep(max(0.0, t_next - time.monotonic()))
    violations += int(not X.contains(x))  # the final state too, as simulate's flags do
    ref = case_3.run(cs, case_3.BedScenario(model, **kw), inlet_K=inlet, noise_K=noise,
                     steps=steps)
    arrays = [np.array(xs), np.array(us), np.array(lams), np.array(ws),
              np.asarray(ref.x, dtype=float), np.asarray(ref.u, dtype=float), np.array(ins),
              np.array(ex)]
    for arr in arrays:
        arr.setflags(write=False)
    x_a, u_a, lam_a, w_a = arrays[:4]
    phys = case_3.physical_margin(cs, SimpleNamespace(x=x_a, lam=lam_a, u=u_a, w=w_a))
    return VariantRun(label, x_a, u_a, tuple(st), lam_a, w_a, arrays[4], arrays[5], arrays[6],
                      arrays[7], misses, violations + int(np.count_nonzero(phys < 0.0)))


def _deviation(r: VariantRun) -> tuple[float, float]:
    """max |x - x_python|, max |u - u_python| over the samples both loops ran (the Python
    loop stops at a failed status)."""
    n = min(len(r.u), len(r.u_python))
    return (float(np.max(np.abs(r.x[:n + 1] - r.x_python[:n + 1]))),
            float(np.max(np.abs(r.u[:n] - r.u_python[:n]))) if n else 0.0)


def _summary(case: str, target: str, runs: list[VariantRun], attempts: list, rejected: int,
             host_bad: int, deadline: float | None, steps: int) -> dict:
    dev_x = max(_deviation(r)[0] for r in runs)
    dev_u = max(_deviation(r)[1] for r in runs)
    faults: dict[str, int] = {}
    outcomes: dict[str, int] = {}
    for a in attempts:
        if a.fault:
            faults[a.fault] = faults.get(a.fault, 0) + 1
        outcomes[a.outcome] = outcomes.get(a.outcome, 0) + 1
    ins = np.concatenate([r.instructions for r in runs])
    ex = np.concatenate([r.exchange_s for r in runs])
    return {"case": case, "target": target, "samples": int(sum(len(r.u) for r in runs)),
            "steps_per_scenario": int(steps), "scenarios": [r.label for r in runs],
            "frames_sent": len(attempts), "faults_injected": faults, "outcomes": outcomes,
            "bad_frames_detected": int(rejected), "host_rejected_reply_frames": int(host_bad),
            "deadline_s": deadline, "deadline_misses": int(sum(r.deadline_misses for r in runs)),
            "max_deviation_x": dev_x, "max_deviation_u": dev_u,
            "deviation_tolerance": HIL_TRAJECTORY_TOL,
            "within_tolerance": bool(max(dev_x, dev_u) <= HIL_TRAJECTORY_TOL),
            "constraint_violations": int(sum(r.violations for r in runs)),
            "statuses": sorted(set(s for r in runs for s in r.status)),
            "instructions_per_step": None if target == "avr" else {
                "max": float(ins.max()), "mean": float(ins.mean()),
                "note": "QEMU -icount instruction counts, not cycles"},
            "exchange_ms": {"median": float(np.median(ex) * 1e3),
                            "max": float(ex.max() * 1e3)},
            "per_scenario": [{"scenario": r.label, "samples": len(r.u),
                              "max_deviation_x": _deviation(r)[0],
                              "max_deviation_u": _deviation(r)[1],
                              "violations": r.violations, "deadline_misses": r.deadline_misses}
                             for r in runs]}


def _figure(cs: Any, fig: str, title: str, case: str, target: str, runs: list[VariantRun],
            outdir: Path) -> Path:
    """The case's figure, as ``reproduce case-3`` draws it, from the firmware's inputs."""
    from tubempc.cases import case_3
    from tubempc.cases.figures import time_series_figure
    from tubempc.plants.bed_feedforward import bed_feedforward_input, bed_theta_from_weights

    m, K = cs.model, case_3.KELVIN
    bound = case_3.setpoint_bound(cs.design)
    series = []
    for r in runs:
        theta = bed_theta_from_weights(m, r.lam)
        t_in = m.u_s + bed_feedforward_input(m, theta) + r.u[:, 0] + r.w[:, 1]
        x = r.x[:-1]
        series.append((r.label, np.column_stack([x[:, 0] + m.x_s[0], x[:, 1] + m.x_s[1] - K,
                                                 t_in - K])))
    t_min = np.arange(len(runs[0].u)) * m.dt_s / 60.0
    return time_series_figure(
        t_min, series, outdir / f"{fig}.png",
        title=f"{title} (case study {case.removeprefix('case-')}, firmware on {target}, HIL)",
        time_label="time (min)",
        panels=case_3.bed_panels(m, bound))
