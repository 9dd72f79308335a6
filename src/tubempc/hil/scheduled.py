"""Hardware-in-the-loop run of a scheduled design (issue 13): the firmware of the scheduled
family in an emulated MCU against the design's own LPV plant.

The plant is the polytopic model the design was certified for,

    x+ = A(lam) x + B u + w,   y = C(lam) x + v,   w in W, v in V, lam on the simplex,

with lam drawn at random (every fourth sample a vertex of the simplex) and w, v random convex
combinations of the vertices of W and V, from x_0 = xhat_0 + e_0 with e_0 in the initial error
set X0_err. ``u`` comes from the firmware (:func:`tubempc.hil.link.build_firmware`: the same
export as ``tubempc codegen``, float32) over the emulated UART. The theorem of the family
(docs/theory.md, "Scheduled tubes") is checked at every sample on what the firmware did: with
stage i = min(k + 1, N), the firmware's estimate xhat_k lies in D_i, the error x_k - xhat_k in
St_i, x_k in X, u_k in U, the status is ok and the firmware used stage i. Every failed check is
a theorem violation (counted by kind in the summary). Beside it the Python reference
:class:`~tubempc.scheduled.ScheduledController` is fed the same (y, lam), and the deviation of
the firmware's u and xhat from it is reported against HIL_TRAJECTORY_TOL.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._json import write_json
from tubempc.errors import DimensionError
from tubempc.hil._lpv_loop import (
    Sample,
    check_run_arguments,
    common_summary,
    float32_start,
    link_and_timing_summary,
    run_lpv_loop,
)
from tubempc.hil.link import Faults, Link, build_firmware
from tubempc.hil.protocol import Layout
from tubempc.tolerances import HIL_TRAJECTORY_TOL

__all__ = ["run_hil_scheduled", "ScheduledHILResult", "THEOREM_CHECKS"]

#: The checks of every sample (docs/theory.md, "Scheduled tubes", Theorem 1), by name.
THEOREM_CHECKS = ("xhat_in_D", "error_in_St", "x_in_X", "u_in_U", "status_ok", "stage")


@dataclass(frozen=True)
class ScheduledHILResult:
    """What :func:`run_hil_scheduled` measured: ``summary`` (as written to summary.json), the
    plant states ``x (T+1, n)``, the firmware's estimates ``xhat (T+1, n)`` (xhat_0 first),
    inputs ``u (T, m)``, statuses and stages, the weights ``lam (T, J)``, the Python
    controller's ``u_python`` and ``xhat_python``, the firmware's instruction counts (QEMU;
    zeros on AVR), and the files written."""

    summary: dict
    x: np.ndarray
    xhat: np.ndarray
    u: np.ndarray
    status: tuple[str, ...]
    stage: np.ndarray
    lam: np.ndarray
    u_python: np.ndarray
    xhat_python: np.ndarray
    instructions: np.ndarray
    files: dict


def run_hil_scheduled(design: Any, target: str = "cortex-m4", out: str | Path = "hil-out", *,
                      steps: int = 100, seed: int = 0, xhat0: Any = None,
                      noise: float = 1.0, faults: Faults | None = None, reply_timeout: float = 0.05,
                      stall_timeout: float = 10.0, figures: bool = True,
                      on_connected: Any = None) -> ScheduledHILResult:
    """Run a :class:`~tubempc.scheduled.ScheduledDesign` with its firmware in the loop.

    Parameters
    ----------
    design:
        The scheduled design (``kind == "scheduled-tube"``).
    target:
        ``"cortex-m4"`` (QEMU mps2-an386) or ``"avr"`` (ATmega328P in libsimavr).
    out:
        Output folder: ``hil-log.jsonl``, ``emulator.log``, ``summary.json``, ``firmware/``,
        ``hil-scheduled.png``.
    steps:
        Samples.
    seed:
        Seed of the weights, disturbances, noise and initial error.
    xhat0:
        The initial estimate (default: the mean of the vertices of D_1); must lie in D_1.
    noise:
        w and v are drawn from ``noise`` W and ``noise`` V (1: the certified sets; larger
        values leave them, and the theorem's checks must then report violations).
    figures:
        Write ``hil-scheduled.png``: the plant state and the firmware's estimate against D_1
        and D_N (2-state designs; the states over time otherwise) and u of the firmware and of
        the Python controller.
    faults, reply_timeout, stall_timeout, on_connected:
        As for :func:`tubempc.hil.run_hil`.

    Raises
    ------
    DimensionError
        Not a scheduled design, bad ``steps``, or ``xhat0`` outside D_1 (its margin named).
    CodegenError
        The toolchain is missing or the build failed.
    EmulatorStalledError, EmulatorExitedError
        The emulator stopped answering or died; the log is kept.
    """
    from tubempc.scheduled import KIND_SCHEDULED

    check_run_arguments(design, KIND_SCHEDULED, "run_hil_scheduled", target, steps, noise,
                        " (tube designs run in the case-3 loop, tubempc.hil.run_hil)")
    s = design.system
    D1 = design.stages[0].domain
    start = float32_start(np.asarray(D1.vertices, float).mean(axis=0) if xhat0 is None
                          else xhat0, s.nx)
    if design.start_margin(start) < 0:
        raise DimensionError(f"xhat0 = {start.tolist()} is not in D_1 (margin "
                             f"{design.start_margin(start):.3e}): not a feasible start")
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    elf = build_firmware(design, outdir / "firmware", target)
    ctrl = design.controller(start)
    N = design.n_stages
    counts = dict.fromkeys(THEOREM_CHECKS, 0)

    def step(link: Link, k: int, x: np.ndarray, xhat: np.ndarray, y: np.ndarray,
             lam: np.ndarray) -> Sample:
        i = min(k + 1, N)
        stage = design.stages[i - 1]
        rep = link.step(y, lam)
        u = np.array(rep.u, dtype=float)
        failed = [name for name, ok in (
            ("xhat_in_D", stage.domain.contains(xhat)),
            ("error_in_St", stage.estimation_tube.contains(x - xhat)),
            ("x_in_X", s.X.contains(x)), ("u_in_U", s.U.contains(u)),
            ("status_ok", rep.status_name == "ok"), ("stage", rep.stage == i))
            if not ok]
        for name in failed:
            counts[name] += 1
        u_py = ctrl.step(y, lam)
        return Sample(rep, u, u_py, failed, outputs={"xhat_python": ctrl.xhat.tolist()},
                      extra=ctrl.xhat)

    trace = run_lpv_loop(design, elf, outdir, target, steps=int(steps), seed=seed,
                         noise=noise, start=start, layout=Layout(s.nx, s.nu, s.ny, s.n_vertices),
                         step=step, input_matrix=lambda lam: s.B[0], faults=faults,
                         reply_timeout=reply_timeout, stall_timeout=stall_timeout,
                         on_connected=on_connected)
    x, xhat, log = trace.x[-1], trace.xhat[-1], trace.log
    # the state the last step leads to must satisfy the theorem too
    last = design.stages[min(int(steps) + 1, N) - 1]
    counts["xhat_in_D"] += int(not last.domain.contains(xhat))
    counts["error_in_St"] += int(not last.estimation_tube.contains(x - xhat))
    counts["x_in_X"] += int(not s.X.contains(x))
    arrays = [np.array(a, dtype=float) for a in (trace.x, trace.xhat, trace.u, trace.lam,
                                                 trace.u_python, trace.extra,
                                                 trace.instructions)]
    for a in arrays:
        a.setflags(write=False)
    X_a, XH_a, U_a, L_a, UP_a, XP_a, I_a = arrays
    dev_u = float(np.max(np.abs(U_a - UP_a)))
    dev_x = float(np.max(np.abs(XH_a[1:] - XP_a)))
    summary = {**common_summary(design, target, steps, seed, noise, trace),
               "theorem_violations": int(sum(counts.values())), "violations_by_check": counts,
               **link_and_timing_summary(target, trace, dev_u, dev_x, HIL_TRAJECTORY_TOL)}
    write_json(outdir / "summary.json", summary)
    log.write(event="end", samples=int(steps), theorem_violations=summary["theorem_violations"])
    log.close()
    files = {"log": log.path, "emulator_log": outdir / "emulator.log", "elf": elf,
             "summary": outdir / "summary.json"}
    result = ScheduledHILResult(summary, X_a, XH_a, U_a, tuple(trace.status),
                                np.array(trace.stage), L_a, UP_a, XP_a, I_a, files)
    if figures:
        files["figure"] = _figure(design, result, outdir / "hil-scheduled.png")
    return result


def _outline(P: Any) -> np.ndarray:
    """The vertices of a 2-D polytope in boundary order, closed."""
    V = np.asarray(P.vertices, dtype=float)
    c = V.mean(axis=0)
    V = V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]
    return np.vstack([V, V[:1]])


def _figure(design: Any, r: ScheduledHILResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = r.summary
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.4))
    if design.system.nx == 2:
        for P, name, style in ((design.stages[0].domain, "D_1", "-"),
                               (design.terminal_set, f"D_{design.n_stages}", "--")):
            o = _outline(P)
            ax0.plot(o[:, 0], o[:, 1], style, color="0.4", lw=1, label=name)
        ax0.plot(r.x[:, 0], r.x[:, 1], ".-", ms=3, lw=0.8, label="plant x")
        ax0.plot(r.xhat[:, 0], r.xhat[:, 1], ".-", ms=3, lw=0.8,
                 label="firmware estimate xhat")
        ax0.set_xlabel("x1")
        ax0.set_ylabel("x2")
    else:
        t = np.arange(r.x.shape[0])
        for i in range(r.x.shape[1]):
            ax0.plot(t, r.x[:, i], lw=1, label=f"x{i + 1}")
            ax0.plot(t, r.xhat[:, i], "--", lw=1, label=f"xhat{i + 1} (firmware)")
        ax0.set_xlabel("sample k")
    ax0.set_title(f"{s['family']} on {s['target']}: {s['theorem_violations']} theorem "
                  "violations")
    ax0.legend(fontsize=8)
    k = np.arange(r.u.shape[0])
    for j in range(r.u.shape[1]):
        ax1.step(k, r.u[:, j], where="post", lw=1.2, label=f"u{j + 1} firmware (float32)")
        ax1.plot(k, r.u_python[:, j], "o", ms=3, mfc="none", color="C1",
                 label=f"u{j + 1} ScheduledController (float64)")
    ax1.set_xlabel("sample k")
    ax1.set_title(f"max |u - u_python| = {s['max_deviation_u']:.1e}")
    ax1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
