"""How good is a design: its domain of attraction against X and against the largest set any
controller could keep safe (:func:`tubempc.tubes.bounds.maximal_rci_outer`), issue 12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tubempc.errors import DimensionError, EmptySetError, UnboundedSetError
from tubempc.sets import Polytope
from tubempc.tubes.bounds import (
    BoundingBox,
    RCIBound,
    _as_polytope,
    maximal_rci_outer,
    set_volume,
)

if TYPE_CHECKING:  # tubes/ sits below control/ in the data flow: no runtime import
    from tubempc.control.design import Design

__all__ = ["DesignQuality", "design_quality", "DOMAIN_RATIO_WARNING"]

#: design_quality warns when the domain of attraction is below this fraction of the maximal RCI
#: bound: a quarter means three quarters of the states some controller could keep safe are
#: refused (issue 12 asks for a warning "when the domain is a small fraction of that bound"; the
#: benchmark target is one half on 2-state systems, so a quarter is clearly poor, not borderline).
DOMAIN_RATIO_WARNING: float = 0.25


# ----------------------------------------------------------------------------- design quality
# eq=False: holds an RCIBound (Polytope fields)
@dataclass(frozen=True, eq=False)
class DesignQuality:
    """How large a design's domain of attraction is, against X and against the bound.

    Attributes
    ----------
    domain_volume:
        Volume (area in 2-D) of the stage-1 domain of attraction (set of feasible xhat_0).
    x_volume:
        Volume of X (``inf`` when X is unbounded).
    bound:
        The :class:`RCIBound` the domain is compared with.
    bound_volume:
        ``bound.volume``.
    ratio_to_X:
        ``domain_volume / x_volume``, None when X is unbounded.
    ratio_to_bound:
        ``domain_volume / bound_volume``, None when the bound is unbounded or has volume 0.
    warning:
        A sentence when ``ratio_to_bound`` is below DOMAIN_RATIO_WARNING (or when the bound's
        box does not contain the design's states), else None.
    """

    domain_volume: float
    x_volume: float
    bound: RCIBound
    bound_volume: float
    ratio_to_X: float | None
    ratio_to_bound: float | None
    warning: str | None
    dim: int = 2

    def summary(self) -> str:
        """One line, e.g. "domain of attraction 208.9 (area), 2.1 % of X, 37 % of the maximal
        robust control invariant set (upper bound 565.1, converged in 14 iterations)"."""
        unit = {1: "length", 2: "area"}.get(self.dim, "volume")
        parts = [f"domain of attraction {self.domain_volume:.4g} ({unit})"]
        parts.append("X unbounded" if self.ratio_to_X is None
                     else f"{100 * self.ratio_to_X:.3g} % of X")
        how = (f"converged in {self.bound.iterations} iterations" if self.bound.converged
               else f"not converged after {self.bound.iterations} iterations")
        box = "" if self.bound.bounding_box is None else ", inside a bounding box"
        if self.ratio_to_bound is None:
            parts.append(f"maximal robust control invariant set: volume "
                         f"{self.bound_volume:.4g} ({how}{box})")
        else:
            parts.append(f"{100 * self.ratio_to_bound:.3g} % of the maximal robust control "
                         f"invariant set (upper bound {self.bound_volume:.4g}, {how}{box})")
        line = ", ".join(parts)
        return line if self.warning is None else f"{line}; warning: {self.warning}"


def _design_box(design: Design) -> Polytope:
    """A box containing every state the design's closed loop can visit: the union over stages
    of Xbar_i + Sb_i + St_i (docs/theory.md: x = xbar + e + xt)."""
    n = design.system.nx
    D = np.vstack([np.eye(n), -np.eye(n)])
    h = np.full(2 * n, -np.inf)
    for st in design.stages:
        hi = (st.state_region.support(D) + st.control_tube.support(D)
              + st.estimation_tube.support(D))
        h = np.maximum(h, hi)
    return Polytope.box(-h[n:], h[:n])


def design_quality(design: Design, *, bound: RCIBound | None = None,
                   bounding_box: BoundingBox | None = None, **bound_options: Any
                   ) -> DesignQuality:
    """Compare the design's stage-1 domain of attraction with X and with the upper bound.

    Parameters
    ----------
    design:
        A :class:`tubempc.control.Design` (anything with ``system``, ``stages`` and
        ``domain_of_attraction(stage)``).
    bound:
        A precomputed :func:`maximal_rci_outer` result for ``design.system``; computed here
        when None (with ``bounding_box`` and ``bound_options``, e.g. ``max_iter``).
    bounding_box:
        Passed to :func:`maximal_rci_outer` when the bound is computed here. When X is
        unbounded and no box is given, the box of the design's own closed-loop states
        (union of Xbar_i + Sb_i + St_i) is used: the bound then holds for every controller whose
        states stay in that box.

    Notes
    -----
    The domain of attraction is a set of estimates xhat_0; with x_0 = xhat_0 (zero initial
    error, inside X0_err) the certified closed loop keeps x in X for every lam, w, v, so every
    such xhat_0 lies in the maximal RCI set (:func:`maximal_rci_outer`, "why this bounds every
    design"): ``ratio_to_bound <= 1`` up to rounding.

    Raises
    ------
    DimensionError
        If ``design`` has no ``system`` / ``domain_of_attraction``, or ``bound`` is not an
        RCIBound.
    """
    if not (hasattr(design, "system") and hasattr(design, "domain_of_attraction")):
        raise DimensionError(f"design must be a Design (with system and "
                             f"domain_of_attraction); got {type(design).__name__}")
    system = design.system
    n = system.nx
    X = _as_polytope(system.X, "design.system.X", n)
    if bound is None:
        box = bounding_box
        if box is None and not X.is_bounded:
            box = _design_box(design)
        bound = maximal_rci_outer(system, bounding_box=box, **bound_options)
    elif not isinstance(bound, RCIBound):
        raise DimensionError(f"bound must be an RCIBound (from maximal_rci_outer); got "
                             f"{type(bound).__name__}")
    _, domain = design.domain_of_attraction(1)
    domain = float(domain)
    x_volume = set_volume(X)
    ratio_x = domain / x_volume if math.isfinite(x_volume) and x_volume > 0 else None
    bvol = float(bound.volume)
    ratio_b = domain / bvol if math.isfinite(bvol) and bvol > 0 else None
    warning = None
    if ratio_b is not None and ratio_b < DOMAIN_RATIO_WARNING:
        warning = (f"the domain of attraction is only {100 * ratio_b:.3g} % of the maximal "
                   f"robust control invariant set (below {100 * DOMAIN_RATIO_WARNING:.0f} %): "
                   "a better design may exist (other gains, larger regions, more stages)")
    if bound.bounding_box is not None and not X.is_bounded:
        try:
            inside = _design_box(design) <= bound.bounding_box
        except (UnboundedSetError, EmptySetError):
            inside = False
        if not inside:
            note = ("the bound was computed inside a bounding box that does not contain the "
                    "design's states, so it may not bound this design")
            warning = note if warning is None else f"{warning}; {note}"
    return DesignQuality(domain_volume=domain, x_volume=x_volume, bound=bound,
                         bound_volume=bvol, ratio_to_X=ratio_x, ratio_to_bound=ratio_b,
                         warning=warning, dim=n)
