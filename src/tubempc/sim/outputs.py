"""What a closed-loop run leaves on disk: a strict-JSON summary, the trajectory as CSV, a figure.

``tubempc simulate`` writes these three files; scripts can use the functions directly:

- :func:`run_summary` - the steps actually run, each step's status, why the loop stopped, the
  violated conditions, the worst margin of each (positive = holds, stated in the file as
  ``margin_convention``) and the costs (``null`` where a cost is undefined, never ``NaN``);
- :func:`write_trajectory_csv` - one row per time step ``k = 0..T`` with ``x1..xn``,
  ``xhat1..``, ``xbar1..``, ``ubar1..``, ``u1..``, ``y1..``, ``lam1..``, ``w1..``, ``v1..``,
  the stage, the status and the per-step margins (the last row, the final state, has only
  ``x`` and ``xhat``); for a tracking run (``loop=``, a
  :class:`tubempc.tracking.ReferenceLoop`) also the reference ``r1..`` and the artificial
  steady state ``theta1..`` of every step;
- :func:`tracking_notes` - for a tracking run, each reference level with the closest
  admissible steady state the loop converges to and the offset reached at the level's end;
- :func:`plot_run` - the state plane with the tubes (Fig. 4.4's style) and the inputs over time
  (Fig. 4.5's style) in one figure.
"""

from __future__ import annotations

import csv
import io
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._files import atomic_write_bytes
from tubempc.sim.result import MARGIN_CONVENTION, SimulationResult

__all__ = ["run_summary", "write_trajectory_csv", "plot_run", "run_figure", "family_notes",
           "tracking_notes", "SUMMARY_FORMAT"]

SUMMARY_FORMAT = "tubempc-simulation"

_MARGINS = (("x_in_X", "x_margin"), ("u_in_U", "u_margin"),
            ("estimation_error_in_tube", "estimation_margin"),
            ("control_error_in_tube", "control_margin"))


def _worst(a: np.ndarray | None) -> float | None:
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    a = a[~np.isnan(a)]
    return float(a.min()) if a.size else None


def run_summary(result: SimulationResult, Q: Any = None, R: Any = None,
                **context: Any) -> dict[str, Any]:
    """The JSON-able summary of ``result`` (``context``: scenario, seed, design path ...).

    ``steps`` is the number of steps actually run, ``steps_requested`` the number asked for;
    ``stopped_early`` and ``stop_reason`` tell why they differ; ``status`` lists each step's
    controller status.
    """
    status = [str(s) for s in result.status.tolist()]
    viol = result.violations()
    summary: dict[str, Any] = {
        "format": SUMMARY_FORMAT, "version": 1, **context,
        "steps": result.n_steps, "steps_requested": int(result.steps),
        "stopped_early": result.n_steps < int(result.steps) or result.stop_reason is not None,
        "stop_reason": result.stop_reason,
        "status_counts": dict(Counter(status)), "status": status,
        "stage": [int(s) for s in result.stage.tolist()],
        "all_hold": bool(result.all_hold),
        "violations": viol,
        "margin_convention": MARGIN_CONVENTION,
        "worst_margin": {name: _worst(getattr(result, attr)) for name, attr in _MARGINS
                         if name in viol},
        "initial_error_in_tube": result.initial_error_in_tube,
        "scenario_admissible": None if result.admissible is None
        else bool(np.all(result.admissible)),
    }
    if Q is not None and R is not None:
        nominal = result.nominal_cost(Q, R)
        summary["nominal_cost"] = nominal if np.isfinite(nominal) else None
        if not np.isfinite(nominal):
            summary["nominal_cost_note"] = ("undefined: a step had no nominal pair (its status "
                                            "was not ok)")
        summary["true_cost"] = result.true_cost(Q, R)
    return summary


#: What the per-step conditions of the scheduled family measure (docs/theory.md, "Scheduled
#: tubes"): its controller records xbar = 0, ubar = u, so the control-tube check is xhat in D_i.
SCHEDULED_CONDITIONS = {
    "x_in_X": "x_k in X",
    "u_in_U": "u_k in U",
    "estimation_error_in_tube": "x_k - xhat_k in St_i",
    "control_error_in_tube": "xhat_k in D_i (the stage's set; the family has no nominal "
                             "trajectory, xbar = 0)",
    "feasible": "every vertex point p_j = A_j xhat + L_j nu in the stage law's domain",
    "stage_monotone": "i_k = min(k + 1, N)",
}


