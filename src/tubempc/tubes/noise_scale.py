"""The noise scale of a diagnosis: "a design exists with W and V scaled by c".

When no design certifies, both families' syntheses (:mod:`tubempc.tubes.search`,
:mod:`tubempc.scheduled.search`) report ``InfeasibleDesignError.feasible_scale``: the largest
factor c on W and V for which their own synthesis certifies, found by bisection on log2 c.
:func:`noise_scaled` builds the system at that scale, so a user can design for it and see what
the noise costs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from tubempc.systems import LPVSystem

__all__ = ["noise_scaled", "largest_noise_scale", "NOISE_MIN", "NOISE_STEPS"]

#: Bisection steps on log2 c of :func:`largest_noise_scale` (the bracket's log2 width is
#: -log2(NOISE_MIN) / 2**NOISE_STEPS).
NOISE_STEPS = 6
#: The smallest scale tried: below it the noise is not what stops the design.
NOISE_MIN = 2.0 ** -10


def noise_scaled(system: LPVSystem, scale: float) -> LPVSystem:
    """``system`` with W and V scaled by ``scale`` about the origin (A, B, C, X, U, nominal
    weights unchanged)."""
    return LPVSystem(list(system.A), list(system.B), list(system.C), X=system.X, U=system.U,
                     W=scale * system.W, V=scale * system.V, nominal=system.nominal_weights)


def largest_noise_scale(ok: Callable[[float], bool]) -> float | None:
    """The largest noise scale c in [NOISE_MIN, 1] for which ``ok(c)`` (a design exists with W
    and V scaled by c), to within one bisection on log2 c of NOISE_STEPS steps: the scale
    returned passed ``ok``; None when even NOISE_MIN fails. Shared by the diagnoses of the
    tube search and of the scheduled search."""
    if not ok(NOISE_MIN):
        return None
    lo, hi = math.log2(NOISE_MIN), 0.0
    for _ in range(NOISE_STEPS):
        mid = 0.5 * (lo + hi)
        if ok(2.0 ** mid):
            lo = mid
        else:
            hi = mid
    return float(2.0 ** lo)
