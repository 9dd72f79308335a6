"""Figures shared by the case studies, drawn in the report's colours and conventions.

Every ``*_figure`` function draws into a new figure (its ``draw_*`` twin returns that figure),
saves it and closes it; none calls ``plt.show``. Colours follow the report's captions:
estimation-error tube cyan, control-error tube green; trajectories of the true state yellow,
the observer red, the nominal system blue; target sets Xf blue, Xf + Sb red, Xf + Sb + St
yellow; the state constraint's infeasible region magenta, the input constraint's yellow.

Conventions kept for papers: legends of the set figures (Figs. 4.1, 4.3, 4.4, 4.6, 4.7) sit
outside the axes, so they cover no data; the regions of an explicit law are drawn with their
edge in their face colour, so neighbours meet without anti-aliasing seams (Fig. 4.6); the
window of a closed-loop figure holds every set drawn, the terminal sets included (Fig. 4.4).
The file format is PNG unless :func:`figure_format` selects PDF or SVG (``tubempc reproduce
--format``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from tubempc.errors import DimensionError  # noqa: E402
from tubempc.sets import Polytope  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.control import Design
    from tubempc.scheduled import ScheduledDesign
    from tubempc.sim.result import SimulationResult

__all__ = ["nested_sets_figure", "gain_norm_figure", "trajectory_figure", "input_figure",
           "domain_figure", "time_series_figure", "scheduled_trajectory_figure",
           "draw_nested_sets", "draw_trajectory", "draw_domains", "draw_scheduled_trajectory",
           "trajectory_window", "figure_format", "FIGURE_FORMATS", "Window"]

#: A plot window ((x_min, x_max), (y_min, y_max)).
Window = tuple[tuple[float, float], tuple[float, float]]

_DPI = 130
#: Target sets Xf, Xf + Sb, Xf + Sb + St: the report's blue, red and yellow, lightened.
_TARGET_COLOURS = ("#7f8cff", "#ff8080", "#ffff80")
#: File formats a figure can be written in (raster for screens, vector for papers).
FIGURE_FORMATS = ("png", "pdf", "svg")
_FORMAT: ContextVar[str] = ContextVar("tubempc_figure_format", default="png")
#: Margin around the drawn sets, as a fraction of their extent per axis (drawing only).
_WINDOW_MARGIN = 0.06
#: A state-constraint face this close to the window (fraction of its extent) is brought into
#: it, so the infeasible region shows (drawing only).
_CONSTRAINT_REACH = 0.25
#: Edge width (points) of a region drawn in its own colour: wide enough to cover the
#: anti-aliased seam between neighbours (about 1.4 px at _DPI), thin next to any region.
_SEAMLESS_EDGE = 0.8
#: Extent given to a window axis along which every point is the same (drawing only).
_MIN_EXTENT = 1e-9


@contextmanager
def figure_format(fmt: str) -> Iterator[None]:
    """Write the figures saved inside this block as ``fmt`` (one of :data:`FIGURE_FORMATS`).

    The ``.png`` in the paths the case studies pass is replaced by ``.pdf`` or ``.svg``, and
    the path returned names the file written.

    Raises
    ------
    DimensionError
        If ``fmt`` is not a known format.
    """
    if fmt not in FIGURE_FORMATS:
        raise DimensionError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}; "
                             f"got {fmt!r}")
    token = _FORMAT.set(fmt)
    try:
        yield
    finally:
        _FORMAT.reset(token)


def _save(fig: Figure, path: Path) -> Path:
    fmt = _FORMAT.get()
    path = path.with_suffix(f".{fmt}")
    path.parent.mkdir(parents=True, exist_ok=True)
    # no creation date and fixed SVG ids in vector files: the same figure, the same bytes
    metadata = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(fmt)
    with matplotlib.rc_context({"svg.hashsalt": "tubempc"}):
        fig.savefig(path, dpi=_DPI, format=fmt, metadata=metadata, bbox_inches="tight")
    plt.close(fig)
    return path


def _legend_outside(ax: Axes, handles: Sequence[Artist], *, below: bool = False,
                    ncol: int = 1, fontsize: float = 8) -> None:
    """A legend next to the axes (right of them, or below the x label) so it covers no data."""
    if below:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=ncol,
                  fontsize=fontsize, frameon=False)
    else:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                  borderaxespad=0.0, fontsize=fontsize, frameon=False)


def _points(P: Polytope) -> NDArray[np.float64]:
    return np.asarray(P.vertices, dtype=float)


def _window_of(points: Sequence[NDArray[np.float64]], margin: float = _WINDOW_MARGIN) -> Window:
    """The bounding box of ``points`` (2-D rows), widened by ``margin`` of its extent."""
    P = np.vstack([p for p in points if p.size])
    lo, hi = P.min(axis=0), P.max(axis=0)
    pad = margin * np.maximum(hi - lo, _MIN_EXTENT)
    return ((float(lo[0] - pad[0]), float(hi[0] + pad[0])),
            (float(lo[1] - pad[1]), float(hi[1] + pad[1])))


def _union(a: Window, b: Window) -> Window:
    return ((min(a[0][0], b[0][0]), max(a[0][1], b[0][1])),
            (min(a[1][0], b[1][0]), max(a[1][1], b[1][1])))


def _reach_constraint(window: Window, lb: NDArray[np.float64], ub: NDArray[np.float64]
                      ) -> Window:
    """Widen ``window`` to a face of the box [lb, ub] that lies just outside it (within
    _CONSTRAINT_REACH of the window's extent), plus a band beyond, so the infeasible region
    beside the data shows; faces further away are left out (they would shrink the data)."""
    out = []
    for axis, (w0, w1) in enumerate(window):
        span = w1 - w0
        band = _WINDOW_MARGIN * span
        if w1 <= ub[axis] <= w1 + _CONSTRAINT_REACH * span:
            w1 = float(ub[axis]) + band
        if w0 - _CONSTRAINT_REACH * span <= lb[axis] <= w0:
            w0 = float(lb[axis]) - band
        out.append((w0, w1))
    return (out[0], out[1])


def _style(ax: Axes, title: str, axis_labels: tuple[str, str]) -> None:
    ax.set_xlabel(axis_labels[0])
    ax.set_ylabel(axis_labels[1])
    ax.set_title(title, fontsize=10)
    ax.grid(True, linewidth=0.3)


def draw_nested_sets(sets: Sequence[Polytope], *, title: str, symbol: str,
                     axis_labels: tuple[str, str] = ("$x_1$", "$x_2$")) -> Figure:
    """Stage sets S_1..S_N, each outlined in its own colour (Figs. 4.1, 4.3); the legend is
    right of the axes.

    Sets are drawn from the largest to the smallest so none hides another; a set too small to
    see at the figure's scale (e.g. a control-error tube of about {0}) is marked and named.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    colours = plt.get_cmap("tab10")(np.arange(len(sets)) % 10)
    volumes = [s.volume for s in sets]
    for i in sorted(range(len(sets)), key=lambda i: -volumes[i]):
        sets[i].plot(ax=ax, facecolor=colours[i], edgecolor=colours[i], linewidth=1.6,
                     alpha=0.18)
        sets[i].plot(ax=ax, facecolor="none", edgecolor=colours[i], linewidth=1.6)
    handles = [Patch(facecolor=colours[i], alpha=0.5, edgecolor=colours[i],
                     label=f"${symbol}_{{{i + 1}}}$") for i in range(len(sets))]
    biggest = max(volumes)
    for i, vol in enumerate(volumes):
        if vol < 1e-3 * biggest:
            centre = sets[i].interior_point()
            ax.plot(*centre, "o", color=colours[i], markersize=5)
            ax.annotate(f"${symbol}_{{{i + 1}}}$ (too small to see)", centre,
                        xytext=(10, -18), textcoords="offset points", fontsize=8,
                        color=colours[i], arrowprops=dict(arrowstyle="-", color=colours[i]))
    _legend_outside(ax, handles)
    _style(ax, title, axis_labels)
    ax.autoscale_view()
    fig.tight_layout()
    return fig


def nested_sets_figure(sets: Sequence[Polytope], path: Path, *, title: str, symbol: str,
                       axis_labels: tuple[str, str] = ("$x_1$", "$x_2$")) -> Path:
    """:func:`draw_nested_sets`, saved to ``path`` (Figs. 4.1, 4.3)."""
    return _save(draw_nested_sets(sets, title=title, symbol=symbol, axis_labels=axis_labels),
                 path)


def gain_norm_figure(norms: Sequence[float], path: Path, *, title: str) -> Path:
    """||L_i||_2 against the stage i (Fig. 4.2)."""
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    stages = np.arange(1, len(norms) + 1)
    ax.plot(stages, norms, "o-", color="tab:blue")
    ax.set_xticks(stages)
    _style(ax, title, ("stage $i$", r"$\|L_i\|_2$"))
    fig.tight_layout()
    return _save(fig, path)


def _shade_outside_box(ax: Axes, lb: NDArray[np.float64], ub: NDArray[np.float64],
                       window: Window, colour: str, label: str) -> Patch:
    """Shade the part of the plot window outside the box {lb <= x <= ub} (a state constraint)."""
    (x0, x1), (y0, y1) = window
    kw = dict(color=colour, alpha=0.35, linewidth=0)
    if ub[0] < x1:
        ax.fill_between([max(ub[0], x0), x1], y0, y1, **kw)
    if lb[0] > x0:
        ax.fill_between([x0, min(lb[0], x1)], y0, y1, **kw)
    if ub[1] < y1:
        ax.fill_between([x0, x1], max(ub[1], y0), y1, **kw)
    if lb[1] > y0:
        ax.fill_between([x0, x1], y0, min(lb[1], y1), **kw)
    return Patch(color=colour, alpha=0.35, label=label)


def _drawn_tubes(result: SimulationResult, design: Design
                 ) -> list[tuple[Polytope, Polytope]]:
    """(xbar_k + Sb_i, xhat_k + St_i) for every step k with a nominal state (as drawn)."""
    xhat, xbar = np.asarray(result.xhat), np.asarray(result.xbar)
    stages = np.asarray(result.stage)
    tubes = []
    for k in range(len(stages)):
        if not np.all(np.isfinite(xbar[k])):
            continue
        st = design.stages[int(stages[k]) - 1]
        tubes.append((st.control_tube + xbar[k], st.estimation_tube + xhat[k]))
    return tubes


def _target_sets(design: Design) -> tuple[Polytope, Polytope, Polytope]:
    """Xf, Xf + Sb_N, Xf + Sb_N + St_N (the report's blue, red and yellow target sets)."""
    last = design.stages[-1]
    target = design.terminal_set
    target_sb = target + last.control_tube
    return target, target_sb, target_sb + last.estimation_tube


def trajectory_window(result: SimulationResult, design: Design,
                      window: Window | None = None) -> Window:
    """The window of :func:`draw_trajectory`: every trajectory point and every set drawn (the
    tubes around xbar_k and xhat_k, the three target sets) plus a margin of _WINDOW_MARGIN,
    widened to a state-constraint face within _CONSTRAINT_REACH of it (so the infeasible
    region shows) and to ``window`` if given (a least window: it never cuts a set)."""
    ok = np.all(np.isfinite(np.asarray(result.xbar)), axis=1)
    pts = [np.asarray(result.x, dtype=float), np.asarray(result.xhat, dtype=float),
           np.asarray(result.xbar, dtype=float)[ok]]
    pts += [_points(P) for P in _target_sets(design)]
    pts += [_points(P) for pair in _drawn_tubes(result, design) for P in pair]
    lb, ub = design.system.X.bounding_box()
    computed = _reach_constraint(_window_of(pts), lb, ub)
    return computed if window is None else _union(computed, window)


def draw_trajectory(result: SimulationResult, design: Design, *, title: str,
                    axis_labels: tuple[str, str] = ("$x_1$", "$x_2$"),
                    window: Window | None = None) -> Figure:
    """Closed loop in the state plane with tubes and target sets (Figs. 4.4, 4.7); the window
    is :func:`trajectory_window`, the legend below the axes."""
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    x, xhat, xbar = np.asarray(result.x), np.asarray(result.xhat), np.asarray(result.xbar)
    target, target_sb, target_all = _target_sets(design)
    # Opaque fills: transparent ones would mix into other colours where they overlap.
    target_all.plot(ax=ax, facecolor=_TARGET_COLOURS[2], edgecolor="goldenrod", linewidth=0.8,
                    alpha=1.0)
    target_sb.plot(ax=ax, facecolor=_TARGET_COLOURS[1], edgecolor="darkred", linewidth=0.8,
                   alpha=1.0)
    target.plot(ax=ax, facecolor=_TARGET_COLOURS[0], edgecolor="navy", linewidth=0.8, alpha=1.0)
    for control_tube, estimation_tube in _drawn_tubes(result, design):
        control_tube.plot(ax=ax, facecolor="none", edgecolor="green", linewidth=0.9, alpha=1.0)
        estimation_tube.plot(ax=ax, facecolor="c", edgecolor="darkcyan", linewidth=0.9,
                             alpha=0.5)
    ax.plot(x[:, 0], x[:, 1], "-o", color="gold", markeredgecolor="k", markersize=3,
            linewidth=1.4, label="uncertain system $x$")
    ax.plot(xhat[:, 0], xhat[:, 1], "-s", color="red", markersize=2.5, linewidth=1.1,
            label=r"observer $\hat{x}$")
    ok = np.all(np.isfinite(xbar), axis=1)
    ax.plot(xbar[ok, 0], xbar[ok, 1], "-^", color="blue", markersize=2.5, linewidth=1.1,
            label=r"nominal $\bar{x}$")
    window = trajectory_window(result, design, window)
    lb, ub = design.system.X.bounding_box()
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        _shade_outside_box(ax, lb, ub, window, "magenta", "infeasible region (x outside X)"),
        Patch(facecolor="c", alpha=0.5, edgecolor="darkcyan",
              label=r"$\hat{x}_k \oplus \tilde{S}_{i}$"),
        Patch(facecolor="none", edgecolor="green", label=r"$\bar{x}_k \oplus \bar{S}_{i}$"),
        Patch(facecolor=_TARGET_COLOURS[0], label=r"$\bar{X}_f$"),
        Patch(facecolor=_TARGET_COLOURS[1], label=r"$\bar{X}_f \oplus \bar{S}_N$"),
        Patch(facecolor=_TARGET_COLOURS[2],
              label=r"$\bar{X}_f \oplus \bar{S}_N \oplus \tilde{S}_N$"),
    ]
    ax.set_xlim(*window[0])
    ax.set_ylim(*window[1])
    _legend_outside(ax, handles, below=True, ncol=3, fontsize=7)
    _style(ax, title, axis_labels)
    fig.tight_layout()
    return fig