def family_notes(design: Any, result: SimulationResult, xhat0: Any) -> dict[str, Any]:
    """Keys a run summary adds for the design's family: for the scheduled family the start
    condition ``start_margin`` (depth of xhat0 in D_1, positive = a feasible start), what each
    condition measures, and no nominal cost (it has no nominal trajectory); nothing for the
    tube family."""
    if getattr(design, "kind", None) != "scheduled-tube":
        return {}
    return {"family": "scheduled", "start_margin": float(design.start_margin(xhat0)),
            "conditions": dict(SCHEDULED_CONDITIONS), "nominal_cost": None,
            "nominal_cost_note": "undefined: the scheduled family has no nominal trajectory "
                                 "(the trajectory's xbar is 0 and ubar is u)"}


def _finite(values: Any) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, float).ravel()]


def tracking_notes(design: Any, result: SimulationResult, loop: Any, levels: np.ndarray,
                   period: int) -> dict[str, Any]:
    """Keys a tracking run's summary adds (docs/theory.md, "Tracking"): each reference level
    r, its steps, the closest admissible tracked output G theta_s(r) (the loop converges there;
    ``reachable`` when it equals r up to ``offset_to_reference``), and at the level's last
    step the tracked output E x and its distance to G theta_s(r) (inf-norm)."""
    E, G = np.asarray(design.steady.tracked), np.asarray(design.steady.G)
    T = result.n_steps
    out = []
    for i, r in enumerate(np.asarray(levels, dtype=float)):
        start, stop = i * period, (i + 1) * period if i + 1 < len(levels) else T
        stop = min(stop, T)
        target = G @ design.closest_admissible(r)
        entry: dict[str, Any] = {
            "level": i + 1, "reference": r.tolist(), "steps": [start, stop] if start < stop
            else None, "closest_admissible_output": target.tolist(),
            "offset_to_reference": float(np.max(np.abs(target - r)))}
        if start < stop:
            y_end = E @ result.x[stop]
            entry["tracked_output_at_end"] = _finite(y_end)
            entry["distance_to_closest_at_end"] = float(np.max(np.abs(y_end - target))) \
                if np.all(np.isfinite(y_end)) else None
        out.append(entry)
    return {"family": "tracking", "reference_period": int(period), "reference_levels": out,
            "reference": [_finite(r) for r in loop.references],
            "theta": [_finite(t) for t in loop.thetas]}


