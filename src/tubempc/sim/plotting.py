"""Figures of a closed-loop run in the report's colours (Figs. 4.4 and 4.5).

Fig. 4.4 (state space): the uncertain system's state x in yellow, the observer's xhat in red,
the nominal xbar in blue; the estimation-error tubes St_i (around xhat) in cyan and the
control-error tubes Sb_i (around xbar) in green. Fig. 4.5 (inputs over time): the applied input
u in red, the nominal ubar in blue, the region outside the input constraint shaded yellow.
Nothing here calls ``plt.show()``: the functions draw on axes and return them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from tubempc.errors import DimensionError
from tubempc.sim._sets import bounding_interval, hrep, vertices_of

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from tubempc.sim.result import SimulationResult

__all__ = ["plot_states", "plot_inputs", "COLORS"]

_MIN_SPAN = 1e-3  # relative height of the shaded band when U is a point (drawing only)

#: The report's colours (Fig. 4.4/4.5 captions), as matplotlib colours.
COLORS: dict[str, str] = {
    "x": "gold",              # uncertain system: yellow
    "xhat": "red",            # observer
    "xbar": "blue",           # nominal system
    "estimation_tube": "cyan",
    "control_tube": "green",
    "u": "red",               # input applied to the uncertain system
    "ubar": "blue",           # nominal input
    "infeasible_input": "yellow",
}


def _new_axes(n: int) -> list[Axes]:
    import matplotlib.pyplot as plt

    _, axes = plt.subplots(n, 1, squeeze=False, sharex=True)
    return list(axes[:, 0])


def _ordered_polygon(V: np.ndarray) -> np.ndarray:
    """Vertices of a convex polygon in counter-clockwise order (for drawing)."""
    c = V.mean(axis=0)
    return V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]


def _draw_tubes(ax: Axes, res: SimulationResult, dims: tuple[int, int]) -> None:
    from matplotlib.patches import Polygon

    drawn: dict[tuple[int, str], np.ndarray] = {}
    for k in range(res.n_steps):
        stage = int(res.stage[k])
        if not 1 <= stage <= len(res.tubes.stages):
            continue
        for attr, centre in (("estimation_tube", res.xhat[k]), ("control_tube", res.xbar[k])):
            if not np.all(np.isfinite(centre)):
                continue
            key = (stage, attr)
            if key not in drawn:
                V = vertices_of(getattr(res.tubes.stages[stage - 1], attr),
                                f"tubes.stages[{stage - 1}].{attr}", res.x.shape[1])
                drawn[key] = _ordered_polygon(V[:, list(dims)])
            ax.add_patch(Polygon(drawn[key] + centre[list(dims)], closed=True, alpha=0.25,
                                 facecolor=COLORS[attr], edgecolor=COLORS[attr], lw=0.5))


def plot_states(res: SimulationResult, ax: Axes | None = None, *,
                dims: tuple[int, int] = (0, 1), tubes: bool = False,
                legend: bool = True) -> Axes:
    """Plot x (yellow), xhat (red) and xbar (blue) in the plane of state coordinates ``dims``
    (the report's Fig. 4.4); for a scalar state, against time. With ``tubes=True`` (and the
    controller's stage sets recorded), St_i is drawn around each xhat_k (cyan) and Sb_i around
    each xbar_k (green), as the tubes of Fig. 4.4.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn on (new ones when ``ax`` is None).
    """
    nx = res.x.shape[1]
    if ax is None:
        ax = _new_axes(1)[0]
    if nx == 1:
        t = np.arange(res.x.shape[0])
        ax.plot(t, res.x[:, 0], color=COLORS["x"], marker=".", label="x (plant)")
        ax.plot(t, res.xhat[:, 0], color=COLORS["xhat"], marker=".", label="xhat (observer)")
        ax.plot(t[:-1], res.xbar[:, 0], color=COLORS["xbar"], marker=".", label="xbar (nominal)")
        ax.set_xlabel("k")
        ax.set_ylabel("x")
    else:
        i, j = dims
        if not (0 <= i < nx and 0 <= j < nx and i != j):
            raise DimensionError(f"dims must be two different state indices in 0..{nx - 1}; "
                                 f"got {dims}")
        if tubes and res.tubes is not None:
            _draw_tubes(ax, res, (i, j))
        for key, traj, label in (("x", res.x, "x (plant)"), ("xhat", res.xhat, "xhat (observer)"),
                                 ("xbar", res.xbar, "xbar (nominal)")):
            ax.plot(traj[:, i], traj[:, j], color=COLORS[key], marker=".", label=label)
        ax.set_xlabel(f"x{i + 1}")
        ax.set_ylabel(f"x{j + 1}")
        ax.autoscale_view()
    if legend:
        ax.legend(loc="best")
    return ax


def plot_inputs(res: SimulationResult, ax: Axes | Sequence[Axes] | None = None, *,
                legend: bool = True) -> list[Axes]:
    """Plot u (red) and ubar (blue) over time, one axes per input, with the values outside the
    input constraint shaded yellow (the report's Fig. 4.5). For a U that is not a box, the
    shaded band of each input is outside U's bounding interval in that coordinate.

    Parameters
    ----------
    ax:
        One axes, a sequence of ``nu`` axes, or None (new ones).

    Returns
    -------
    list of matplotlib.axes.Axes
    """
    nu = res.u.shape[1]
    if ax is None:
        axes = _new_axes(nu)
    else:
        axes = list(np.ravel(np.asarray(ax, dtype=object)))
        if len(axes) != nu:
            raise DimensionError(f"ax must hold one axes per input ({nu}); got {len(axes)}")
    t = np.arange(res.n_steps)
    bounds = None
    if res.U is not None:
        bounds = bounding_interval(hrep(res.U, "U", nu), "U")
    for c, a in enumerate(axes):
        a.step(t, res.u[:, c], where="post", color=COLORS["u"], label="u (plant)")
        a.step(t, res.ubar[:, c], where="post", color=COLORS["ubar"], label="ubar (nominal)")
        if bounds is not None:
            lo, hi = float(bounds[0][c]), float(bounds[1][c])
            # a band of a quarter of U's width each side (U may be thin or a point)
            span = max(hi - lo, _MIN_SPAN * max(abs(lo), abs(hi), 1.0))
            top = max(hi + 0.25 * span, float(np.nanmax(res.u[:, c], initial=hi)) + 0.05 * span)
            bot = min(lo - 0.25 * span, float(np.nanmin(res.u[:, c], initial=lo)) - 0.05 * span)
            a.axhspan(hi, top, color=COLORS["infeasible_input"], alpha=0.5, lw=0,
                      label="outside U")
            a.axhspan(bot, lo, color=COLORS["infeasible_input"], alpha=0.5, lw=0)
            a.set_ylim(bot, top)
        a.set_ylabel(f"u{c + 1}")
        if legend:
            a.legend(loc="best")
    axes[-1].set_xlabel("k")
    return axes
