"""Summary of a campaign folder: the table of Theorem 1 conditions, per family, histograms,
worst runs.

``summary.json`` holds at least ``runs``, ``steps`` (per run), ``violations`` (total violated
steps), ``violations_by_condition``, ``worst_margin`` (the smallest margin of any set condition
over every run and step, with the toolbox's one sign convention, stated in the file as
``margin_convention``: positive means every condition held everywhere with at least that slack,
negative that one was violated by that much), ``by_family`` (the same per scenario family) and
``steps_per_second`` (run-steps computed per wall-clock second, over the sessions that computed
chunks). ``summary.md`` is the same as tables; ``histograms.png`` the distribution of each run's
worst margin and cost; ``worst_trajectories.png`` the stored worst runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tubempc._json import dumps
from tubempc.sim.campaign import storage
from tubempc.sim.campaign.tracking import TRACKING_CONDITIONS
from tubempc.sim.campaign.vectorized import CONDITIONS, MARGIN_CONDITIONS
from tubempc.sim.result import MARGIN_CONVENTION

__all__ = ["summarise", "write_summary", "plot_histograms", "plot_worst"]


def _stats(a: np.ndarray) -> dict[str, float | None]:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"mean": None, "std": None, "min": None, "p50": None, "p95": None, "max": None}
    return {"mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()),
            "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max())}


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _conditions(cols: dict[str, np.ndarray]) -> tuple[str, ...]:
    """Theorem 1's conditions, plus the tracking theorem's when the runs table has them."""
    return CONDITIONS + tuple(c for c in TRACKING_CONDITIONS if f"viol_{c}" in cols)


def _tracking(cols: dict[str, np.ndarray], sel: Any = None) -> dict[str, Any] | None:
    """The reference-step measurements of a tracking campaign (None for any other): levels
    drawn, unreachable ones, segments checked for settling and how many had not settled, the
    worst settling depth (<= 0: x in Mx theta_s + Sb_N + St_N) and theta error, the worst
    relative value-decrease excess. Not conditions: docs/theory.md proves settling only in the
    limit (module tubempc.sim.campaign.tracking)."""
    if "settle_checked" not in cols:
        return None
    sel = np.ones(cols["run"].size, dtype=bool) if sel is None else sel

    def worst(key: str) -> float | None:
        a = np.asarray(cols[key][sel], dtype=float)
        a = a[np.isfinite(a)]
        return float(a.max()) if a.size else None

    return {"reference_segments": int(cols["reference_segments"][sel].sum()),
            "unreachable_segments": int(cols["unreachable_segments"][sel].sum()),
            "settle_checked": int(cols["settle_checked"][sel].sum()),
            "unsettled_segments": int(cols["unsettled_segments"][sel].sum()),
            "worst_settle_depth": worst("worst_settle_depth"),
            "worst_theta_error": worst("worst_theta_error"),
            "worst_value_excess": worst("worst_value_excess")}


def _by_family(cols: dict[str, np.ndarray], families: Any) -> dict[str, Any]:
    """Per family (in the configured order; a configured family without runs yet shows 0)."""
    names = list(families or [])
    if cols:
        names += [f for f in sorted(set(cols["family"].tolist())) if f not in names]
    fams: dict[str, Any] = {}
    for fam in names:
        sel = cols["family"] == fam if cols else np.zeros(0, dtype=bool)
        n = int(np.count_nonzero(sel))
        by_cond = {c: int(cols[f"viol_{c}"][sel].sum()) if n else 0
                   for c in _conditions(cols)}
        margins = {c: _finite_or_none(cols[f"margin_{c}"][sel].min()) if n else None
                   for c in MARGIN_CONDITIONS}
        finite = [v for v in margins.values() if v is not None]
        fams[fam] = {"runs": n, "violations": int(sum(by_cond.values())),
                     "violations_by_condition": by_cond,
                     "runs_with_violation": int(np.count_nonzero(
                         cols["first_violation"][sel] >= 0)) if n else 0,
                     "worst_margin": min(finite) if finite else None,
                     "worst_margin_by_condition": margins,
                     "true_cost_mean": _stats(cols["true_cost"][sel])["mean"] if n else None}
        if n and "settle_checked" in cols:
            fams[fam]["tracking"] = _tracking(cols, sel)
    return fams


def summarise(out: str | Path, steps: int | None = None) -> dict[str, Any]:
    """The summary of every chunk on disk in the campaign folder ``out``."""
    out = Path(out)
    meta = storage.read_manifest(out) or {}
    cols = storage.read_runs(out)
    runs = int(cols["run"].size) if cols else 0
    steps = steps if steps is not None else meta.get("config", {}).get("steps")
    by_cond = {c: int(cols[f"viol_{c}"].sum()) if cols else 0 for c in _conditions(cols)}
    worst_by = {c: _finite_or_none(cols[f"margin_{c}"].min()) if runs else None
                for c in MARGIN_CONDITIONS}
    finite = [v for v in worst_by.values() if v is not None]
    sessions = [s for s in meta.get("sessions", []) if s.get("chunks", 0) > 0]
    wall = sum(s["wall_seconds"] for s in sessions)
    comp = sum(s["compute_seconds"] for s in sessions)
    computed = sum(s["run_steps"] for s in sessions)
    summary: dict[str, Any] = {
        "runs": runs, "steps": steps,
        "run_steps": int(cols["n_steps"].sum()) if cols else 0,
        "violations": int(sum(by_cond.values())),
        "violations_by_condition": by_cond,
        "runs_with_violation": int(np.count_nonzero(cols["first_violation"] >= 0))
        if cols else 0,
        "margin_convention": MARGIN_CONVENTION,
        "worst_margin": min(finite) if finite else None,
        "worst_margin_by_condition": worst_by,
        "worst_admissible_margin": _finite_or_none(cols["admissible_margin"].min())
        if runs else None,
        "nominal_cost": _stats(cols["nominal_cost"]) if cols else _stats(np.zeros(0)),
        "true_cost": _stats(cols["true_cost"]) if cols else _stats(np.zeros(0)),
        "steps_per_second": computed / wall if wall > 0 else None,
        "steps_per_compute_second": computed / comp if comp > 0 else None,
        "wall_seconds": wall, "chunks": len(storage.done_chunks(out)),
        "design": meta.get("design", {}), "config": meta.get("config", {}),
    }
    summary["by_family"] = _by_family(cols, meta.get("config", {}).get("families"))
    tracking = _tracking(cols) if cols else None
    if tracking is not None:
        summary["tracking"] = tracking
    return summary


def _markdown(s: dict[str, Any]) -> str:
    def f(x: Any) -> str:
        return "-" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)

    lines = ["# Campaign summary", "",
             f"runs {s['runs']}, steps per run {s['steps']}, run-steps {s['run_steps']}, "
             f"throughput {f(s['steps_per_second'])} steps/s", "",
             f"Margins: {s['margin_convention']}.", "",
             "| condition | violated steps | worst margin |", "|---|---|---|"]
    for c in s["violations_by_condition"]:
        lines.append(f"| {c} | {s['violations_by_condition'][c]} | "
                     f"{f(s['worst_margin_by_condition'].get(c))} |")
    lines += ["", "## By scenario family", "",
              "| family | runs | violated steps | runs with a violation | worst margin | "
              + " | ".join(f"worst {c}" for c in MARGIN_CONDITIONS) + " | mean true cost |",
              "|---" * (6 + len(MARGIN_CONDITIONS)) + "|"]
    for fam, d in s["by_family"].items():
        lines.append(f"| {fam} | {d['runs']} | {d['violations']} | {d['runs_with_violation']} "
                     f"| {f(d['worst_margin'])} | "
                     + " | ".join(f(d["worst_margin_by_condition"][c])
                                  for c in MARGIN_CONDITIONS)
                     + f" | {f(d['true_cost_mean'])} |")
    if "tracking" in s:
        t = s["tracking"]
        lines += ["", "## Reference steps (tracking design)", "",
                  "Measured, not conditions: the theory proves that x reaches the tube "
                  "Mx theta_s + Sb_N + St_N of the closest admissible steady state only in the "
                  "limit; a segment is checked at its end when it was held long enough.", "",
                  "| family | levels | unreachable | segments checked | not settled | "
                  "worst depth (<= 0: inside) | worst theta error | worst value excess |",
                  "|---|---|---|---|---|---|---|---|"]
        for fam, d in list(s["by_family"].items()) + [("all", {"tracking": t})]:
            tt = d.get("tracking")
            if tt:
                lines.append(f"| {fam} | {tt['reference_segments']} | "
                             f"{tt['unreachable_segments']} | {tt['settle_checked']} | "
                             f"{tt['unsettled_segments']} | {f(tt['worst_settle_depth'])} | "
                             f"{f(tt['worst_theta_error'])} | {f(tt['worst_value_excess'])} |")
    lines += ["", "| cost | mean | std | min | p50 | p95 | max |", "|---|---|---|---|---|---|---|"]
    for key in ("nominal_cost", "true_cost"):
        st = s[key]
        lines.append(f"| {key} | " + " | ".join(f(st[k]) for k in
                                                 ("mean", "std", "min", "p50", "p95", "max"))
                     + " |")
    return "\n".join(lines) + "\n"


def plot_histograms(out: Path, path: Path) -> Path | None:
    """Histograms of each run's worst margin per set condition and of the true cost."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = storage.read_runs(out)
    if not cols:
        return None
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.2))
    for ax, c in zip(axes[:4], MARGIN_CONDITIONS, strict=True):
        a = cols[f"margin_{c}"]
        ax.hist(a[np.isfinite(a)], bins=50, color="tab:blue")
        ax.axvline(0.0, color="tab:red", lw=1)
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("worst margin b - a'z (> 0: holds, < 0: violated)", fontsize=8)
    tc = cols["true_cost"]
    axes[4].hist(tc[np.isfinite(tc)], bins=50, color="tab:green")
    axes[4].set_title("true cost sum x'Qx + u'Ru", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_worst(out: Path, path: Path, count: int = 5) -> Path | None:
    """The ``count`` worst stored runs: x and xhat in the (x1, x2) plane, and u over time;
    for a tracking campaign also the first tracked output E x with its reference r (dashed)
    and the steady state G theta the law aims at (dotted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = storage.read_runs(out)
    if not cols:
        return None
    from tubempc.sim.campaign.runner import worst_order

    order = worst_order(sum(cols[f"viol_{c}"] for c in _conditions(cols)),
                        cols["margin_estimation_error_in_tube"], cols["margin_x_in_X"])
    tracking = "settle_checked" in cols
    fig, axes = plt.subplots(1, 3 if tracking else 2, figsize=(16 if tracking else 11, 4))
    ax, axu = axes[0], axes[1]
    shown = 0
    tables: dict[int, dict[str, np.ndarray]] = {}
    for r in order:
        if shown >= count:
            break
        c = int(cols["chunk"][r])
        if c not in tables:
            p = storage.worst_path(out, c)
            tables[c] = storage.read_table(p) if p.exists() else {}
        t = tables[c]
        if not t:
            continue
        sel = t["run"] == cols["run"][r]
        if not np.any(sel):
            continue
        x1 = t.get("x_1", t["x_0"] * 0)[sel]
        lab = f"run {int(cols['run'][r])} ({cols['family'][r]})"
        line, = ax.plot(t["x_0"][sel], x1, "-", lw=1, label=lab)
        ax.plot(t["xhat_0"][sel], t.get("xhat_1", t["xhat_0"] * 0)[sel], ":",
                color=line.get_color(), lw=1)
        axu.step(t["k"][sel], t["u_0"][sel], where="post", color=line.get_color(), lw=1)
        if tracking and "yr_0" in t:
            _plot_reference(axes[2], t, sel, line.get_color())
        shown += 1
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.set_title("worst runs: x (solid), xhat (dotted)", fontsize=9)
    axu.set_xlabel("k")
    axu.set_ylabel("u1")
    if tracking:
        axes[2].set_xlabel("k")
        axes[2].set_ylabel("tracked output E x (solid), r (dashed), G theta (dotted)",
                            fontsize=8)
        axes[2].set_title("worst runs: reference steps", fontsize=9)
    if shown:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _plot_reference(ax: Any, t: dict[str, np.ndarray], sel: np.ndarray, color: Any) -> None:
    """E x, r and G theta of one stored tracking run (the first tracked output)."""
    k = t["k"][sel]
    ax.plot(k, t["yr_0"][sel], "-", color=color, lw=1)
    ax.step(k, t["r_0"][sel], where="post", ls="--", color=color, lw=0.8)
    ax.step(k, t["gtheta_0"][sel], where="post", ls=":", color=color, lw=1.2)


def write_summary(out: str | Path, config: Any = None, *, plots: bool = True) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.md`` and (``plots``) the figures; return the summary."""
    out = Path(out)
    s = summarise(out, None if config is None else config.steps)
    storage.atomic_write_bytes(out / "summary.json", (dumps(s) + "\n").encode())
    storage.atomic_write_bytes(out / "summary.md", _markdown(s).encode())
    if plots:
        plot_histograms(out, out / "histograms.png")
        plot_worst(out, out / "worst_trajectories.png")
    return s