def trajectory_figure(result: SimulationResult, design: Design, path: Path, *, title: str,
                      axis_labels: tuple[str, str] = ("$x_1$", "$x_2$"),
                      window: Window | None = None) -> Path:
    """:func:`draw_trajectory`, saved to ``path`` (Figs. 4.4, 4.7)."""
    return _save(draw_trajectory(result, design, title=title, axis_labels=axis_labels,
                                 window=window), path)


def input_figure(result: SimulationResult, design: Design, path: Path, *, title: str,
                 ylabel: str, time_unit: str = "sampling time k", dt: float = 1.0) -> Path:
    """Applied and nominal inputs over time, the input constraint's infeasible region shaded
    (Fig. 4.5); the legend right of the axes."""
    fig, ax = plt.subplots(figsize=(7.4, 3.8))
    u, ubar = np.asarray(result.u)[:, 0], np.asarray(result.ubar)[:, 0]
    t = np.arange(len(u)) * dt
    lb, ub = design.system.U.bounding_box()
    span = max(float(ub[0] - lb[0]), 1e-9)
    top, bottom = ub[0] + 0.3 * span, lb[0] - 0.3 * span
    ax.fill_between([t[0], t[-1]], ub[0], top, color="yellow", alpha=0.5, linewidth=0)
    ax.fill_between([t[0], t[-1]], bottom, lb[0], color="yellow", alpha=0.5, linewidth=0,
                    label="infeasible region\n(u outside U)")
    ax.step(t, ubar, where="post", color="blue", label=r"nominal $\bar{u}$")
    ax.step(t, u, where="post", color="red", label="uncertain system $u$")
    ax.set_ylim(bottom, top)
    ax.set_xlim(t[0], t[-1])
    _legend_outside(ax, ax.get_legend_handles_labels()[0])
    _style(ax, title, (time_unit, ylabel))
    fig.tight_layout()
    return _save(fig, path)


