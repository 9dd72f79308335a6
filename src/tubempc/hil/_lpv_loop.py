"""The closed loop the scheduled and the tracking HIL runs share: the design's own LPV plant
against the firmware in an emulated MCU (:mod:`tubempc.hil.scheduled`,
:mod:`tubempc.hil.tracking`).

The plant is the polytopic model the design was certified for,

    x+ = A(lam) x + B u + w,   y = C(lam) x + v,   w in W, v in V, lam on the simplex,

with lam drawn at random (every fourth sample a vertex of the simplex), w and v random convex
combinations of the vertices of ``noise`` W and ``noise`` V, from x_0 = xhat_0 + e_0 with e_0 a
random point of the initial error set X0_err. What differs between the families (the frame's
reference, the theorem's checks, the Python reference step, the input matrix of the plant) is a
per-sample callback; the random draws come in the same order for both, so a seed gives the
same plant in either.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.codegen.build import QEMU_TICKS_PER_INSTRUCTION
from tubempc.errors import CodegenError, DimensionError
from tubempc.hil.link import Emulator, Faults, Link, missing_tools
from tubempc.hil.protocol import Layout, Reply
from tubempc.hil.runner import _Log, _log_attempts

__all__ = ["check_run_arguments", "float32_start", "Sample", "LoopTrace", "run_lpv_loop",
           "common_summary", "link_and_timing_summary", "convex", "weights"]


def convex(rng: np.random.Generator, V: np.ndarray) -> np.ndarray:
    """A random convex combination (Dirichlet weights) of the rows of ``V``."""
    return rng.dirichlet(np.ones(V.shape[0])) @ V


def weights(rng: np.random.Generator, k: int, J: int) -> np.ndarray:
    """Random weights, every fourth sample a vertex; rounded to float32 (what the link sends)
    and renormalised in float64, so Python's SIMPLEX_TOL check sees what the firmware sees."""
    lam = np.eye(J)[rng.integers(J)] if k % 4 == 3 else rng.dirichlet(np.ones(J))
    lam = lam.astype(np.float32).astype(float)
    return lam / lam.sum()


def check_run_arguments(design: Any, kind: str, runner: str, target: str, steps: Any,
                        noise: Any, hint: str = "") -> None:
    """The checks both runs make before building anything: the design's ``kind``, the
    target's toolchain, ``steps`` a positive integer and ``noise`` a finite number >= 0.

    Raises
    ------
    DimensionError
        Another kind of design (``hint`` says where it runs), bad ``steps`` or ``noise``.
    CodegenError
        The toolchain of ``target`` is missing.
    """
    if getattr(design, "kind", None) != kind:
        raise DimensionError(f"{runner} needs a {kind} design; got kind "
                             f"{getattr(design, 'kind', type(design).__name__)!r}{hint}")
    missing = missing_tools(target)
    if missing:
        raise CodegenError(f"cannot run HIL on {target}: missing {', '.join(missing)} "
                           "(install them with `make toolchains`)")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise DimensionError(f"steps must be a positive integer; got {steps!r}")
    if not (isinstance(noise, (int, float)) and np.isfinite(noise) and noise >= 0):
        raise DimensionError(f"noise must be a finite number >= 0; got {noise!r}")


def float32_start(xhat0: Any, nx: int) -> np.ndarray:
    """``xhat0`` as a (nx,) vector rounded to float32: the firmware's estimate.

    Raises
    ------
    DimensionError
        ``xhat0`` does not have nx entries.
    """
    start = np.asarray(xhat0, float).reshape(-1)
    if start.shape != (nx,):
        raise DimensionError(f"xhat0 must have shape ({nx},); got {start.shape}")
    return start.astype(np.float32).astype(float)


@dataclass
class Sample:
    """What a family's step callback returns for one sample: the firmware's ``reply``, its
    input ``u`` (float64), the Python controller's ``u_python``, the failed theorem checks,
    the frame's extra inputs to log before ``u`` (``inputs``, e.g. the reference), fields to
    log after ``xhat_next`` (``outputs``) and a value kept per sample (``extra``)."""

    reply: Reply
    u: np.ndarray
    u_python: np.ndarray
    violations: list[str]
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    extra: Any = None


@dataclass
class LoopTrace:
    """The loop's record: plant states and firmware estimates (T+1 each, the start first),
    inputs, statuses, stages, weights, Python inputs, instruction counts and the callbacks'
    ``extra`` values (T each), the link (its attempts and rejected-frame count) and the log
    (still open, for the family's end record)."""

    x: list
    xhat: list
    u: list = field(default_factory=list)
    status: list = field(default_factory=list)
    stage: list = field(default_factory=list)
    lam: list = field(default_factory=list)
    u_python: list = field(default_factory=list)
    instructions: list = field(default_factory=list)
    extra: list = field(default_factory=list)
    link: Link | None = None
    log: _Log | None = None


