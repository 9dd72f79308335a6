"""2-D plotting of polytopes with matplotlib (imported only when a plot is asked for)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from tubempc.errors import DimensionError

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.patches import Polygon

    from tubempc.sets.polytope import Polytope

__all__ = ["plot_polytope"]


def plot_polytope(P: Polytope, ax: Axes | None = None, **kw: Any) -> Polygon:
    """Fill the polygon P on ``ax`` and return the matplotlib ``Polygon`` artist.

    Never calls ``plt.show()``; uses ``plt.gca()`` only when ``ax`` is None. Keyword arguments
    go to :class:`matplotlib.patches.Polygon` (defaults: ``alpha=0.4``). Flat sets (a segment or
    a point) are drawn as a degenerate polygon (visible through its edge).

    Raises
    ------
    DimensionError
        If P is not 2-D.
    EmptySetError, UnboundedSetError
        If P is empty or unbounded.
    """
    from matplotlib.patches import Polygon

    if P.dim != 2:
        raise DimensionError(f"plot needs a 2-D polytope; this one lives in R^{P.dim}")
    P._require_nonempty("plot")
    P._require_bounded("plot")
    if ax is None:
        import matplotlib.pyplot as plt

        ax = plt.gca()
    V = np.asarray(P.vertices)
    centre = V.mean(axis=0)
    order = np.argsort(np.arctan2(V[:, 1] - centre[1], V[:, 0] - centre[0]))
    kw.setdefault("alpha", 0.4)
    kw.setdefault("closed", True)
    patch = Polygon(V[order], **kw)
    ax.add_patch(patch)
    ax.update_datalim(V)
    ax.autoscale_view()
    return patch