def draw_domains(domains: Sequence[tuple[str, Sequence[Polytope], str, float]], *, title: str,
                 axis_labels: tuple[str, str] = (r"$\hat{x}_1$", r"$\hat{x}_2$"),
                 constraint_box: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                 window: Window | None = None) -> Figure:
    """Domains of attraction as unions of the explicit law's regions (Fig. 4.6); the legend
    below the axes.

    ``domains``: (label, regions, colour, area) drawn in the given order (largest first).
    Each region is drawn opaque with its edge in its face colour (width _SEAMLESS_EDGE): the
    anti-aliased borders of neighbouring regions then overlap instead of letting the
    background through as a seam, and the second domain (drawn on top) shows where it lies
    inside the first.
    """
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    handles: list[Artist] = []
    for label, regions, colour, area in domains:
        for region in regions:
            region.plot(ax=ax, facecolor=colour, edgecolor=colour, linewidth=_SEAMLESS_EDGE,
                        alpha=1.0, joinstyle="round")
        handles.append(Patch(facecolor=colour, label=f"{label} (area {area:.1f})"))
    if constraint_box is not None:
        lb, ub = constraint_box
        ax.plot([lb[0], ub[0], ub[0], lb[0], lb[0]], [lb[1], lb[1], ub[1], ub[1], lb[1]],
                "k--", linewidth=0.8)
        handles.append(Line2D([], [], color="k", linestyle="--", label="state constraint X"))
    if window is not None:
        ax.set_xlim(*window[0])
        ax.set_ylim(*window[1])
    else:
        ax.autoscale_view()
    _legend_outside(ax, handles, below=True, ncol=1)
    _style(ax, title, axis_labels)
    fig.tight_layout()
    return fig


