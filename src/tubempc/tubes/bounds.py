"""An upper bound no design can beat: the maximal robust control invariant set.

:func:`maximal_rci_outer` computes an *outer* approximation of the maximal robust control
invariant (RCI) set of the LPV system with *state feedback* and a control that may depend on
the measured scheduling weights; :func:`tubempc.tubes.quality.design_quality` compares a
design's domain of attraction with it (issue 12, "say how good the design is").

The iteration is the classical backward reachability recursion for the maximal robust
controlled invariant set (Bertsekas 1972, "Infinite-time reachability of state-space regions by
using feedback control", IEEE TAC 17(5):604-613; Blanchini 1999, "Set invariance in control",
Automatica 35(11):1747-1767, sec. 4; Kerrigan 2000, PhD thesis, Cambridge, ch. 2-3):

    C_0 = X,   C_{k+1} = X ∩ ⋂_j {x : ∃ u ∈ U : A_j x + B_j u ∈ C_k ⊖ W}.

Each Pre set is the projection onto x of the lifted polytope
``{(x, u) : x ∈ C_k, u ∈ U, A_j x + B_j u ∈ C_k ⊖ W}``, computed exactly by vertex enumeration
(qhull) and a convex hull of the projected vertices: practical for 2 to 4 states and 1 or 2
inputs (lifted dimension <= 6). In 3-4 states the exact iterates of LPV systems grow to
thousands of vertices; above RCI_MAX_VERTICES an iterate is replaced by an outer approximation
from its own support function, so every iterate remains an upper bound.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from tubempc.errors import DimensionError, SolverError
from tubempc.sets import Polytope
from tubempc.sets._lp import INFEASIBLE, solve_lp
from tubempc.systems import LPVSystem
from tubempc.tolerances import (
    CHEBYSHEV_DEGENERATE_TOL,
    RCI_COARSEN_ANGLE,
    RCI_COARSEN_ANGLE_STEP,
    RCI_CONVERGENCE_TOL,
    RCI_JOGGLE_MERGE,
    RCI_MAX_VERTICES,
    RCI_OUTWARD_TOL,
    RCI_VOLUME_STALL,
)

__all__ = ["RCIBound", "maximal_rci_outer", "set_volume", "DEFAULT_MAX_ITER", "BoundingBox"]

#: A box bounding the search: a bounded Polytope, or a pair (lb, ub) of (n,) arrays or of
#: scalars (the same bound on every state).
BoundingBox = Polytope | tuple[ArrayLike, ArrayLike]

#: Default cap on the iterations of :func:`maximal_rci_outer`. The recursion converges
#: linearly (geometrically, at the contraction rate of the best controller); 2-state systems of
#: the library stall within this many steps at the default tolerance.
DEFAULT_MAX_ITER: int = 60

def set_volume(P: Polytope) -> float:
    """Volume (area in 2-D, length in 1-D) of a polytope: 0 for empty or flat sets, ``inf`` for
    unbounded ones (qhull, through :attr:`Polytope.volume`).

    Raises
    ------
    DimensionError
        If ``P`` is not a Polytope.
    """
    if not isinstance(P, Polytope):
        raise DimensionError(f"P must be a Polytope; got {type(P).__name__}")
    if P.is_empty:
        return 0.0
    if not P.is_bounded:
        return math.inf
    try:
        return float(P.volume)
    except (SolverError, QhullError):  # degenerate 4-D point sets: joggled hull (~1e-10)
        return float(ConvexHull(P.vertices, qhull_options="QJ").volume)


# eq=False: Polytope fields have identity semantics
@dataclass(frozen=True, eq=False)
class RCIBound:
    """Outer approximation of the maximal robust control invariant set (immutable).

    Attributes
    ----------
    set:
        The returned iterate C_k. It contains the maximal RCI set whether or not the iteration
        converged, so it is always a valid upper bound; it may be empty (then no controller can
        keep the constraints from any state) or unbounded (X unbounded and no bounding box).
    iterations:
        k, the index of the returned iterate (0 when X itself is returned). When the
        recursion did not converge, the iterate of smallest volume is returned (every iterate
        is an upper bound).
    converged:
        True when ``C_{k-1} ⊆ C_k`` held up to ``tol`` times the size of X, i.e. the recursion
        stalled: C_k is then (up to that tolerance) robust control invariant itself and equals
        the maximal RCI set up to ``residual / (1 - rate)`` for a linear rate. False means
        ``max_iter`` or ``time_limit`` was reached (or X is unbounded): the set is still an
        upper bound, only a looser one. Once iterates have been simplified (``coarsening`` >
        0) the test is instead a volume decrease below RCI_VOLUME_STALL in one step.
    volume:
        Volume of ``set`` (0 when empty or flat, ``inf`` when unbounded).
    residual:
        The last stall measure: how far (normalised rows, absolute) C_{k-1} sticks out of C_k.
    coarsening:
        The largest outward step of the vertex-count control (``max_vertices``), on normalised
        rows: 0 when every iterate is exact. The bound stays outer either way; a positive value
        says by about how much it may be looser than the exact recursion.
    note:
        Why the iteration stopped early (time limit, qhull failure), if it did.
    bounding_box:
        The box intersected with X (None when X was used as given). With a box B, the result
        bounds the maximal RCI set of X ∩ B: every controller whose states stay in B (every
        tube design does: its states stay in the union of Xbar_i + Sb_i + St_i).
    """

    set: Polytope
    iterations: int
    converged: bool
    volume: float
    residual: float
    bounding_box: Polytope | None = None
    coarsening: float = 0.0
    note: str | None = None

    @property
    def is_bounded(self) -> bool:
        """False when X was unbounded and no bounding box was given (volume inf)."""
        return bool(self.set.is_bounded)


def _as_polytope(P: object, name: str, n: int) -> Polytope:
    if isinstance(P, Polytope):
        Q = P
    elif hasattr(P, "A") and hasattr(P, "b"):
        Q = Polytope(P.A, P.b)
    else:
        raise DimensionError(f"{name} must be a Polytope; got {type(P).__name__}")
    if Q.dim != n:
        raise DimensionError(f"{name} lives in R^{Q.dim} but the system has {n} states")
    return Q


def _check_box(box: BoundingBox | None, n: int) -> Polytope | None:
    if box is None:
        return None
    if isinstance(box, Polytope):
        if box.dim != n:
            raise DimensionError(f"bounding_box lives in R^{box.dim} but the system has {n} "
                                 "states")
        if not box.is_bounded or box.is_empty:
            raise DimensionError("bounding_box must be a non-empty bounded Polytope")
        return box
    try:
        lb, ub = box
    except (TypeError, ValueError) as exc:
        raise DimensionError("bounding_box must be a Polytope or a pair (lb, ub) of "
                             f"({n},) arrays; got {type(box).__name__}") from exc
    B = Polytope.box(lb, ub) if np.ndim(lb) else Polytope.box(np.full(n, float(lb)),
                                                                  np.full(n, float(ub)))
    if B.dim != n:
        raise DimensionError(f"bounding_box bounds have shape ({B.dim},) but the system has "
                             f"{n} states")
    if B.is_empty:
        raise DimensionError("bounding_box is empty (some lb > ub)")
    return B


def _vertices(P: Polytope) -> np.ndarray:
    """Vertices of a non-empty bounded P; on a qhull topology error (degenerate vertices of the
    lifted sets in 5-6 dimensions) retried with joggled input (qhull ``QJ``: coordinates move by
    ~1e-11 relative, covered by RCI_OUTWARD_TOL)."""
    try:
        return P.vertices
    except SolverError:
        centre, radius = P.chebyshev()
        if radius <= CHEBYSHEV_DEGENERATE_TOL:
            raise
        A, b = P.normalised
        try:
            hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), centre,
                                       qhull_options="QJ")
        except QhullError as exc:
            raise SolverError(f"qhull failed on a polytope in R^{P.dim} with {A.shape[0]} "
                              f"rows even with joggle: {str(exc).splitlines()[0]}",
                              solver="qhull", status="QhullError") from exc
        V = hs.intersections
        return V[np.all(np.isfinite(V), axis=1)]


def _hull(V: np.ndarray, slack: float) -> Polytope:
    """conv(V) in irredundant H-representation, every row moved outward by ``slack``; a qhull
    topology error is retried with joggle (``QJ``), whose facets are then only ~1e-11 off."""
    try:
        P = Polytope.from_vertices(V)
    except SolverError:
        try:
            hull = ConvexHull(V, qhull_options="QJ")
        except QhullError as exc:
            raise SolverError(f"qhull failed to build the hull of {V.shape[0]} points in "
                              f"R^{V.shape[1]} even with joggle: {str(exc).splitlines()[0]}",
                              solver="qhull", status="QhullError") from exc
        G, g = hull.equations[:, :-1], -hull.equations[:, -1]
        G = G / np.linalg.norm(G, axis=1)[:, None]
        # one row per facet (the joggled triangulation splits facets into near-copies), each
        # pushed out to the support of the true points: conv(V) is inside
        _, keep = np.unique(np.round(G / RCI_JOGGLE_MERGE), axis=0, return_index=True)
        G = G[np.sort(keep)]
        g = np.max(G @ V.T, axis=1)
        verts = V[np.sort(hull.vertices)]
        verts.setflags(write=False)
        return Polytope._make(G, g + slack, bounded=True, empty=False, vertices=verts)
    if slack == 0.0:
        return P
    A, b = P.normalised
    return Polytope._make(A, b + slack, bounded=True)


def _bounded(H: np.ndarray, h: np.ndarray) -> Polytope | None:
    """The bounded polyhedron ``{z : H z <= h}`` with its Chebyshev centre found by one LP
    (seeded into the cache, so emptiness and the interior point cost no further LP); None
    when it is empty."""
    P = Polytope._make(H, h, bounded=True)
    An, bn = P.normalised
    n = H.shape[1]
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = solve_lp(c, np.hstack([An, np.ones((An.shape[0], 1))]), bn,
                   bounds=[(None, None)] * n + [(0.0, None)])
    if res.status == INFEASIBLE:
        return None
    centre = np.array(res.x[:n], dtype=float)
    centre.setflags(write=False)
    return Polytope._make(H, h, bounded=True, empty=False,
                          cheb=(centre, max(0.0, float(res.x[-1]))))


def _hull_of_bounded(H: np.ndarray, h: np.ndarray, slack: float = 0.0) -> Polytope:
    """Irredundant form of the *bounded* polyhedron ``{z : H z <= h}`` (empty allowed), as the
    convex hull of its vertices: qhull's facets are exactly the irredundant rows. Two LPs
    (emptiness, Chebyshev centre) and two qhull calls; boundedness is known from the caller."""
    P = _bounded(H, h)
    if P is None:
        return Polytope.empty(H.shape[1])
    return _hull(_vertices(P), slack)


def _pre(A: np.ndarray, B: np.ndarray, C: Polytope, T: Polytope, U: Polytope,
         slack: float) -> Polytope:
    """``{x in C : exists u in U, A x + B u in T}`` by projecting the lifted (x, u) polytope
    onto x (its vertices, then their convex hull).

    C and U are bounded, so the lifted set is bounded whatever A is (singular A included).
    """
    n, m = A.shape[0], B.shape[1]
    Ca, Cb = C.normalised
    Ua, Ub = U.normalised
    Ta, Tb = T.normalised
    H = np.vstack([np.hstack([Ca, np.zeros((Ca.shape[0], m))]),
                   np.hstack([np.zeros((Ua.shape[0], n)), Ua]),
                   np.hstack([Ta @ A, Ta @ B])])
    h = np.concatenate([Cb, Ub, Tb])
    lifted = _bounded(H, h)
    if lifted is None:
        return Polytope.empty(n)
    return _hull(_vertices(lifted)[:, :n], slack)


def _coarsen(P: Polytope, max_vertices: int) -> Polytope:
    """An outer approximation of P (bounded, full-dimensional) with at most about
    ``max_vertices`` vertices, from its own support function.

    P's facet normals are clustered greedily by angle (facets touching more vertices first, so
    large facets are kept as they are); each cluster keeps one normal d with offset h_P(d), and
    the 2n axis directions with P's bounding box are added. ``{x : d'x <= h_P(d)}`` over any
    set of directions contains P, so the result is an outer approximation (Kerrigan 2000, sec.
    3.4, support-function outer bounds); the angle grows by RCI_COARSEN_ANGLE_STEP until the
    vertex count fits.
    """
    A, b = P.normalised
    V = P.vertices
    n = P.dim
    scale = float(max(1.0, np.max(np.abs(V))))
    tight = np.sum(np.abs(A @ V.T - b[:, None]) <= 1e-9 * scale, axis=1)
    order = np.argsort(-tight, kind="stable")
    eye = np.vstack([np.eye(n), -np.eye(n)])
    angle = RCI_COARSEN_ANGLE
    best = P
    while angle < math.pi / 2:
        c = math.cos(angle)
        reps = np.empty((A.shape[0], n))
        r = 0
        for i in order:
            if r == 0 or float(np.max(reps[:r] @ A[i])) < c:
                reps[r] = A[i]
                r += 1
        D = np.vstack([reps[:r], eye])
        h = np.max(D @ V.T, axis=1)
        Q = _hull(_vertices(Polytope._make(D, h, bounded=True)), 0.0)
        best = Q
        if Q.vertices.shape[0] <= max_vertices:
            break
        angle *= RCI_COARSEN_ANGLE_STEP
    return best


def _stall(C: Polytope, nxt: Polytope) -> float:
    """How far C sticks out of nxt (⊆ C): max over C's vertices and nxt's normalised rows of
    ``a'v - b`` (exact for polytopes; no LP)."""
    A, b = nxt.normalised
    V = C.vertices
    if V.shape[0] == 0 or A.shape[0] == 0:
        return 0.0
    return max(0.0, float(np.max(V @ A.T - b[None, :])))


