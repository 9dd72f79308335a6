"""The figures of a scheduled design's report (docs/theory.md, "Scheduled tubes"), 2-D only.

Each function returns a matplotlib Figure (nothing shown, nothing saved here):

- :func:`domains_figure`: the robust controllable sets D_1 ⊇ ... (D_1 the feasible starts of
  xhat0) down to the terminal set D_N, inside the tightened state region (X ∩ bounds) ⊖ St;
- :func:`estimation_tubes_figure`: the estimation tubes St_1 (holding X0_err) .. St_N;
- :func:`law_partitions_figure`: every stage law's critical regions over its domain
  P_i = D_{i+1} ⊕ (-B U), one colour a region (edges in their own colour: no white seams);
- :func:`stage_input_figure`: the stage-1 law u = kappa_1(p) over P_1 (filled contours).

The report's conventions (the module docstring of :mod:`tubempc.report.figures`) are kept:
legends below the axes, a window that holds every set drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tubempc.sets import Polytope

__all__ = ["domains_figure", "estimation_tubes_figure", "law_partitions_figure",
           "stage_input_figure", "REGION_COLORS"]

#: A qualitative cycle for critical regions (none close to white, which would read as a hole).
REGION_COLORS = ("#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1",
                 "#ff9da7", "#9c755f", "#bab0ac", "#86bcb6", "#d37295", "#499894", "#8cd17d")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _patch(ax: Any, P: Polytope, **kw: Any) -> np.ndarray:
    """Draw the 2-D polytope P; returns its vertices (for the window)."""
    from matplotlib.patches import Polygon

    V = np.asarray(P.vertices)
    if V.shape[0] < 3:
        return np.zeros((0, 2))
    c = V.mean(axis=0)
    V = V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]
    ax.add_patch(Polygon(V, closed=True, **kw))
    return V


def _window(ax: Any, points: list[np.ndarray], pad: float = 0.06) -> None:
    pts = [p for p in points if p.size]
    if not pts:
        return
    P = np.vstack(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    ax.set_xlim(lo[0] - pad * span[0], hi[0] + pad * span[0])
    ax.set_ylim(lo[1] - pad * span[1], hi[1] + pad * span[1])


def _finish(ax: Any, title: str, ncol: int = 3) -> None:
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.set_title(title, fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=ncol,
                  fontsize=8, frameon=False)


def domains_figure(design: Any) -> Any:
    """D_1 (filled, the feasible starts) .. D_N (the terminal set, orange) and the tightened
    state region (X ∩ bounds) ⊖ St (dashed) the sets are computed in."""
    import matplotlib

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    cmap = matplotlib.colormaps["Blues"]
    N = design.n_stages
    pts = [_patch(ax, design.state_region, facecolor="none", edgecolor="black", lw=1.0,
                  ls="--", label="(X ∩ bounds) ⊖ St")]
    for i, st in enumerate(design.stages, start=1):
        if i == N:
            break
        col = cmap(0.25 + 0.6 * (i - 1) / max(N - 2, 1))
        pts.append(_patch(ax, st.domain, facecolor=col, edgecolor=col, lw=0.8,
                          label=f"D_{i}" if i in (1, N - 1) else None))
    pts.append(_patch(ax, design.terminal_set, facecolor="#fdae6b", edgecolor="#e6550d",
                      lw=1.0, alpha=0.9, label=f"D_{N} (terminal set)"))
    ax.plot([0.0], [0.0], "k+", ms=9, label="origin (set point)")
    # the window holds the sets D_i; the tightened region may be far larger
    _window(ax, pts[1:])
    _finish(ax, "robust controllable sets D_i of the observer state")
    fig.tight_layout()
    return fig


def estimation_tubes_figure(design: Any) -> Any:
    """The estimation tubes St_i of every stage overlaid, and X0_err (inside St_1)."""
    import matplotlib

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    cmap = matplotlib.colormaps["viridis"]
    N = design.n_stages
    pts = [_patch(ax, design.initial_error, facecolor="#fdd0a2", edgecolor="#e6550d", lw=1.0,
                  label="X0_err")]
    for i, st in enumerate(design.stages, start=1):
        col = cmap(0.1 + 0.8 * (i - 1) / max(N - 1, 1))
        pts.append(_patch(ax, st.estimation_tube, facecolor="none", edgecolor=col, lw=1.1,
                          label=f"St_{i}"))
    _window(ax, pts)
    _finish(ax, "estimation tubes St_i (x - xhat lies in St_i at stage i)",
            ncol=min(N + 1, 5))
    fig.tight_layout()
    return fig


def law_partitions_figure(design: Any) -> Any:
    """The critical regions of every stage law over its domain P_i (p-space), with D_{i+1},
    the set every vertex successor p + B kappa_i(p) lands in, outlined."""
    plt = _plt()
    laws = [st.law.solution for st in design.stages]
    n = len(laws)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.3 * cols, 3.9 * rows), squeeze=False)
    for idx, sol in enumerate(laws):
        ax = axes[idx // cols][idx % cols]
        st = design.stages[idx]
        target = design.stages[min(idx + 1, n - 1)].domain
        # an underlay of the (convex) law domain: anti-aliased edges of thin regions blend
        # with it instead of showing white seams
        pts = [_patch(ax, st.law_domain, facecolor="#8d99a6", edgecolor="#8d99a6", lw=0.5)]
        for r, reg in enumerate(sol.regions):
            col = REGION_COLORS[r % len(REGION_COLORS)]
            pts.append(_patch(ax, Polytope(reg.H, reg.h), facecolor=col, edgecolor=col,
                              lw=0.5))
        pts.append(_patch(ax, target, facecolor="none", edgecolor="black", lw=0.8, ls="--"))
        _window(ax, pts)
        ax.set_xlabel("p1")
        ax.set_ylabel("p2")
        ax.set_title(f"stage {idx + 1}: {len(sol.regions)} regions on P_{idx + 1}",
                     fontsize=10)
    for idx in range(n, rows * cols):
        axes[idx // cols][idx % cols].set_visible(False)
    fig.text(0.5, 0.0, "dashed: D_{i+1}, where p + B kappa_i(p) lands (D_N at stage N)",
             ha="center", fontsize=8)
    fig.tight_layout()
    return fig


def stage_input_figure(design: Any, grid: int = 140) -> Any:
    """u = kappa_1(p) (first input) over the stage-1 law domain P_1 (white outside)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.8))
    sol = design.stages[0].law.solution
    V = np.asarray(design.stages[0].law_domain.vertices)
    lo, hi = V.min(axis=0), V.max(axis=0)
    xs, ys = np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid)
    XX, YY = np.meshgrid(xs, ys)
    Z, feas = sol.evaluate_many(np.column_stack([XX.ravel(), YY.ravel()]))
    u = np.where(feas, Z[:, 0], np.nan).reshape(XX.shape)
    cs = ax.contourf(XX, YY, u, levels=20, cmap="coolwarm")
    fig.colorbar(cs, ax=ax, label="u1 = kappa_1(p)")
    ax.set_xlabel("p1")
    ax.set_ylabel("p2")
    ax.set_title("the stage-1 law over its domain P_1", fontsize=10)
    fig.tight_layout()
    return fig
