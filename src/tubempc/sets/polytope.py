"""The :class:`Polytope`: an immutable convex polyhedron in H-representation.

The H-representation ``{x : A x <= b}`` is the truth. Vertices are computed lazily (qhull) and
cached; the cache is an implementation detail and the object stays logically immutable: every
operation returns a new object and never touches its operands.

Bounded / unbounded policy
--------------------------
Polyhedra may be unbounded (a state constraint ``x2 <= 3``) and the H-representation operations
work for them: intersection, preimage, Pontryagin difference, translation, scaling, invertible
linear maps, support functions in bounded directions, containment. Operations that need the
vertices (``vertices``, ``volume``, Minkowski sum, general linear images, convex hull, ``sample``,
``plot``) raise :class:`~tubempc.errors.UnboundedSetError`. The empty set is a valid Polytope
(``is_empty`` True); operations that need a non-empty set (``support``, ``chebyshev``,
``interior_point``, ``sample``) raise :class:`~tubempc.errors.EmptySetError`.

Lower-dimensional (flat) polytopes, e.g. the image of an interval under a 2x1 matrix, are fully
supported: their H-representation carries the affine hull as pairs of opposite inequalities,
and vertex enumeration reduces them to their affine hull first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_matrix, as_vector
from tubempc._validation import readonly as _readonly
from tubempc.errors import DimensionError, EmptySetError, TubeMPCError, UnboundedSetError
from tubempc.sets import _geometry as geo
from tubempc.sets._lp import INFEASIBLE, UNBOUNDED, solve_lp
from tubempc.tolerances import (
    CHEBYSHEV_DEGENERATE_TOL,
    CONTAINS_TOL,
    RANK_REL_TOL,
    REDUNDANCY_TOL,
    SET_EQUALITY_TOL,
    SUBSET_TOL,
)

__all__ = ["Polytope"]

# Support queries in this many directions or more, on a set of dimension at most
# _VERTEX_SUPPORT_MAX_DIM, are answered from the (cached) vertices instead of one LP each:
# qhull in 2-D/3-D costs about as much as two LPs and is exact to rounding.
_VERTEX_SUPPORT_MIN_DIRECTIONS = 3
_VERTEX_SUPPORT_MAX_DIM = 3
# Largest D @ V' block formed at once by the vertex support (entries; 4e6 floats = 32 MB).
_SUPPORT_BLOCK_ENTRIES = 4_000_000



class Polytope:
    """Convex polyhedron ``{x in R^n : A x <= b}`` (immutable).

    Parameters
    ----------
    A:
        Constraint matrix, shape (m, n); m = 0 is the whole space R^n.
    b:
        Right-hand side, shape (m,).

    Raises
    ------
    DimensionError
        If A is not 2-D, b does not match A's rows, or either holds NaN/Inf.

    Notes
    -----
    ``A`` and ``b`` are stored as given (read-only copies); operations work on a normalised
    copy (unit rows, zero rows dropped, duplicate rows merged).
    """

    # numpy must hand `M @ P` (M an ndarray) to __rmatmul__ instead of broadcasting over P.
    __array_ufunc__ = None
    __slots__ = ("_A", "_b", "_An", "_bn", "_trivially_empty", "_cache")

    def __init__(self, A: ArrayLike, b: ArrayLike) -> None:
        A = as_matrix(A, "A")
        b = as_vector(b, "b")
        if b.shape[0] != A.shape[0]:
            raise DimensionError(f"b must have shape ({A.shape[0]},) to match A of shape "
                                 f"{A.shape}; got {b.shape}")
        self._init(A, b)

    def _init(self, A: np.ndarray, b: np.ndarray) -> None:
        set_ = object.__setattr__
        set_(self, "_A", _readonly(A))
        set_(self, "_b", _readonly(b))
        An, bn, infeasible = geo.normalise_rows(A, b)
        set_(self, "_An", _readonly(An))
        set_(self, "_bn", _readonly(bn))
        set_(self, "_trivially_empty", infeasible)
        set_(self, "_cache", {})

    @classmethod
    def _make(cls, A: np.ndarray, b: np.ndarray, **cache: Any) -> Polytope:
        """Build from already-validated arrays (internal), seeding the cache."""
        P = cls.__new__(cls)
        P._init(np.array(A, dtype=float), np.array(b, dtype=float))
        P._cache.update(cache)
        return P

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Polytope is immutable; cannot set {name!r}")

    def __reduce__(self) -> tuple[type, tuple[np.ndarray, np.ndarray]]:
        # copy / deepcopy / pickle rebuild from (A, b); the cache is recomputed lazily
        return (Polytope, (np.array(self._A), np.array(self._b)))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def box(cls, lb: ArrayLike, ub: ArrayLike) -> Polytope:
        """The axis-aligned box ``{x : lb <= x <= ub}``.

        If some ``lb_i > ub_i`` the result is the empty Polytope (``is_empty`` True), not an
        error: callers that need a non-empty set raise.
        """
        lb = as_vector(lb, "lb")
        ub = as_vector(ub, "ub", lb.shape[0])
        n = lb.shape[0]
        A = np.vstack([np.eye(n), -np.eye(n)])
        b = np.concatenate([ub, -lb])
        if np.any(lb > ub):
            return cls._make(A, b, empty=True, bounded=True)
        return cls._make(A, b, box=(_readonly(lb.copy()), _readonly(ub.copy())),
                         empty=False, bounded=True)

    @classmethod
    def from_vertices(cls, V: ArrayLike) -> Polytope:
        """Convex hull of the rows of ``V`` (k, n), k >= 1.

        Lower-dimensional point sets (a segment in R^2, a single point) give a flat Polytope
        whose H-representation holds the affine hull as opposite inequality pairs.
        """
        V = as_matrix(V, "V", allow_empty_rows=False)
        A, b, verts = geo.hrep_from_points(V)
        return cls._make(A, b, vertices=_readonly(verts), empty=False, bounded=True)

    @classmethod
    def full(cls, n: int) -> Polytope:
        """The whole space R^n (no constraints)."""
        n = _check_dim(n)
        return cls._make(np.zeros((0, n)), np.zeros(0), empty=False, bounded=False)

    @classmethod
    def empty(cls, n: int) -> Polytope:
        """The empty set in R^n (the single infeasible row ``0'x <= -1``)."""
        n = _check_dim(n)
        return cls._make(np.zeros((1, n)), -np.ones(1), empty=True, bounded=True)

    # ------------------------------------------------------------------ basic attributes
    @property
    def A(self) -> np.ndarray:
        """Constraint matrix (m, n), as given, read-only."""
        return self._A

    @property
    def b(self) -> np.ndarray:
        """Right-hand side (m,), as given, read-only."""
        return self._b

    @property
    def dim(self) -> int:
        """Dimension n of the ambient space."""
        return int(self._A.shape[1])

    @property
    def n_constraints(self) -> int:
        """Number m of stored constraint rows."""
        return int(self._A.shape[0])

    @property
    def normalised(self) -> tuple[np.ndarray, np.ndarray]:
        """The normalised H-representation ``(An, bn)``: unit rows, zero/duplicate rows merged."""
        return self._An, self._bn

    def __repr__(self) -> str:
        try:
            extra = "empty" if self.is_empty else f"bounded={self.is_bounded}"
        except TubeMPCError:
            extra = "bounded=?"
        return f"Polytope(dim={self.dim}, constraints={self.n_constraints}, {extra})"

    # ------------------------------------------------------------------ emptiness, boundedness
    @property
    def is_empty(self) -> bool:
        """True when no point satisfies ``A x <= b`` (one feasibility LP, cached)."""
        if "empty" not in self._cache:
            if self._trivially_empty:
                val = True
            elif self._An.shape[0] == 0:
                val = False
            else:
                res = solve_lp(np.zeros(self.dim), self._An, self._bn)
                val = res.status == INFEASIBLE
            self._cache["empty"] = val
        return bool(self._cache["empty"])

    @property
    def is_bounded(self) -> bool:
        """True when the set is bounded (the empty set is bounded).

        A non-empty polyhedron is bounded iff its recession cone ``{d : A d <= 0}`` is {0}, i.e.
        iff the rows of A positively span R^n: rank A = n and ``A' y = 0`` for some ``y >= 1``
        (one LP).
        """
        if "bounded" not in self._cache:
            if self.is_empty:
                val = True
            elif self._An.shape[0] <= self.dim or (
                    np.linalg.matrix_rank(self._An, tol=RANK_REL_TOL) < self.dim):
                val = False
            else:
                m = self._An.shape[0]
                res = solve_lp(np.zeros(m), None, None, bounds=(1.0, None),
                               A_eq=self._An.T, b_eq=np.zeros(self.dim))
                val = res.status != INFEASIBLE
            self._cache["bounded"] = val
        return bool(self._cache["bounded"])

    def _require_nonempty(self, what: str) -> None:
        if self.is_empty:
            raise EmptySetError(f"{what} needs a non-empty polytope; this {self!r} is empty")

    def _require_bounded(self, what: str) -> None:
        if not self.is_bounded:
            raise UnboundedSetError(f"{what} needs a bounded polytope; this Polytope in "
                                    f"R^{self.dim} with {self.n_constraints} constraints is "
                                    "unbounded")

    # ------------------------------------------------------------------ support function
    def _support_raw(self, D: np.ndarray) -> np.ndarray:
        """h_P(d) for each row of D (k, n): -inf for the empty set, +inf where unbounded."""
        k = D.shape[0]
        if self.is_empty:
            return np.full(k, -np.inf)
        box = self._cache.get("box")
        if box is not None:
            lb, ub = box
            return np.sum(np.maximum(D * ub, D * lb), axis=1)
        verts = self._cache.get("vertices")
        if verts is None and k >= _VERTEX_SUPPORT_MIN_DIRECTIONS \
                and self.dim <= _VERTEX_SUPPORT_MAX_DIM and self.is_bounded:
            verts = self.vertices
        if verts is not None:
            # in row blocks: D @ V' of many directions and vertices would not fit in memory
            step = max(1, _SUPPORT_BLOCK_ENTRIES // max(1, verts.shape[0]))
            return np.concatenate([np.max(D[i:i + step] @ verts.T, axis=1)
                                   for i in range(0, k, step)]) if k else np.zeros(0)
        return self._support_lp(D)

    def _support_lp(self, D: np.ndarray) -> np.ndarray:
        """h_P(d) by one HiGHS LP per row of D, for a non-empty P (+inf where unbounded)."""
        k = D.shape[0]
        out = np.empty(k)
        for i in range(k):
            d = D[i]
            if not np.any(d):
                out[i] = 0.0
                continue
            res = solve_lp(-d, self._An, self._bn)
            if res.status == UNBOUNDED:
                out[i] = np.inf
            elif res.status == INFEASIBLE:  # cannot happen after is_empty; be honest anyway
                raise EmptySetError("support LP found the polytope infeasible although the "
                                    "feasibility LP did not: the set is numerically empty")
            else:
                out[i] = -res.fun
        return out

    def support(self, D: ArrayLike) -> float | np.ndarray:
        """Support function ``h_P(d) = max_{x in P} d'x``.

        Parameters
        ----------
        D:
            One direction (n,) -> float, or k directions as rows (k, n) -> (k,).

        Raises
        ------
        EmptySetError
            If the polytope is empty.
        UnboundedSetError
            If P is unbounded in one of the directions.
        """
        single = np.ndim(D) <= 1
        Dm = (as_vector(D, "D", self.dim)[None, :] if single
              else as_matrix(D, "D", (None, self.dim)))
        self._require_nonempty("support")
        h = self._support_raw(Dm)
        if np.any(np.isposinf(h)):
            bad = int(np.argmax(np.isposinf(h)))
            raise UnboundedSetError(f"the polytope is unbounded in direction D[{bad}] = "
                                    f"{Dm[bad].tolist()}")
        return float(h[0]) if single else h

    # ------------------------------------------------------------------ centre, interior point
    def chebyshev(self) -> tuple[np.ndarray, float]:
        """Chebyshev centre and radius: the largest ball inside P (one LP).

        Returns ``(centre, inf)`` when P contains arbitrarily large balls (the centre is then a
        point with a unit ball inside). Radius 0 means P is flat (lower-dimensional).

        Raises
        ------
        EmptySetError
            If P is empty.
        """
        if "cheb" not in self._cache:
            self._require_nonempty("chebyshev")
            n = self.dim
            if self._An.shape[0] == 0:
                val = (np.zeros(n), float("inf"))
            elif "box" in self._cache:
                lb, ub = self._cache["box"]
                val = ((lb + ub) / 2.0, float(np.min(ub - lb) / 2.0))
            else:
                A_ub = np.hstack([self._An, np.ones((self._An.shape[0], 1))])
                c = np.zeros(n + 1)
                c[-1] = -1.0
                bounds = [(None, None)] * n + [(0.0, None)]
                res = solve_lp(c, A_ub, self._bn, bounds=bounds)
                if res.status == INFEASIBLE:
                    raise EmptySetError("chebyshev needs a non-empty polytope; the Chebyshev "
                                        "LP is infeasible")
                if res.status == UNBOUNDED:
                    bounds[-1] = (0.0, 1.0)
                    res = solve_lp(c, A_ub, self._bn, bounds=bounds)
                    val = (res.x[:n], float("inf"))
                else:
                    val = (res.x[:n], max(0.0, float(res.x[-1])))
            centre = _readonly(np.array(val[0], dtype=float))
            self._cache["cheb"] = (centre, val[1])
        centre, radius = self._cache["cheb"]
        return centre.copy(), radius

    def interior_point(self) -> np.ndarray:
        """A point of the relative interior of P (the Chebyshev centre, for flat sets that of P
        within its affine hull).

        Raises
        ------
        EmptySetError
            If P is empty.
        """
        centre, radius = self.chebyshev()
        if radius > CHEBYSHEV_DEGENERATE_TOL:
            return centre
        x0, N, reduced = self._affine_reduction()
        if N.shape[1] == 0:
            return x0.copy()
        return x0 + N @ reduced.interior_point()

    def _affine_reduction(self) -> tuple[np.ndarray, np.ndarray, Polytope | None]:
        """Affine hull of a non-empty P: ``(x0, N, Q)`` with ``P = x0 + N Q``, Q full-dim in R^r
        (Q is None when P is a single point, r = 0).

        A row is an implicit equality when P's width along it, ``b_i - min_P a_i'x``, is at most
        CHEBYSHEV_DEGENERATE_TOL (one LP per row: only flat sets come here).
        """
        if "affine" not in self._cache:
            self._require_nonempty("affine hull")
            An, bn = self._An, self._bn
            width = bn + self._support_lp(-An)  # LPs: vertices need this reduction
            imp = width <= CHEBYSHEV_DEGENERATE_TOL
            n = self.dim
            if not np.any(imp):
                val = (np.zeros(n), np.eye(n), self)
            else:
                E, e = An[imp], bn[imp]
                x0 = np.linalg.lstsq(E, e, rcond=None)[0]
                _, s, vt = np.linalg.svd(E)
                rank = int(np.sum(s > RANK_REL_TOL * max(1.0, s[0])))
                N = vt[rank:].T.copy()
                if N.shape[1] == 0:
                    val = (x0, N, None)  # P is the single point x0
                else:
                    Ar, br = An[~imp] @ N, bn[~imp] - An[~imp] @ x0
                    val = (x0, N, Polytope._make(Ar, br, empty=False, bounded=self.is_bounded))
            self._cache["affine"] = val
        return self._cache["affine"]

    # ------------------------------------------------------------------ vertices, volume
    @property
    def vertices(self) -> np.ndarray:
        """Vertices (k, n), read-only and cached; (0, n) for the empty set.

        Full-dimensional sets use qhull's HalfspaceIntersection from the Chebyshev centre; flat
        sets are reduced to their affine hull first.

        Raises
        ------
        UnboundedSetError
            If P is unbounded.
        """
        if "vertices" not in self._cache:
            n = self.dim
            if self.is_empty:
                V = np.zeros((0, n))
            else:
                self._require_bounded("vertices")
                centre, radius = self.chebyshev()
                if radius > CHEBYSHEV_DEGENERATE_TOL:
                    V = geo.vertices_full_dim(self._An, self._bn, centre)
                else:
                    x0, N, reduced = self._affine_reduction()
                    if N.shape[1] == 0:
                        V = x0[None, :].copy()
                    else:
                        V = x0 + reduced.vertices @ N.T
            self._cache["vertices"] = _readonly(V)
        return self._cache["vertices"]

    @property
    def volume(self) -> float:
        """n-dimensional volume (qhull in dimension >= 2); 0 for empty or flat sets.

        Raises
        ------
        UnboundedSetError
            If P is unbounded.
        """
        from scipy.spatial import ConvexHull  # local: only volume needs it here

        if self.is_empty:
            return 0.0
        self._require_bounded("volume")
        if self.chebyshev()[1] <= CHEBYSHEV_DEGENERATE_TOL:
            return 0.0
        V = self.vertices
        if self.dim == 1:
            return float(np.max(V) - np.min(V))
        return float(ConvexHull(V).volume)

    # ------------------------------------------------------------------ redundancy
    def minimal(self) -> Polytope:
        """A new Polytope without redundant rows (the same set).

        Rows are normalised, zero rows dropped (``0 <= b`` with b < 0 makes the set empty),
        duplicates merged, then each remaining row is tested by an LP: row i is removed when
        ``max a_i'x`` over the other rows (and ``a_i'x <= b_i + 1``) is at most
        ``b_i + REDUNDANCY_TOL``; weakly redundant rows (touching P in a lower-dimensional face)
        are removed too. Removal is sequential, which is exact since removing a redundant row
        does not change the set.

        Fast path (bounded, full-dimensional, dimension <= 3): from the vertices, a row is kept
        iff the vertices on it (within ``REDUNDANCY_TOL`` relative to the set's scale) span a
        facet, i.e. have affine rank n - 1; no LP.
        """
        n = self.dim
        if self.is_empty:
            return Polytope.empty(n)
        An, bn = self._An, self._bn
        cache = {k: v for k, v in self._cache.items() if k in ("empty", "bounded", "vertices",
                                                                "box", "cheb")}
        if (n <= _VERTEX_SUPPORT_MAX_DIM and self.is_bounded
                and self.chebyshev()[1] > CHEBYSHEV_DEGENERATE_TOL):
            keep = self._facet_rows(self.vertices)
            return Polytope._make(An[keep], bn[keep], **cache)
        keep = np.ones(An.shape[0], dtype=bool)
        for i in range(An.shape[0]):
            keep[i] = False
            A_ub = np.vstack([An[keep], An[i:i + 1]])
            b_ub = np.concatenate([bn[keep], [bn[i] + 1.0]])
            res = solve_lp(-An[i], A_ub, b_ub)
            if res.status == INFEASIBLE:
                raise EmptySetError("minimal: the polytope became infeasible while removing "
                                    "redundant rows (numerically empty set)")
            keep[i] = not (-res.fun <= bn[i] + REDUNDANCY_TOL)
        return Polytope._make(An[keep], bn[keep], **cache)

    def _facet_rows(self, V: np.ndarray) -> np.ndarray:
        """Rows of the normalised H-rep whose tight vertices span a facet (full-dim P)."""
        n = self.dim
        scale = float(max(1.0, np.max(np.abs(V))))
        tight = np.abs(self._An @ V.T - self._bn[:, None]) <= REDUNDANCY_TOL * scale
        keep = np.zeros(self._An.shape[0], dtype=bool)
        for i in range(self._An.shape[0]):
            Vi = V[tight[i]]
            if Vi.shape[0] < n:
                continue
            keep[i] = n == 1 or np.linalg.matrix_rank(Vi[1:] - Vi[0],
                                                      tol=RANK_REL_TOL * scale) >= n - 1
        return keep

    # ------------------------------------------------------------------ membership, inclusion
    def contains(self, x: ArrayLike) -> bool:
        """``a_i'x <= b_i + CONTAINS_TOL`` for every normalised row (``x in P``)."""
        x = as_vector(x, "x", self.dim)
        if self._trivially_empty:
            return False
        return bool(np.all(self._An @ x <= self._bn + CONTAINS_TOL))

    def __contains__(self, x: ArrayLike) -> bool:
        return self.contains(x)

    def contains_points(self, X: ArrayLike) -> np.ndarray:
        """Vectorised :meth:`contains` for the rows of X (k, n): bool array (k,)."""
        X = as_matrix(X, "X", (None, self.dim))
        if self._trivially_empty:
            return np.zeros(X.shape[0], dtype=bool)
        return np.all(X @ self._An.T <= self._bn + CONTAINS_TOL, axis=1)

    def subset_margin(self, Q: Polytope) -> float:
        """``min_i (b_i - h_P(a_i))`` over Q's normalised rows: >= 0 iff P ⊆ Q.

        ``+inf`` when P is empty or Q has no rows, ``-inf`` when P is unbounded in a direction Q
        constrains (or Q is empty and P is not).
        """
        Q = _check_same_dim(self, Q, "Q")
        if self.is_empty:
            return float("inf")
        if Q._trivially_empty:
            return float("-inf")
        if Q._An.shape[0] == 0:
            return float("inf")
        return float(np.min(Q._bn - self._support_raw(Q._An)))

    def __le__(self, Q: Polytope) -> bool:
        if not isinstance(Q, Polytope):
            return NotImplemented
        return self.subset_margin(Q) >= -SUBSET_TOL

    def __ge__(self, Q: Polytope) -> bool:
        if not isinstance(Q, Polytope):
            return NotImplemented
        return Q.subset_margin(self) >= -SUBSET_TOL

    def equals(self, Q: Polytope, tol: float = SET_EQUALITY_TOL) -> bool:
        """Mutual containment with slack ``tol`` (on normalised rows)."""
        Q = _check_same_dim(self, Q, "Q")
        return self.subset_margin(Q) >= -tol and Q.subset_margin(self) >= -tol

    # ------------------------------------------------------------------ boxes and samples
    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest box ``(lb, ub)`` containing P; entries are +-inf where P is unbounded.

        Raises
        ------
        EmptySetError
            If P is empty.
        """
        self._require_nonempty("bounding_box")
        if "box" in self._cache:
            lb, ub = self._cache["box"]
            return lb.copy(), ub.copy()
        eye = np.eye(self.dim)
        h = self._support_raw(np.vstack([eye, -eye]))
        return -h[self.dim:], h[:self.dim]

    def sample(self, k: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """k points inside P (k, n), for tests: not uniformly distributed.

        Half are uniform in P (rejection from the bounding box, when P is full-dimensional),
        the rest random convex combinations of the vertices (sparse Dirichlet weights, so many
        lie near the boundary); flat sets use combinations only.

        Raises
        ------
        EmptySetError, UnboundedSetError
            If P is empty or unbounded.
        """
        k = int(k)
        if k < 0:
            raise DimensionError(f"k must be >= 0; got {k}")
        rng = np.random.default_rng(rng)
        self._require_nonempty("sample")
        self._require_bounded("sample")
        V = self.vertices
        out = []
        if self.chebyshev()[1] > CHEBYSHEV_DEGENERATE_TOL:
            lb, ub = self.bounding_box()
            want = k // 2
            for _ in range(20):  # bounded number of rejection rounds
                if want <= 0:
                    break
                X = rng.uniform(lb, ub, size=(max(4 * want, 16), self.dim))
                X = X[self.contains_points(X)][:want]
                out.append(X)
                want -= X.shape[0]
        have = sum(x.shape[0] for x in out)
        w = rng.dirichlet(np.full(V.shape[0], 0.5), size=k - have)
        out.append(w @ V)
        return np.vstack(out)[:k]


def _check_dim(n: object) -> int:
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 1:
        raise DimensionError(f"n must be a positive integer dimension; got {n!r}")
    return int(n)


def _check_same_dim(P: Polytope, Q: object, name: str) -> Polytope:
    if not isinstance(Q, Polytope):
        raise DimensionError(f"{name} must be a Polytope; got {type(Q).__name__}")
    if Q.dim != P.dim:
        raise DimensionError(f"{name} lives in R^{Q.dim} but the polytope in R^{P.dim}; "
                             "dimensions must agree")
    return Q

