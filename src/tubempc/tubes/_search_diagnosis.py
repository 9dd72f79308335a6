"""What a failed synthesis reports (:func:`tubempc.tubes.search.search_design`).

The error of a search that certified nothing names the condition, stage, vertex and margin of
the failure at the smallest regions tried (the failure that no shrinking of the regions
removes, so the condition a user must relax), and, when asked, ``feasible_scale``: the largest
factor on W and V for which the screening certifies (docs/tubes.md, "Synthesis").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from tubempc.errors import InfeasibleDesignError, NotConvergedError
from tubempc.tubes.noise_scale import NOISE_MIN, largest_noise_scale, noise_scaled

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.sets import Polytope
    from tubempc.systems import LPVSystem

#: Feedback gains the noise-scale diagnosis screens: those whose failures came closest.
_DIAGNOSIS_GAINS = 2


@dataclass(frozen=True)
class _Failure:
    condition: str
    stage: int | None
    vertex: int | None
    margin: float | None
    message: str


def _failure_of(exc: Exception, N: int) -> _Failure:
    if isinstance(exc, InfeasibleDesignError):
        return _Failure(exc.condition or "design", exc.stage, exc.vertex, exc.margin, str(exc))
    text = str(exc)
    cond = ("E2" if text.startswith("St_") else "C2" if text.startswith("Sb_")
            else "F1" if "terminal" in text else "build")
    return _Failure(cond, N, None, None, text)



def _no_design(search: Any, system: LPVSystem, Q: ArrayLike, R: ArrayLike, N: int,
               X0: Polytope,
               options: dict, diagnose: bool) -> InfeasibleDesignError:
    """The error of a failed synthesis: the failure at the smallest regions tried (the one
    that no shrinking of the regions removes), and the largest feasible noise scale."""
    fails = search.ev.failures
    if fails:
        # the failure of the point with the smallest regions: it is what remains when the
        # mismatch is made small, so it names the condition to relax
        key = min(fails, key=lambda k: (sum(k[3]), -(fails[k].margin or -np.inf)))
        f = fails[key]
    else:
        f = _Failure("search", None, None, None, "no candidate was evaluated")
    scale = None
    if diagnose:
        scale = _feasible_scale(search, system, Q, R, N, X0, options)
    where = f"{f.condition}" + (f" fails at stage {f.stage}" if f.stage else " fails") + (
        f", vertex {f.vertex}" if f.vertex is not None else "") + (
        f" by {abs(f.margin):.3g}" if f.margin is not None and np.isfinite(f.margin) else "")
    why = ("no candidate observer gain makes the estimation error contract at every vertex "
           "(pass observer_gains from a robust LMI, eq. 3.4, or narrow the parameter box)"
           if f.condition in ("E1", "E2", "LMI-L") else
           "the constraints, the initial error or the model mismatch, not the noise, forbid "
           "it (try smaller regions of operation, fewer stages, a smaller initial error, or "
           "the scheduled design family)")
    tail = ("" if not diagnose else
            f"; a design exists with W and V scaled by {scale:.3g}" if scale is not None else
            f"; no design was found even with W and V scaled by {NOISE_MIN:.3g}: {why}")
    return InfeasibleDesignError(
        f"no certified design: {where} ({len(search.ev.cache)} builds tried; {f.message})"
        + tail, condition=f.condition, stage=f.stage, vertex=f.vertex, margin=f.margin,
        feasible_scale=scale)


def _feasible_scale(search: Any, system: LPVSystem, Q: ArrayLike, R: ArrayLike, N: int,
                    X0: Polytope,
                    options: dict) -> float | None:
    """Largest factor c on W and V (bisection on log c over [NOISE_MIN, 1]) for which the
    screening finds a certified design (feasibility only: the screening of the
    _DIAGNOSIS_GAINS feedback gains that came closest, no refinement)."""

    gains = [None]
    if options.get("feedback_gains") is None and len(search.Ks) > _DIAGNOSIS_GAINS:
        # the feedback gains whose failures came closest to holding: the diagnosis asks
        # whether *a* design exists, and these are where it will first appear
        best: dict[int, float] = {}
        for key, f in search.ev.failures.items():
            m = -np.inf if f.margin is None or not np.isfinite(f.margin) else f.margin
            best[key[2]] = max(best.get(key[2], -np.inf), m)
        ranked = sorted(range(len(search.Ks)), key=lambda k: -best.get(k, -np.inf))
        gains = [search.Ks[k] for k in ranked[:_DIAGNOSIS_GAINS]]

    from tubempc.tubes.search import search_design  # the search calls this module

    def ok(c: float) -> bool:
        search.say(f"synthesis diagnosis: trying W and V scaled by {c:.3g}")
        for K in gains:
            opts = dict(options) if K is None else dict(options, feedback_gains=K)
            try:
                search_design(noise_scaled(system, c), Q, R, N, X0, sweeps=0,
                              diagnose=False, screen_only=True, **opts)
                return True
            except (InfeasibleDesignError, NotConvergedError):
                continue
        return False

    return largest_noise_scale(ok)