def _cell(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else repr(float(v))
    return str(v)


def write_trajectory_csv(result: SimulationResult, path: str | Path, *,
                         loop: Any = None) -> Path:
    """Write the run step by step as CSV (header row; empty cells where a value is undefined);
    with ``loop`` (a tracking run's ReferenceLoop) also the columns ``r*`` and ``theta*``."""
    path = Path(path)
    T = result.n_steps
    blocks: list[tuple[str, np.ndarray, bool]] = [
        ("x", result.x, True), ("xhat", result.xhat, True), ("xbar", result.xbar, False),
        ("ubar", result.ubar, False), ("u", result.u, False), ("y", result.y, False),
        ("lam", result.lam, False), ("w", result.w, False), ("v", result.v, False)]
    if loop is not None:
        blocks += [("r", np.asarray(loop.references, dtype=float).reshape(T, -1), False),
                   ("theta", np.asarray(loop.thetas, dtype=float).reshape(T, -1), False)]
    header = ["k"]
    for name, arr, _ in blocks:
        header += [f"{name}{j + 1}" for j in range(arr.shape[1])]
    header += ["stage", "status"] + [f"margin_{name}" for name, attr in _MARGINS
                                     if getattr(result, attr) is not None]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for k in range(T + 1):
        row: list[str] = [str(k)]
        for _, arr, per_state in blocks:
            if k < arr.shape[0] and (per_state or k < T):
                row += [_cell(v) for v in arr[k]]
            else:
                row += [""] * arr.shape[1]
        row += [str(int(result.stage[k])), str(result.status[k])] if k < T else ["", ""]
        for _, attr in _MARGINS:
            m = getattr(result, attr)
            if m is not None:
                row.append(_cell(m[k]) if k < m.shape[0] else "")
        w.writerow(row)
    atomic_write_bytes(path, buf.getvalue().encode())
    return path


def plot_run(result: SimulationResult, path: str | Path, *, title: str = "",
             loop: Any = None) -> Path:
    """Write :func:`run_figure` to ``path``; the format follows its suffix (``.png``,
    ``.svg``, ``.pdf``)."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fig = run_figure(result, title=title, loop=loop)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def run_figure(result: SimulationResult, *, title: str = "", loop: Any = None) -> Any:
    """The state plane (with the tubes; legend below, off the data) and the inputs of the
    run over time, as one matplotlib Figure; a tracking run (``loop``) shows the tracked
    outputs against the reference and the artificial steady state over time instead."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if loop is not None:
        return _tracking_run_figure(result, loop, title)
    if getattr(result.tubes, "kind", None) == "scheduled-tube" and result.x.shape[1] >= 2:
        return _scheduled_run_figure(result, title)
    nu = result.u.shape[1]
    fig = plt.figure(figsize=(11, 4.2))
    grid = fig.add_gridspec(nu, 2, width_ratios=(1.1, 1))
    ax = fig.add_subplot(grid[:, 0])
    result.plot(ax, tubes=result.x.shape[1] > 1, legend=False)
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, -0.14), ncol=3,
              fontsize=8, frameon=False)
    ax.set_title(title or "closed loop", fontsize=10)
    axes_u = [fig.add_subplot(grid[c, 1]) for c in range(nu)]
    if result.n_steps:
        result.plot_inputs(axes_u, legend=False)
        h, lab = axes_u[0].get_legend_handles_labels()
        axes_u[-1].legend(h, lab, loc="upper left", bbox_to_anchor=(0.0, -0.22), ncol=3,
                          fontsize=8, frameon=False)
    if result.stop_reason:
        fig.text(0.5, 0.01, f"stopped: {result.stop_reason}", ha="center", fontsize=8,
                 color="tab:red")
    fig.tight_layout()
    return fig


