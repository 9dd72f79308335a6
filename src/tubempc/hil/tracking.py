"""Hardware-in-the-loop run of a tracking design (issue 17): the firmware of the tracking
family in an emulated MCU against the design's own LPV plant, under reference jumps.

The plant is the polytopic model the design was certified for,

    x+ = A(lam) x + B(lam) u + w,   y = C(lam) x + v,   w in W, v in V, lam on the simplex,

with lam drawn at random (every fourth sample a vertex of the simplex), w and v random convex
combinations of the vertices of W and V, from x_0 = xhat_0 + e_0 with e_0 in X0_err. The
reference r_k goes to the firmware *inside the STEP frame* (CRC-covered,
:mod:`tubempc.hil.protocol`); by default it jumps through the middle of the design's reference
range, each of its vertices (usually unreachable: the loop must go to the closest admissible
steady state, docs/theory.md "Tracking") and the middle again. The theorem of the family
(docs/theory.md, "Tracking": recursive feasibility under reference jumps, Limon et al. 2008,
2010) is checked at every sample on what the firmware did: with stage i = min(k + 1, N), the
stage-i problem is feasible at the firmware's estimate xhat_k (for every reference alike: r
enters only the cost), the error x_k - xhat_k lies in St_i, x_k in X, u_k in U, the status is
ok and the firmware used stage i. Every failed check is a theorem violation. Beside it, the
Python reference :class:`~tubempc.tracking.TrackingController` takes the same step from the
firmware's estimate and stage with the same (y, lam, r) (the controller's own dynamics with y
given are not stable, so a free-running copy would drift from rounding alone); the deviation
of the firmware's u and next estimate from it is reported against HIL_TRAJECTORY_TOL.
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

__all__ = ["run_hil_tracking", "TrackingHILResult", "TRACKING_CHECKS", "default_reference"]

#: The checks of every sample (docs/theory.md, "Tracking"), by name.
TRACKING_CHECKS = ("feasible", "error_in_St", "x_in_X", "u_in_U", "status_ok", "stage")


@dataclass(frozen=True)
class TrackingHILResult:
    """What :func:`run_hil_tracking` measured: ``summary`` (as written to summary.json), the
    plant states ``x (T+1, n)``, the firmware's estimates ``xhat (T+1, n)`` (xhat_0 first),
    inputs ``u (T, m)``, references ``r (T, nr)``, statuses, stages, weights, the Python
    controller's ``u_python`` of each step, the firmware's instruction counts (QEMU; zeros on
    AVR), and the files written."""

    summary: dict
    x: np.ndarray
    xhat: np.ndarray
    u: np.ndarray
    r: np.ndarray
    status: tuple[str, ...]
    stage: np.ndarray
    lam: np.ndarray
    u_python: np.ndarray
    instructions: np.ndarray
    files: dict


def default_reference(design: Any, steps: int) -> np.ndarray:
    """The default reference signal (steps, nr): the middle of the reference range, each of
    its vertices, the middle again, in equal segments (the codegen harness's sequence,
    :func:`tubempc.codegen.report.default_scenario`)."""
    corners = np.asarray(design.reference_range.vertices, dtype=float)
    mid = corners.mean(axis=0)
    levels = np.vstack([mid, corners, mid])
    period = max(1, int(steps) // len(levels))
    return levels[np.minimum(np.arange(int(steps)) // period, len(levels) - 1)]


def _reference_signal(design: Any, reference: Any, steps: int) -> np.ndarray:
    from tubempc.tracking import as_reference_signal

    if reference is None:
        R = default_reference(design, steps)
    else:
        sig = as_reference_signal(reference, design.n_reference)
        R = np.array([sig(k) for k in range(int(steps))], dtype=float)
    R = R.astype(np.float32).astype(float)  # what the frame carries
    A, b = design.reference_range.normalised
    excess = float(np.max(R @ np.asarray(A).T - np.asarray(b)))
    if not np.all(np.isfinite(R)) or excess > 0:
        raise DimensionError(f"reference must stay finite and inside the design's reference "
                             f"range (it leaves it by {excess:.3g}); the firmware answers "
                             "bad_input there")
    return R


def run_hil_tracking(design: Any, target: str = "cortex-m4", out: str | Path = "hil-out", *,
                     steps: int = 100, seed: int = 0, xhat0: Any = None, reference: Any = None,
                     noise: float = 1.0, faults: Faults | None = None,
                     reply_timeout: float = 0.05, stall_timeout: float = 10.0,
                     figures: bool = True, on_connected: Any = None) -> TrackingHILResult:
    """Run a :class:`~tubempc.tracking.TrackingDesign` with its firmware in the loop.

    Parameters
    ----------
    design:
        The tracking design (``kind == "tracking-tube"``).
    target:
        ``"cortex-m4"`` (QEMU mps2-an386) or ``"avr"`` (ATmega328P in libsimavr; the design's
        firmware must fit its 32 KB flash).
    out:
        Output folder: ``hil-log.jsonl``, ``emulator.log``, ``summary.json``, ``firmware/``,
        ``hil-tracking.png``.
    steps:
        Samples.
    seed:
        Seed of the weights, disturbances, noise and initial error.
    xhat0:
        The initial estimate (default: the x-part of the mean of the stage-1 law's vertices);
        the stage-1 problem must be feasible there.
    reference:
        r_k: a callable k -> r, a constant (nr,) vector or an array (steps, nr) (held at its
        last row), inside the reference range; default :func:`default_reference`.
    noise:
        w and v are drawn from ``noise`` W and ``noise`` V (1: the certified sets).
    figures:
        Write ``hil-tracking.png``: the tracked output, the reference and the firmware's
        estimate over time, and u of the firmware and of the Python controller.
    faults, reply_timeout, stall_timeout, on_connected:
        As for :func:`tubempc.hil.run_hil`.

    Raises
    ------
    DimensionError
        Not a tracking design, bad ``steps``, a reference outside the range, or an infeasible
        ``xhat0``.
    CodegenError
        The toolchain is missing or the build failed (e.g. the firmware does not fit).
    EmulatorStalledError, EmulatorExitedError
        The emulator stopped answering or died; the log is kept.
    """
    from tubempc.tracking import TrackingController
    from tubempc.tracking.design import KIND_TRACKING

    check_run_arguments(design, KIND_TRACKING, "run_hil_tracking", target, steps, noise)
    s = design.system
    if xhat0 is None:
        V1 = np.vstack([np.asarray(r.vertices) for r in design.stages[0].law.solution.regions])
        xhat0 = V1[:, :s.nx].mean(axis=0)
    start = float32_start(xhat0, s.nx)
    if not design.feasible(start, 1):
        raise DimensionError(f"xhat0 = {start.tolist()}: the stage-1 problem is infeasible "
                             "there (not a feasible start)")
    R = _reference_signal(design, reference, int(steps))
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    elf = build_firmware(design, outdir / "firmware", target)
    N = design.n_stages
    counts = dict.fromkeys(TRACKING_CHECKS, 0)
    dev = {"u": 0.0, "xhat": 0.0}

    def step(link: Link, k: int, x: np.ndarray, xhat: np.ndarray, y: np.ndarray,
             lam: np.ndarray) -> Sample:
        i = min(k + 1, N)
        stage = design.stages[i - 1]
        r = R[k]
        rep = link.step(y, lam, r)
        u = np.array(rep.u, dtype=float)
        failed = [name for name, ok in (
            ("feasible", design.feasible(xhat, i)),
            ("error_in_St", stage.estimation_tube.contains(x - xhat)),
            ("x_in_X", s.X.contains(x)), ("u_in_U", s.U.contains(u)),
            ("status_ok", rep.status_name == "ok"), ("stage", rep.stage == i))
            if not ok]
        for name in failed:
            counts[name] += 1
        # the Python step from the firmware's estimate and stage (see the module doc)
        ctrl = TrackingController(design, xhat, int(min(max(rep.stage, 1), N)))
        y32 = y.astype(np.float32).astype(float)
        u_py = ctrl.step(y32, lam, r)
        scale = max(1.0, float(np.abs(np.concatenate([xhat, r])).max()))
        dev["u"] = max(dev["u"], float(np.abs(u - u_py).max()) / scale)
        dev["xhat"] = max(dev["xhat"],
                          float(np.abs(np.asarray(rep.xhat) - ctrl.xhat).max()) / scale)
        return Sample(rep, u, u_py, failed, inputs={"r": r.tolist()})

    trace = run_lpv_loop(design, elf, outdir, target, steps=int(steps), seed=seed,
                         noise=noise, start=start,
                         layout=Layout(s.nx, s.nu, s.ny, s.n_vertices, design.n_reference),
                         step=step, input_matrix=lambda lam: np.tensordot(lam, s.B, axes=1),
                         faults=faults, reply_timeout=reply_timeout,
                         stall_timeout=stall_timeout, on_connected=on_connected)
    x, xhat, log = trace.x[-1], trace.xhat[-1], trace.log
    # the state the last step leads to must satisfy the theorem too
    last_i = min(int(steps) + 1, N)
    counts["feasible"] += int(not design.feasible(xhat, last_i))
    counts["error_in_St"] += int(not design.stages[last_i - 1].estimation_tube.contains(x - xhat))
    counts["x_in_X"] += int(not s.X.contains(x))
    arrays = [np.array(a, dtype=float) for a in (trace.x, trace.xhat, trace.u, trace.lam,
                                                 trace.u_python, trace.instructions)]
    for a in arrays:
        a.setflags(write=False)
    X_a, XH_a, U_a, L_a, UP_a, I_a = arrays
    summary = {**common_summary(design, target, steps, seed, noise, trace),
               "reference_levels": np.unique(R, axis=0).tolist(),
               "theorem_violations": int(sum(counts.values())), "violations_by_check": counts,
               **link_and_timing_summary(target, trace, dev["u"], dev["xhat"],
                                         HIL_TRAJECTORY_TOL)}
    write_json(outdir / "summary.json", summary)
    log.write(event="end", samples=int(steps), theorem_violations=summary["theorem_violations"])
    log.close()
    files = {"log": log.path, "emulator_log": outdir / "emulator.log", "elf": elf,
             "summary": outdir / "summary.json"}
    result = TrackingHILResult(summary, X_a, XH_a, U_a, R.copy(), tuple(trace.status),
                               np.array(trace.stage), L_a, UP_a, I_a, files)
    if figures:
        files["figure"] = _figure(design, result, outdir / "hil-tracking.png")
    return result


def _figure(design: Any, r: TrackingHILResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = r.summary
    E = np.asarray(design.steady.tracked, dtype=float)
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    k = np.arange(r.u.shape[0])
    for j in range(E.shape[0]):
        ax0.step(k, r.r[:, j], where="post", color="0.5", ls="--", lw=1,
                 label=f"reference r{j + 1}")
        ax0.plot(np.arange(r.x.shape[0]), r.x @ E[j], lw=1.2, label=f"tracked output {j + 1}"
                 " (plant)")
        ax0.plot(np.arange(r.xhat.shape[0]), r.xhat @ E[j], ":", lw=1.2,
                 label=f"tracked output {j + 1} (firmware estimate)")
    ax0.set_title(f"{s['family']} on {s['target']}: {s['theorem_violations']} theorem "
                  "violations")
    ax0.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    for j in range(r.u.shape[1]):
        ax1.step(k, r.u[:, j], where="post", lw=1.2, label=f"u{j + 1} firmware (float32)")
        ax1.plot(k, r.u_python[:, j], "o", ms=3, mfc="none", color="C1",
                 label=f"u{j + 1} TrackingController (float64)")
    ax1.set_xlabel("sample k")
    ax1.set_title(f"max |u - u_python| / max(1, |(xhat, r)|) = {s['max_deviation_u']:.1e}")
    ax1.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
