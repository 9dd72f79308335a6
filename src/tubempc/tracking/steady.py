"""The steady-state manifold of the nominal model and the admissible steady states.

Limon, Alvarado, Alamo and Camacho (2008), "MPC for tracking piecewise constant references for
constrained linear systems", Automatica 44:2382-2387, section 3: the steady states of
x+ = Abar x + Bbar u are the null space of [Abar - I, Bbar]; with a basis M_theta of it,
(xs, us) = M_theta theta. docs/theory.md ("Tracking") says why the *nominal* manifold is the
right one for the tube design and what the LPV mismatch does at a steady state xs != 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubempc._validation import as_matrix
from tubempc.errors import DimensionError, EmptySetError
from tubempc.sets import Polytope
from tubempc.tolerances import RANK_REL_TOL

__all__ = ["SteadyStateMap", "steady_state_map", "admissible_steady_states"]


@dataclass(frozen=True)
class SteadyStateMap:
    """(xs, us) = (Mx theta, Mu theta): every steady state of the nominal model.

    Attributes
    ----------
    Mx, Mu : ndarray
        (nx, ntheta) and (nu, ntheta).
    tracked : ndarray
        E (nr, nx): the tracked outputs y_r = E x.
    G : ndarray
        E Mx (nr, ntheta), of full column rank: the steady-state output of theta. When
        ntheta = nr the basis is chosen so that G = I, i.e. theta *is* the steady output.
    """

    Mx: np.ndarray
    Mu: np.ndarray
    tracked: np.ndarray
    G: np.ndarray

    @property
    def n_theta(self) -> int:
        return int(self.Mx.shape[1])

    @property
    def n_reference(self) -> int:
        return int(self.tracked.shape[0])

    def state(self, theta: np.ndarray) -> np.ndarray:
        """xs = Mx theta."""
        return self.Mx @ np.asarray(theta, dtype=float).reshape(self.n_theta)

    def input(self, theta: np.ndarray) -> np.ndarray:
        """us = Mu theta."""
        return self.Mu @ np.asarray(theta, dtype=float).reshape(self.n_theta)


def steady_state_map(A_nominal: np.ndarray, B_nominal: np.ndarray,
                     tracked: object) -> SteadyStateMap:
    """The steady-state manifold of (Abar, Bbar) parametrised for the tracked outputs E x.

    Parameters
    ----------
    A_nominal, B_nominal:
        The nominal model.
    tracked:
        E, shape (nr, nx): the outputs the reference r applies to.

    Raises
    ------
    DimensionError
        E has the wrong width, or E Mx is not of full column rank: then two different steady
        states give the same tracked output and the offset cost ||E Mx theta - r||_T cannot
        single out one of them (track more outputs).
    """
    A = np.asarray(A_nominal, dtype=float)
    B = np.asarray(B_nominal, dtype=float)
    nx, nu = B.shape
    E = as_matrix(np.atleast_2d(np.asarray(tracked, dtype=float)), "tracked", (None, nx))
    _, s, Vt = np.linalg.svd(np.hstack([A - np.eye(nx), B]))
    rank = int(np.sum(s > RANK_REL_TOL * max(1.0, s[0]))) if s.size else 0
    M = Vt[rank:].T  # orthonormal basis of the null space, (nx + nu, ntheta)
    Mx, Mu = M[:nx], M[nx:]
    G = E @ Mx
    sv = np.linalg.svd(G, compute_uv=False)
    if G.shape[1] == 0 or sv.size < G.shape[1] or sv[-1] <= RANK_REL_TOL * max(1.0, sv[0]):
        raise DimensionError(
            f"tracked (shape {E.shape}) must determine the steady state: E Mx has shape "
            f"{G.shape} and singular values {np.array2string(sv, precision=3)}, so different "
            f"steady states of the nominal model give the same tracked output; track more "
            "outputs")
    if G.shape[0] == G.shape[1]:
        Ginv = np.linalg.inv(G)
        Mx, Mu, G = Mx @ Ginv, Mu @ Ginv, np.eye(G.shape[0])
    # Entries at round-off level (1e-16 from the SVD) are zeroed: they would otherwise make a
    # steady state look as if it moved states that the manifold leaves at rest.
    scale = max(1.0, float(np.max(np.abs(np.vstack([Mx, Mu])))))
    Mx = np.where(np.abs(Mx) <= RANK_REL_TOL * scale, 0.0, Mx)
    Mu = np.where(np.abs(Mu) <= RANK_REL_TOL * scale, 0.0, Mu)
    E = E.copy()
    G = E @ Mx
    if G.shape[0] != G.shape[1]:
        # orient each basis vector so that its largest tracked component is positive
        sign = np.sign(G[np.argmax(np.abs(G), axis=0), np.arange(G.shape[1])])
        Mx, Mu, G = Mx * sign, Mu * sign, G * sign
    for a in (Mx, Mu, E, G):
        a.setflags(write=False)
    return SteadyStateMap(Mx=Mx, Mu=Mu, tracked=E, G=G)


def admissible_steady_states(ss: SteadyStateMap, state_region: Polytope,
                             input_region: Polytope, delta: Polytope, K_f: np.ndarray,
                             slack: float) -> Polytope:
    """Theta_s = {theta : Mx theta ⊕ Delta ⊆ Xbar_N, Mu theta ⊕ K_f Delta ⊆ Ubar_N}, each
    normalised row tightened by ``slack`` more (docs/theory.md, "Tracking": the terminal set
    for tracking is Omega = {(x, theta) : x - Mx theta in Delta, theta in Theta_s}).

    Raises
    ------
    EmptySetError
        No steady state fits: Delta (the terminal fraction) or the tubes are too large.
    """
    Ax, bx = state_region.normalised
    Au, bu = input_region.normalised
    hx = delta.support(Ax) if Ax.shape[0] else np.zeros(0)
    hu = delta.support(Au @ K_f) if Au.shape[0] else np.zeros(0)
    H = np.vstack([Ax @ ss.Mx, Au @ ss.Mu])
    h = np.concatenate([bx - hx, bu - hu]) - slack
    keep = np.linalg.norm(H, axis=1) > RANK_REL_TOL
    if np.any(h[~keep] < 0):
        raise EmptySetError("no steady state of the nominal model fits the stage-N sets with "
                            "the terminal set for tracking around it (a row independent of "
                            f"theta has slack {float(np.min(h[~keep])):.3g}); use a smaller "
                            "terminal_fraction")
    theta_set = Polytope(H[keep], h[keep])
    if theta_set.is_empty:
        raise EmptySetError("the admissible steady states Theta_s are empty: no nominal steady "
                            "state (xs, us) leaves room for the terminal set for tracking "
                            "inside Xbar_N x Ubar_N; use a smaller terminal_fraction")
    if not theta_set.is_bounded:
        raise DimensionError("the admissible steady states Theta_s are unbounded (Xbar_N and "
                             "Ubar_N must be bounded)")
    return theta_set