def maximal_rci_outer(system: LPVSystem, *, max_iter: int = DEFAULT_MAX_ITER,
                      tol: float = RCI_CONVERGENCE_TOL,
                      bounding_box: BoundingBox | None = None,
                      max_vertices: int | None = RCI_MAX_VERTICES,
                      time_limit: float | None = None,
                      progress: Callable[..., None] | None = None) -> RCIBound:
    """Outer approximation of the maximal robust control invariant set, state feedback.

    The state x is known (so V plays no role), W and the parameter simplex are those of
    ``system``, and the scheduling weights lam are measured before u is chosen. The recursion
    (Bertsekas 1972; Blanchini 1999, sec. 4; Kerrigan 2000, Algorithm 2.1) is

        C_0 = X,   C_{k+1} = X ∩ ⋂_j {x : ∃ u ∈ U : A_j x + B_j u ∈ C_k ⊖ W},

    the Pre set taken vertex by vertex (u may differ per vertex j). By induction C_{k+1} ⊆ C_k,
    so each step is computed as ``C_k ∩ ⋂_j Pre_j(C_k)``, which keeps the lifted polytopes
    bounded (and gives the same set).

    Why this bounds every design
    ----------------------------
    *Every iterate is an upper bound.* Let S ⊆ X be any set from which some controller keeps
    x in X for every admissible lam, w sequence. Then S ⊆ C_0 = X, and if S ⊆ C_k, every x in
    S has, for every vertex j (lam = e_j is admissible), an input u_j in U with
    ``A_j x + B_j u_j + w`` in S ⊆ C_k for all w in W, so x ∈ C_{k+1}. By induction S ⊆ C_k for
    every k: stopping early (``converged`` False) still returns a valid, only looser, bound.

    *lam-dependent u gives the largest set.* A controller that does not use lam (or uses one u
    for every lam) must find one u with ``A_j x + B_j u ∈ C ⊖ W`` for all j at once; asking only
    for one u_j per vertex is a weaker requirement, so its Pre set contains every one-u Pre set,
    and by monotonicity of the recursion its fixed point contains theirs. Any design family,
    the constant-gain tubes, the lam-scheduled tubes (docs/theory.md, scheduled tubes) or any causal
    output-feedback law, keeps the true state safe only from states in the maximal RCI set of
    *some* lam-aware state-feedback controller (output feedback with v = 0 is one); hence its
    domain of attraction lies inside this bound. With B constant the vertex condition is also
    sufficient (u = sum_j lam_j u_j reaches the convex target for every lam), so the bound is
    then the maximal RCI set itself; with B(lam) varying it may be strictly larger (convex
    combinations of per-vertex inputs are not admissible, docs/theory.md), still an upper bound.

    Parameters
    ----------
    system:
        The LPV system (X, U, W and the vertices (A_j, B_j); C, V unused).
    max_iter:
        Positive cap on the Pre steps.
    tol:
        Convergence: stop when C_k sticks out of C_{k+1} by at most ``tol`` times the size of X
        (largest |coordinate| of its bounding box) on every normalised row of C_{k+1}.
    bounding_box:
        None, a bounded Polytope or a pair (lb, ub) intersected with X. Needed to compute a
        finite bound when X is unbounded (the CSTR of case 1.2 bounds its states only from
        above); the result then bounds controllers whose states stay inside the box. Without a
        box an unbounded X is returned as is (``converged`` False, ``volume`` inf).
    max_vertices:
        Vertex-count control (default RCI_MAX_VERTICES; None: exact iterates). An iterate with
        more vertices is replaced by an outer approximation from its own support function
        (facet normals clustered by angle), so every iterate stays an upper bound; the
        ``coarsening`` field says how far it stuck out. Only 3-4 state systems need it.
    time_limit:
        Seconds after which the recursion stops (``converged`` False, ``note`` says so); the
        last bound is valid, only looser.
    progress:
        Called after every step as ``progress(iteration=k, vertices=v, volume=vol)``.

    Returns
    -------
    RCIBound

    Raises
    ------
    DimensionError
        If ``system`` is not an LPVSystem, ``max_iter`` is not a positive integer, ``tol`` not
        positive, or ``bounding_box`` is malformed.
    """
    if not isinstance(system, LPVSystem):
        raise DimensionError(f"system must be an LPVSystem; got {type(system).__name__}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) \
            or max_iter < 1:
        raise DimensionError(f"max_iter must be a positive integer; got {max_iter!r}")
    try:
        tol = float(tol)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"tol must be a positive number; got {tol!r}") from exc
    if not (math.isfinite(tol) and tol > 0.0):
        raise DimensionError(f"tol must be a positive finite number; got {tol!r}")
    if progress is not None and not callable(progress):
        raise DimensionError(f"progress must be callable or None; got {type(progress).__name__}")
    n = system.nx
    X = _as_polytope(system.X, "system.X", n)
    U = _as_polytope(system.U, "system.U", system.nu)
    W = _as_polytope(system.W, "system.W", n)
    box = _check_box(bounding_box, n)
    if box is not None:
        X = X & box
    if X.is_empty:
        return RCIBound(set=Polytope.empty(n), iterations=0, converged=True, volume=0.0,
                        residual=0.0, bounding_box=box)
    if not X.is_bounded:
        return RCIBound(set=X, iterations=0, converged=False, volume=math.inf,
                        residual=math.inf, bounding_box=box)
    lb, ub = X.bounding_box()
    scale = float(max(1.0, np.max(np.abs(np.concatenate([lb, ub])))))
    slack = RCI_OUTWARD_TOL * scale
    C = _hull_of_bounded(*X.normalised)
    start = time.perf_counter()
    best = (set_volume(C), C, 0)  # every iterate is an upper bound: keep the smallest
    residual = math.inf
    converged = False
    coarsening = 0.0
    note = None
    last_volume = math.inf
    k = 0
    for k in range(1, int(max_iter) + 1):
        try:
            nxt = _step(system, C, W, U, slack)
        except SolverError as exc:  # qhull gave up even with joggle: keep the last bound
            note = f"stopped at step {k}: {exc}"
            k -= 1
            break
        if nxt.is_empty:
            if progress is not None:
                progress(iteration=k, vertices=0, volume=0.0)
            return RCIBound(set=Polytope.empty(n), iterations=k, converged=True, volume=0.0,
                            residual=0.0, bounding_box=box)
        residual = _stall(C, nxt)  # how much this Pre step cut from C_{k-1}
        if max_vertices is not None and nxt.vertices.shape[0] > max_vertices:
            coarse = _coarsen(nxt, max_vertices)
            coarsening = max(coarsening, _stall(coarse, nxt))  # how far it sticks out
            nxt = coarse
        C = nxt
        volume = set_volume(C)
        if volume <= best[0]:
            best = (volume, C, k)
        if progress is not None:
            progress(iteration=k, vertices=_n_vertices(C), volume=volume)
        # stalled: the exact step cut at most tol; once the iterates are simplified (they then
        # jitter by the simplification), the volume no longer shrinks by RCI_VOLUME_STALL
        if residual <= tol * scale or (coarsening > 0.0 and 0.0 <= last_volume - volume
                                       <= RCI_VOLUME_STALL * volume):
            converged = True
            break
        last_volume = volume
        if time_limit is not None and time.perf_counter() - start > time_limit:
            note = f"stopped by time_limit={time_limit:g} s after step {k}"
            break
    volume, C, k_best = best
    if k_best != k and not converged:
        note = (note + "; " if note else "") + f"the smallest iterate (step {k_best}) is returned"
    return RCIBound(set=C, iterations=k if converged else k_best, converged=converged,
                    volume=volume, residual=residual, bounding_box=box, coarsening=coarsening,
                    note=note)


def _step(system: LPVSystem, C: Polytope, W: Polytope, U: Polytope, slack: float) -> Polytope:
    """``C ∩ ⋂_j Pre_j(C ⊖ W)`` (each Pre moved outward by ``slack``), irredundant."""
    n = system.nx
    T = C - W
    if T.is_empty:
        return Polytope.empty(n)
    rows, offs = [], []
    for j in range(system.n_vertices):
        P = _pre(system.A[j], system.B[j], C, T, U, slack)
        if P.is_empty:
            return Polytope.empty(n)
        rows.append(P.normalised[0])
        offs.append(P.normalised[1])
    Ca, Cb = C.normalised  # never beyond C_k
    return _hull_of_bounded(np.vstack(rows + [Ca]), np.concatenate(offs + [Cb]))


def _n_vertices(P: Polytope) -> int:
    return 0 if P.is_empty else int(P.vertices.shape[0])