def domain_figure(domains: Sequence[tuple[str, Sequence[Polytope], str, float]], path: Path, *,
                  title: str, axis_labels: tuple[str, str] = (r"$\hat{x}_1$", r"$\hat{x}_2$"),
                  constraint_box: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                  window: Window | None = None) -> Path:
    """:func:`draw_domains`, saved to ``path`` (Fig. 4.6)."""
    return _save(draw_domains(domains, title=title, axis_labels=axis_labels,
                              constraint_box=constraint_box, window=window), path)


def time_series_figure(t: NDArray[np.float64], runs: Sequence[tuple[str, NDArray[np.float64]]],
                       path: Path, *, title: str, panels: Sequence[Mapping[str, Any]],
                       time_label: str) -> Path:
    """Stacked time series, one panel per signal, one line per run (Figs. 4.10-4.13); each
    panel's legend right of it.

    ``runs``: (label, values (T, n_panels)). Each panel mapping has ``ylabel`` and optionally
    ``setpoint`` (dashed line), ``band`` ((lo, hi): a guaranteed band, shaded green; lo and
    hi may be arrays over t, a band that changes with time),
    ``limits`` ((lo, hi): the infeasible region beyond them shaded magenta, as in the
    report's figures), ``hlines`` ((value, text) pairs: dotted red lines, e.g. the certified
    region) and ``label`` (the panel's letter and name).
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(8.0, 2.5 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, max(len(runs), 1)))
    for p, (ax, panel) in enumerate(zip(axes, panels, strict=True)):
        for (label, values), colour in zip(runs, colours, strict=True):
            ax.plot(t[:len(values)], np.asarray(values)[:, p], color=colour, linewidth=1.2,
                    label=label)
        lo = min(float(np.nanmin(np.asarray(v)[:, p])) for _, v in runs)
        hi = max(float(np.nanmax(np.asarray(v)[:, p])) for _, v in runs)
        hlines: Sequence[tuple[float, str]] = panel.get("hlines", ())
        if "band" in panel and np.ndim(panel["band"][0]) > 0:
            # a band that changes with time (a certified transient's funnel), one value per t
            b0, b1 = (np.asarray(b, dtype=float) for b in panel["band"])
            ax.fill_between(t[:len(b0)], b0, b1, color="green", alpha=0.12, linewidth=0,
                            step="post", label=panel.get("band_label", "guaranteed band"))
            lo, hi = min(lo, float(b0.min())), max(hi, float(b1.max()))
        elif "band" in panel:
            b0, b1 = panel["band"]
            ax.axhspan(b0, b1, color="green", alpha=0.12, linewidth=0,
                       label=panel.get("band_label", "guaranteed band"))
            lo, hi = min(lo, b0), max(hi, b1)
        if "setpoint" in panel:
            ax.axhline(panel["setpoint"], color="k", linestyle="--", linewidth=0.8,
                       label="set point")
        for k, (value, text) in enumerate(hlines):
            ax.axhline(value, color="tab:red", linestyle=":", linewidth=1.0,
                       label=text if k == 0 else None)
            lo, hi = min(lo, value), max(hi, value)
        pad = 0.15 * max(hi - lo, 1e-3)
        y0, y1 = lo - pad, hi + pad
        if "limits" in panel:
            l0, l1 = panel["limits"]
            if l1 < y1 + pad:
                ax.axhspan(l1, y1 + pad, color="magenta", alpha=0.3, linewidth=0,
                           label="infeasible region")
                y1 += pad
            if l0 > y0 - pad:
                ax.axhspan(y0 - pad, l0, color="magenta", alpha=0.3, linewidth=0)
                y0 -= pad
        ax.set_ylim(y0, y1)
        ax.set_ylabel(panel["ylabel"])
        if "label" in panel:
            ax.set_title(panel["label"], fontsize=9, loc="left")
        ax.grid(True, linewidth=0.3)
        if p == 0:
            _legend_outside(ax, ax.get_legend_handles_labels()[0], fontsize=7)
        else:
            keep = {"set point", "infeasible region", panel.get("band_label", "guaranteed band")}
            keep |= {text for _, text in hlines}
            handles = [h for h, lab in zip(*ax.get_legend_handles_labels(), strict=True)
                       if lab in keep]
            if handles:
                _legend_outside(ax, handles, fontsize=7)
    axes[-1].set_xlabel(time_label)
    axes[-1].set_xlim(t[0], t[-1])
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def draw_scheduled_trajectory(result: SimulationResult, design: ScheduledDesign, *, title: str,
                              window: Window,
                              axis_labels: tuple[str, str] = ("$x_1$", "$x_2$")) -> Figure:
    """Closed loop of a scheduled design (tubempc.scheduled): the stage-1 set D_1 (green,
    where xhat may start), the terminal set D_N (blue), D_N + St (yellow, where x ends up),
    St around each estimate (cyan), x yellow, xhat red; the infeasible region magenta. The
    window is the caller's (D_1 may be far larger than the loop), the legend below the axes."""
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    x, xhat = np.asarray(result.x), np.asarray(result.xhat)
    St = design.estimation_tube
    D1, DN = design.stages[0].domain, design.terminal_set
    (DN + St).plot(ax=ax, facecolor=_TARGET_COLOURS[2], edgecolor="goldenrod", linewidth=0.8,
                   alpha=1.0)
    D1.plot(ax=ax, facecolor="none", edgecolor="green", linewidth=1.4)
    DN.plot(ax=ax, facecolor=_TARGET_COLOURS[0], edgecolor="navy", linewidth=0.8, alpha=0.6)
    stages = np.asarray(result.stage)
    for k in range(len(xhat) - 1):
        tube = design.stages[int(stages[k]) - 1].estimation_tube
        (tube + xhat[k]).plot(ax=ax, facecolor="c", edgecolor="darkcyan", linewidth=0.6,
                              alpha=0.35)
    ax.plot(x[:, 0], x[:, 1], "-o", color="gold", markeredgecolor="k", markersize=3,
            linewidth=1.4, label="uncertain system $x$")
    ax.plot(xhat[:, 0], xhat[:, 1], "-s", color="red", markersize=2.5, linewidth=1.1,
            label=r"observer $\hat{x}$")
    lb, ub = design.system.X.bounding_box()
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        _shade_outside_box(ax, lb, ub, window, "magenta", "infeasible region (x outside X)"),
        Patch(facecolor="c", alpha=0.5, edgecolor="darkcyan",
              label=r"$\hat{x}_k \oplus \tilde{S}_{i_k}$"),
        Patch(facecolor="none", edgecolor="green", label=r"$D_1$ (feasible starts)"),
        Patch(facecolor=_TARGET_COLOURS[0],
              label=(r"$D_N$ (invariant)" if design.n_stages > 1
                     else r"$D_1 = D_N$ (invariant; the feasible starts)")),
        Patch(facecolor=_TARGET_COLOURS[2], label=r"$D_N \oplus \tilde{S}$"),
    ]
    ax.set_xlim(*window[0])
    ax.set_ylim(*window[1])
    _legend_outside(ax, handles, below=True, ncol=3, fontsize=7)
    _style(ax, title, axis_labels)
    fig.tight_layout()
    return fig


def scheduled_trajectory_figure(result: SimulationResult, design: ScheduledDesign, path: Path,
                                *, title: str, axis_labels: tuple[str, str] = ("$x_1$", "$x_2$"),
                                window: Window) -> Path:
    """:func:`draw_scheduled_trajectory`, saved to ``path`` (Fig. 4.7, scheduled tubes)."""
    return _save(draw_scheduled_trajectory(result, design, title=title, window=window,
                                           axis_labels=axis_labels), path)