def run_lpv_loop(design: Any, elf: Path, outdir: Path, target: str, *, steps: int, seed: int,
                 noise: float, start: np.ndarray, layout: Layout,
                 step: Callable[[Link, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                                Sample],
                 input_matrix: Callable[[np.ndarray], np.ndarray], faults: Faults | None,
                 reply_timeout: float, stall_timeout: float,
                 on_connected: Any) -> LoopTrace:
    """Run ``steps`` samples of the design's plant with the firmware ``elf`` in the loop.

    ``step(link, k, x, xhat, y, lam)`` takes one sample through the link and checks it;
    ``input_matrix(lam)`` is the plant's B at the weights. Writes ``hil-log.jsonl`` (start,
    frames, samples; an error record and the log closed if anything raises) and
    ``emulator.log`` into ``outdir``.
    """
    s = design.system
    rng = np.random.default_rng(seed)
    W, V = (float(noise) * np.asarray(P.vertices, float) for P in (s.W, s.V))
    E0 = np.asarray(design.initial_error.vertices, float)
    x = start + convex(rng, E0)
    log = _Log(outdir / "hil-log.jsonl")
    log.write(event="start", family=design.kind, target=target, steps=int(steps),
              seed=int(seed), noise=float(noise), xhat0=start.tolist(), x0=x.tolist())
    trace = LoopTrace(x=[x], xhat=[start], log=log)
    where: dict[str, Any] = {"k": -1, "logged": 0}
    try:
        with Emulator(elf, outdir / "emulator.log", target=target) as emu:
            if on_connected is not None:
                on_connected(emu)
            link = Link(emu.sock, layout, reply_timeout=reply_timeout,
                        stall_timeout=stall_timeout, faults=faults, emulator=emu)
            trace.link = link
            link.init(start)
            n0 = _log_attempts(log, link, 0, design.kind, -1, where)
            xhat = start
            for k in range(int(steps)):
                where["k"] = k
                lam = weights(rng, k, s.n_vertices)
                y = np.tensordot(lam, s.C, axes=1) @ x + convex(rng, V)
                out = step(link, k, x, xhat, y, lam)
                rep = out.reply
                ticks = rep.ticks / QEMU_TICKS_PER_INSTRUCTION
                n0 = _log_attempts(log, link, n0, design.kind, k, where)
                log.write(event="sample", k=k, stage=int(rep.stage), x=x.tolist(),
                          xhat=xhat.tolist(), y=y.tolist(), lam=lam.tolist(), **out.inputs,
                          u=out.u.tolist(), status=rep.status_name,
                          u_python=out.u_python.tolist(), xhat_next=rep.xhat.tolist(),
                          **out.outputs, instructions=ticks, violations=out.violations)
                x = (np.tensordot(lam, s.A, axes=1) @ x + input_matrix(lam) @ out.u
                     + convex(rng, W))
                xhat = np.array(rep.xhat, dtype=float)
                trace.x.append(x)
                trace.xhat.append(xhat)
                trace.u.append(out.u)
                trace.status.append(rep.status_name)
                trace.stage.append(int(rep.stage))
                trace.lam.append(lam)
                trace.u_python.append(out.u_python)
                trace.instructions.append(ticks)
                trace.extra.append(out.extra)
    except BaseException as exc:
        if trace.link is not None:
            _log_attempts(log, trace.link, where["logged"], design.kind, int(where["k"]))
        log.write(event="error", type=type(exc).__name__, message=str(exc), k=where["k"])
        log.close()
        raise
    return trace


def common_summary(design: Any, target: str, steps: int, seed: int, noise: float,
                   trace: LoopTrace) -> dict:
    """The summary fields both runs write first (the family adds its own after them)."""
    return {"family": design.kind, "target": target, "samples": int(steps), "seed": int(seed),
            "noise": float(noise), "stages": design.n_stages,
            "regions_per_stage": [int(st_.law.n_regions) for st_ in design.stages],
            "plant": "the design's LPV model (w in W, v in V, lam on the simplex)"}


def link_and_timing_summary(target: str, trace: LoopTrace, dev_u: float, dev_x: float,
                            tol: float) -> dict:
    """The summary fields both runs write last: statuses, frames, deviations from the Python
    controller against ``tol``, and the QEMU instruction counts (None on AVR)."""
    ins = np.array(trace.instructions, dtype=float)
    return {"statuses": sorted(set(trace.status)), "frames_sent": len(trace.link.attempts),
            "bad_frames_detected": int(trace.link.firmware_rejected),
            "max_deviation_u": dev_u, "max_deviation_xhat": dev_x, "deviation_tolerance": tol,
            "within_tolerance": bool(max(dev_u, dev_x) <= tol),
            "instructions_per_step": None if target == "avr" else {
                "max": float(ins.max()), "mean": float(ins.mean()),
                "note": "QEMU -icount instruction counts, not cycles"}}