def _scheduled_run_figure(result: SimulationResult, title: str) -> Any:
    """run_figure of a scheduled design: the stage sets D_i outlined (D_1 darkest), St_i
    around every xhat_k (cyan), x (yellow) and xhat (red), in the plane (x1, x2) (sets of more
    states drawn as their projections); the applied input over time. This family has no
    nominal trajectory, so no xbar / ubar is drawn."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon
    from scipy.spatial import ConvexHull

    from tubempc.sim._sets import vertices_of
    from tubempc.sim.plotting import COLORS

    nx = result.x.shape[1]

    def ordered(V: np.ndarray) -> np.ndarray:
        # the projection on (x1, x2) of a polytope is the hull of its projected vertices
        P = V[:, :2]
        return P[ConvexHull(P).vertices] if nx > 2 else P[np.argsort(np.arctan2(
            P[:, 1] - P[:, 1].mean(), P[:, 0] - P[:, 0].mean()))]

    design = result.tubes
    N = len(design.stages)
    fig = plt.figure(figsize=(11, 4.2))
    grid = fig.add_gridspec(result.u.shape[1], 2, width_ratios=(1.1, 1))
    ax = fig.add_subplot(grid[:, 0])
    for i, st in enumerate(design.stages, start=1):
        V = ordered(vertices_of(st.domain, f"stages[{i - 1}].domain", nx))
        shade = 0.25 + 0.6 * (i - 1) / max(N - 1, 1)
        ax.add_patch(Polygon(V, closed=True, fill=False, lw=1.0 if i in (1, N) else 0.5,
                             edgecolor=str(shade), zorder=1,
                             label="D_1 (darkest) .. D_N" if i == 1 else None))
    tubes: dict[int, np.ndarray] = {}
    for k in range(result.n_steps):
        i = int(result.stage[k])
        if not 1 <= i <= N:
            continue
        if i not in tubes:
            tubes[i] = ordered(vertices_of(design.stages[i - 1].estimation_tube,
                                           f"stages[{i - 1}].estimation_tube", nx))
        ax.add_patch(Polygon(tubes[i] + result.xhat[k, :2], closed=True, alpha=0.3, lw=0.5,
                             facecolor=COLORS["estimation_tube"],
                             edgecolor=COLORS["estimation_tube"], zorder=2,
                             label="St_i around xhat" if k == 0 else None))
    ax.plot(result.x[:, 0], result.x[:, 1], ".-", color=COLORS["x"], lw=1.2, ms=4, zorder=3,
            label="x (plant)")
    ax.plot(result.xhat[:, 0], result.xhat[:, 1], ".-", color=COLORS["xhat"], lw=1.0, ms=3,
            zorder=4, label="xhat (observer)")
    ax.autoscale_view()
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.14), ncol=2, fontsize=8,
              frameon=False)
    ax.set_title((title or "closed loop (scheduled design)")
                 + (f" (sets projected on x1, x2 of {nx} states)" if nx > 2 else ""),
                 fontsize=10)
    lo, hi = design.system.U.bounding_box()
    for c in range(result.u.shape[1]):
        axu = fig.add_subplot(grid[c, 1])
        k = np.arange(result.n_steps)
        if result.n_steps:
            axu.step(k, result.u[:, c], where="post", color=COLORS["u"], label="u (applied)")
        for bound in (lo[c], hi[c]):
            axu.axhline(bound, color="0.4", lw=0.8, ls="--")
        axu.set_ylabel(f"u{c + 1}")
        axu.set_xlabel("k")
        if c == result.u.shape[1] - 1:  # legend below the last input axes, off the data
            axu.plot([], [], color="0.4", lw=0.8, ls="--", label="bounds of U")
            axu.legend(loc="upper left", bbox_to_anchor=(0.0, -0.22), ncol=2, fontsize=8,
                       frameon=False)
    if result.stop_reason:
        fig.text(0.5, 0.01, f"stopped: {result.stop_reason}", ha="center", fontsize=8,
                 color="tab:red")
    fig.tight_layout()
    return fig


def _tracking_run_figure(result: SimulationResult, loop: Any, title: str) -> Any:
    """Tracked outputs E x_k, references r_k and G theta_k over time, then the inputs."""
    import matplotlib.pyplot as plt

    design = loop.controller.design
    E, G = np.asarray(design.steady.tracked), np.asarray(design.steady.G)
    T = result.n_steps
    refs = np.asarray(loop.references, dtype=float).reshape(T, -1)
    thetas = np.asarray(loop.thetas, dtype=float).reshape(T, -1)
    nr, nu = refs.shape[1], result.u.shape[1]
    fig, axes = plt.subplots(nr + nu, 1, figsize=(9, 2.4 * (nr + nu)), sharex=True,
                             squeeze=False)
    k = np.arange(T)
    lo, hi = design.reference_range.bounding_box()
    for c in range(nr):
        ax = axes[c, 0]
        ax.step(k, refs[:, c], where="post", color="0.45", ls="--", label=f"reference r{c + 1}")
        ax.plot(k, thetas @ G[c], color="C1", label=r"$G\theta$ (artificial steady state)")
        ax.plot(np.arange(T + 1), result.x[:T + 1] @ E[c], color="C0",
                label=f"tracked output {c + 1} (E x)")
        ax.axhline(hi[c], color="k", lw=0.6, ls=":")
        ax.axhline(lo[c], color="k", lw=0.6, ls=":")
        ax.set_ylabel(f"output {c + 1}")
        ax.legend(fontsize=7, loc="best")
    for c in range(nu):
        ax = axes[nr + c, 0]
        ax.step(k, result.u[:T, c], where="post", color="C3", label=f"u{c + 1}")
        ulo, uhi = design.system.U.bounding_box()
        ax.axhline(uhi[c], color="k", lw=0.8)
        ax.axhline(ulo[c], color="k", lw=0.8)
        ax.set_ylabel(f"u{c + 1}")
    axes[-1, 0].set_xlabel("k")
    axes[0, 0].set_title((title + ": " if title else "") + "tracking (dotted: reference range; "
                         "solid in u: U)", fontsize=10)
    if result.stop_reason:
        fig.text(0.5, 0.01, f"stopped: {result.stop_reason}", ha="center", fontsize=8,
                 color="tab:red")
    fig.tight_layout()
    return fig
