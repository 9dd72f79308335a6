"""The figures of a design report, each a matplotlib Figure (nothing shown, nothing saved here).

2-D state spaces are drawn in the plane (x1, x2); other dimensions get no set figures (the
report says so). Conventions of the report's figures are kept where they apply: legends are
placed off the data (below the axes), region patches are drawn with their edge in their own
colour so that no white seams appear between neighbours (Fig. 4.6), and the window of the set
figures holds every set drawn, the terminal sets included (Fig. 4.4).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from tubempc.sets import Polytope

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from tubempc.control import Design
    from tubempc.mpqp.solution import PWASolution

__all__ = ["sets_figure", "tubes_figure", "partition_figure", "value_figure", "REGION_COLORS"]

#: A qualitative cycle for critical regions (none close to white, which would read as a hole).
REGION_COLORS = ("#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1",
                 "#ff9da7", "#9c755f", "#bab0ac", "#86bcb6", "#d37295", "#499894", "#8cd17d")


def _ordered(V: np.ndarray) -> np.ndarray:
    c = V.mean(axis=0)
    return V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]


def _patch(ax: Axes, P: Polytope, **kw: Any) -> np.ndarray:
    """Draw P (2-D); returns its vertices (for the window)."""
    from matplotlib.patches import Polygon

    V = np.asarray(P.vertices)
    if V.shape[0] == 0:
        return np.zeros((0, 2))
    ax.add_patch(Polygon(_ordered(V), closed=True, **kw))
    return V


def _hull(regions: list[Polytope]) -> Polytope:
    """The convex hull of regions whose union is convex (a stage's feasible set is: it is the
    projection of a polyhedron), as one polytope."""
    return Polytope.from_vertices(np.vstack([np.asarray(R.vertices) for R in regions]))


def _window(ax: Axes, points: list[np.ndarray], pad: float = 0.06) -> None:
    P = np.vstack([p for p in points if p.size]) if points else np.zeros((0, 2))
    if P.shape[0] == 0:
        return
    lo, hi = P.min(axis=0), P.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    ax.set_xlim(lo[0] - pad * span[0], hi[0] + pad * span[0])
    ax.set_ylim(lo[1] - pad * span[1], hi[1] + pad * span[1])


def _legend_below(ax: Axes, ncol: int = 3) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=ncol,
                  fontsize=8, frameon=False)


def _labels(ax: Axes) -> None:
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")


def _new(ncols: int = 1, width: float = 5.2, height: float = 4.6
         ) -> tuple[Figure, list[Axes]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False)
    return fig, list(axes[0])


def sets_figure(design: Design, domain: list[Polytope]) -> Figure:
    """X, the stage state regions Xbar_i, the terminal set Xf and the domain of attraction of
    stage 1 (the union of its critical regions)."""
    fig, (ax,) = _new(width=6.4, height=5.2)
    pts = [_patch(ax, design.system.X, facecolor="none", edgecolor="black", lw=1.2,
                  label="X")]
    if domain:
        # one patch: the domain is convex, and hundreds of thin region patches would leave
        # anti-aliasing seams where they meet in a fan
        pts.append(_patch(ax, _hull(domain), facecolor="#9ecae1", edgecolor="#9ecae1", lw=0.6))
    ax.plot([], [], color="#9ecae1", lw=6, label="domain of attraction (stage 1)")
    cmap = __import__("matplotlib").colormaps["viridis"]
    N = design.n_stages
    for i, st in enumerate(design.stages, start=1):
        col = cmap(0.15 + 0.7 * (i - 1) / max(N - 1, 1))
        pts.append(_patch(ax, st.state_region, facecolor="none", edgecolor=col, lw=1.0,
                          ls="--", label=f"Xbar_{i}"))
    pts.append(_patch(ax, design.terminal_set, facecolor="#fdae6b", edgecolor="#e6550d",
                      lw=1.0, alpha=0.8, label="Xf (terminal set)"))
    # the window holds the domain, the regions and the terminal set; X may be far larger
    _window(ax, pts[1:])
    _labels(ax)
    ax.set_title("constraint set, stage regions, terminal set, domain", fontsize=10)
    _legend_below(ax)
    fig.tight_layout()
    return fig


def tubes_figure(design: Design) -> Figure:
    """The estimation-error tubes St_i (left) and control-error tubes Sb_i (right), every stage
    overlaid, and the initial error set X0_err in St_1."""
    import matplotlib

    fig, (a1, a2) = _new(2, width=4.8)
    cmap = matplotlib.colormaps["viridis"]
    N = design.n_stages
    p1 = [_patch(a1, design.initial_error, facecolor="#fdd0a2", edgecolor="#e6550d", lw=1.0,
                 label="X0_err")]
    p2 = []
    for i, st in enumerate(design.stages, start=1):
        col = cmap(0.1 + 0.8 * (i - 1) / max(N - 1, 1))
        p1.append(_patch(a1, st.estimation_tube, facecolor="none", edgecolor=col, lw=1.2,
                         label=f"St_{i}"))
        p2.append(_patch(a2, st.control_tube, facecolor="none", edgecolor=col, lw=1.2,
                         label=f"Sb_{i}"))
    for ax, pts, name in ((a1, p1, "estimation-error tubes St_i"),
                          (a2, p2, "control-error tubes Sb_i")):
        _window(ax, pts)
        _labels(ax)
        ax.set_title(name, fontsize=10)
        _legend_below(ax, ncol=min(N + 1, 4))
    fig.tight_layout()
    return fig


def partition_figure(design: Design, solutions: list[PWASolution]) -> Figure:
    """The critical regions of each stage's explicit law, coloured by region (no seams)."""
    n = len(solutions)
    cols = min(n, 3)
    rows = -(-n // cols)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=(4.3 * cols, 3.9 * rows), squeeze=False)
    for idx, sol in enumerate(solutions):
        ax = axes[idx // cols][idx % cols]
        regions = [Polytope(reg.H, reg.h) for reg in sol.regions]
        # an underlay of the (convex) feasible set: where thin regions meet in a fan, the
        # anti-aliased edges blend with it instead of showing white seams
        pts = [_patch(ax, _hull(regions), facecolor="#8d99a6", edgecolor="#8d99a6", lw=0.5)]
        for r in range(len(regions)):
            col = REGION_COLORS[r % len(REGION_COLORS)]
            # edge in the face colour: adjacent patches meet without a white seam
            pts.append(_patch(ax, regions[r], facecolor=col, edgecolor=col, lw=0.5))
        _window(ax, pts)
        _labels(ax)
        ax.set_title(f"stage {idx + 1}: {len(sol.regions)} regions", fontsize=10)
    for idx in range(n, rows * cols):
        axes[idx // cols][idx % cols].set_visible(False)
    fig.tight_layout()
    return fig


def value_figure(solution: PWASolution, grid: int = 140) -> Figure:
    """The optimal value V(xhat) of the stage-1 problem over its domain (filled contours;
    white outside the domain)."""
    fig, (ax,) = _new(width=6.0, height=4.8)
    V = np.vstack([r.vertices for r in solution.regions])
    lo, hi = V.min(axis=0), V.max(axis=0)
    xs, ys = np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid)
    XX, YY = np.meshgrid(xs, ys)
    P = np.column_stack([XX.ravel(), YY.ravel()])
    where = solution.locate_many(P)
    val = np.full(P.shape[0], np.nan)
    for r in np.unique(where[where >= 0]):
        reg = solution.regions[int(r)]
        d = P[where == r] - reg.centre
        val[where == r] = (0.5 * np.einsum("ki,ij,kj->k", d, reg.value_quadratic, d)
                           + d @ reg.value_centre_linear + reg.value_centre_constant)
    cs = ax.contourf(XX, YY, val.reshape(XX.shape), levels=20, cmap="magma_r")
    fig.colorbar(cs, ax=ax, label="V(xhat), stage 1")
    _labels(ax)
    ax.set_title("value function of the stage-1 problem", fontsize=10)
    fig.tight_layout()
    return fig
