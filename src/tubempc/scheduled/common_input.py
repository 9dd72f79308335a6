"""A system with B(lam) varying made fit for the scheduled family: one common input matrix,
the rest of the input's effect moved into W (docs/theory.md, "Scheduled tubes", "B(theta)
varying").

The scheduled family combines per-vertex inputs u = sum_j lam_j u_j, which is admissible only
when B is the same at every vertex. For an LPV system x+ = A(lam) x + B(lam) u + w with
B(lam) = sum_j lam_j B_j and a common Bbar,

    x+ = A(lam) x + Bbar u + [ sum_j lam_j (B_j - Bbar) u + w ],

and the bracket lies in W' = W ⊕ conv_j((B_j - Bbar) U) whenever u lies in U: the set
{sum_j lam_j (B_j - Bbar) u : lam in the simplex, u in U} is the convex hull of the points
(B_j - Bbar) u_v over vertices j and vertices u_v of U (bilinear in (lam, u), so its extreme
points sit at vertex pairs). The design's certificate keeps u_k in U at every step (K-U), so a
design for (A_j, Bbar, W') is a design for the original system, by the same induction as the
theorem. The price is a larger W; the benefit, a family whose sets carry no model mismatch in A.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from tubempc.errors import DimensionError
from tubempc.sets import Polytope
from tubempc.systems import LPVSystem

__all__ = ["with_common_input", "input_spread"]


def _vertex_inputs(system: LPVSystem) -> np.ndarray:
    return np.array([np.asarray(b, dtype=float) for b in system.B])  # (J, n, m)


def input_spread(system: LPVSystem, B_common: ArrayLike | None = None) -> Polytope:
    """conv_j((B_j - Bbar) U): what the varying input matrix adds to the disturbance when the
    common ``B_common`` (default: the entrywise mid-range of the B_j) is used in its place.

    U is bounded (LPVSystem requires it), so the spread is too.

    Raises
    ------
    DimensionError
        When ``B_common`` has the wrong shape or is not finite.
    """
    Bs = _vertex_inputs(system)
    Bbar = _common_matrix(Bs, B_common)
    Uv = system.U.vertices  # (k, m)
    points = np.vstack([Uv @ (Bj - Bbar).T for Bj in Bs])
    return Polytope.from_vertices(points) if np.any(points) else \
        Polytope.box(np.zeros(system.nx), np.zeros(system.nx))


def _common_matrix(Bs: np.ndarray, B_common: ArrayLike | None) -> np.ndarray:
    if B_common is None:
        return 0.5 * (Bs.max(axis=0) + Bs.min(axis=0))
    Bbar = np.asarray(B_common, dtype=float)
    if Bbar.shape != Bs.shape[1:] or not np.all(np.isfinite(Bbar)):
        raise DimensionError(f"B_common must be a finite ({Bs.shape[1]}, {Bs.shape[2]}) matrix; "
                             f"got shape {Bbar.shape}")
    return Bbar


def with_common_input(system: LPVSystem, B_common: ArrayLike | None = None) -> LPVSystem:
    """The LPV system (A_j, Bbar, C_j, X, U, W ⊕ conv_j((B_j - Bbar) U), V): a design model for
    :meth:`tubempc.scheduled.ScheduledTubeMPC.design` whose designs hold for ``system`` (module
    notes). The plant to simulate stays ``system``.

    Parameters
    ----------
    system:
        Any LPV system; B may vary with lambda (if it does not, the system is
        returned with W unchanged up to a zero-width sum).
    B_common:
        The common input matrix, (n, m); default the entrywise mid-range of the B_j, which
        makes every entry's spread symmetric and as small as one matrix can make it.
    """
    Bs = _vertex_inputs(system)
    Bbar = _common_matrix(Bs, B_common)
    W = system.W + input_spread(system, Bbar)
    return LPVSystem(list(system.A), [Bbar] * system.n_vertices, list(system.C), X=system.X,
                     U=system.U, W=W.minimal(), V=system.V, nominal=system.nominal_weights)
