"""Set operations on :class:`~tubempc.sets.Polytope`, bound to its operators at import.

Exact H-representation formulas wherever they exist (translation, scaling, intersection,
preimage, invertible images, Pontryagin difference); vertex formulas (qhull) for the Minkowski
sum, general linear images and convex hulls, which therefore need bounded operands.
Support-function forms (:func:`linear_map_support`, :func:`inclusion_margin`) give certificates
without forming the sets: ``h_{M P}(d) = h_P(M'd)`` and ``h_{P+Q} = h_P + h_Q``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_matrix, as_scalar, as_vector
from tubempc.errors import DimensionError, UnboundedSetError
from tubempc.sets.polytope import Polytope, _check_same_dim, _readonly
from tubempc.tolerances import RANK_REL_TOL

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.patches import Polygon

#: One term of :func:`inclusion_margin`: a Polytope (M = I), an (M, Polytope) pair, or a
#: constant vector of R^n.
InclusionTerm = Polytope | tuple[ArrayLike, Polytope] | ArrayLike

__all__ = ["translate", "minkowski_sum", "pontryagin_difference", "linear_image", "preimage",
           "scale", "intersect", "cartesian", "convex_hull", "scale_about",
           "linear_map_support", "inclusion_margin"]


def _moved_cache(P: Polytope, f: Callable[[np.ndarray], np.ndarray]) -> dict[str, Any]:
    """Cache entries of P carried through the affine bijection x -> f(x) (vertices only)."""
    cache: dict[str, Any] = {}
    for key in ("empty", "bounded"):
        if key in P._cache:
            cache[key] = P._cache[key]
    if "vertices" in P._cache:
        cache["vertices"] = _readonly(f(P._cache["vertices"]))
    return cache


def translate(P: Polytope, v: ArrayLike) -> Polytope:
    """``P + v = {x + v : x in P}`` (exact in H-representation)."""
    v = as_vector(v, "v", P.dim)
    cache = _moved_cache(P, lambda V: V + v)
    if "box" in P._cache:
        lb, ub = P._cache["box"]
        cache["box"] = (_readonly(lb + v), _readonly(ub + v))
    return Polytope._make(P.A, P.b + P.A @ v, **cache)


def minkowski_sum(P: Polytope, Q: Polytope) -> Polytope:
    """Minkowski sum ``P + Q = {p + q}``, exact, through vertices: conv{v_i + w_j}.

    The empty set absorbs (``P + {} = {}``).

    Raises
    ------
    UnboundedSetError
        If an operand is unbounded (the vertex form needs bounded sets).
    """
    Q = _check_same_dim(P, Q, "Q")
    if P.is_empty or Q.is_empty:
        return Polytope.empty(P.dim)
    P._require_bounded("Minkowski sum")
    Q._require_bounded("Minkowski sum")
    if "box" in P._cache and "box" in Q._cache:  # sum of boxes is the box of the sums
        (l1, u1), (l2, u2) = P._cache["box"], Q._cache["box"]
        return Polytope.box(l1 + l2, u1 + u2)
    VP, VQ = P.vertices, Q.vertices
    sums = (VP[:, None, :] + VQ[None, :, :]).reshape(-1, P.dim)
    return Polytope.from_vertices(sums)


def pontryagin_difference(P: Polytope, Q: Polytope) -> Polytope:
    """Pontryagin difference ``P ⊖ Q = {x : x + Q ⊆ P}``, exact in H-representation.

    ``{x : a_i'x <= b_i - h_Q(a_i)}`` over P's normalised rows; correct whether or not Q
    contains the origin. Returns an empty Polytope (``is_empty`` True) when the result is
    empty, and R^n when Q is empty. P may be unbounded; Q must be bounded along P's rows (else
    the result is empty).
    """
    Q = _check_same_dim(P, Q, "Q")
    n = P.dim
    if Q.is_empty:
        return Polytope.full(n)
    if P._trivially_empty:
        return Polytope.empty(n)
    An, bn = P.normalised
    if An.shape[0] == 0:
        return Polytope.full(n)
    h = Q._support_raw(An)
    if np.any(np.isposinf(h)):
        return Polytope.empty(n)
    return Polytope._make(An, bn - h)


def linear_image(M: ArrayLike, P: Polytope) -> Polytope:
    """Image ``M P = {M x : x in P}`` for M (k, n).

    Invertible square M: exact H-representation ``{y : A M^{-1} y <= b}`` (P may be
    unbounded). Otherwise (non-square or singular M) through vertices: conv(M v_i), which may
    be flat (e.g. rank-deficient M) or 1-D (k = 1); P must then be bounded.

    Raises
    ------
    DimensionError
        If M has not n columns.
    UnboundedSetError
        If M is not invertible and P is unbounded.
    """
    M = as_matrix(M, "M", (None, P.dim), allow_empty_rows=False)
    k = M.shape[0]
    if P.is_empty:
        return Polytope.empty(k)
    if k == P.dim:
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] > RANK_REL_TOL * s[0]:
            Minv = np.linalg.inv(M)
            return Polytope._make(P.A @ Minv, P.b, **_moved_cache(P, lambda V: V @ M.T))
    if not P.is_bounded:
        raise UnboundedSetError(f"M @ P with a singular or non-square M of shape {M.shape} "
                                "needs a bounded P (vertex form); P is unbounded")
    return Polytope.from_vertices(P.vertices @ M.T)


def preimage(P: Polytope, M: ArrayLike) -> Polytope:
    """Preimage ``{x : M x in P}`` for M (n, k): the H-representation ``(A M, b)`` in R^k."""
    M = as_matrix(M, "M", (P.dim, None))
    return Polytope._make(P.A @ M, P.b)


def scale(P: Polytope, a: float) -> Polytope:
    """``a P = {a x : x in P}`` for a real scalar a (negative a reflects; a = 0 gives {0})."""
    a = as_scalar(a, "a")
    n = P.dim
    if P.is_empty:
        return Polytope.empty(n)
    if a == 0.0:
        return Polytope.from_vertices(np.zeros((1, n)))
    sign = 1.0 if a > 0 else -1.0
    cache = _moved_cache(P, lambda V: a * V)
    if "box" in P._cache:
        lb, ub = P._cache["box"]
        lo, hi = np.minimum(a * lb, a * ub), np.maximum(a * lb, a * ub)
        cache["box"] = (_readonly(lo), _readonly(hi))
    return Polytope._make(sign * P.A, abs(a) * P.b, **cache)


def intersect(P: Polytope, Q: Polytope) -> Polytope:
    """``P ∩ Q``: the rows of both."""
    Q = _check_same_dim(P, Q, "Q")
    return Polytope._make(np.vstack([P.A, Q.A]), np.concatenate([P.b, Q.b]))


def cartesian(P: Polytope, Q: Polytope) -> Polytope:
    """Cartesian product ``P x Q = {(x, y) : x in P, y in Q}`` in R^(n_P + n_Q)."""
    if not isinstance(Q, Polytope):
        raise DimensionError(f"Q must be a Polytope; got {type(Q).__name__}")
    mP, mQ = P.A.shape[0], Q.A.shape[0]
    A = np.zeros((mP + mQ, P.dim + Q.dim))
    A[:mP, :P.dim] = P.A
    A[mP:, P.dim:] = Q.A
    return Polytope._make(A, np.concatenate([P.b, Q.b]))


def convex_hull(*Ps: Polytope) -> Polytope:
    """Convex hull of the union of bounded polytopes of one dimension (empty ones ignored).

    Raises
    ------
    DimensionError
        If no polytope is given or the dimensions differ.
    UnboundedSetError
        If an operand is unbounded.
    """
    if not Ps:
        raise DimensionError("convex_hull needs at least one Polytope; got none")
    first = Ps[0]
    if not isinstance(first, Polytope):
        raise DimensionError(f"Ps[0] must be a Polytope; got {type(first).__name__}")
    for k, Q in enumerate(Ps):
        _check_same_dim(first, Q, f"Ps[{k}]")
    live = [Q for Q in Ps if not Q.is_empty]
    if not live:
        return Polytope.empty(first.dim)
    for Q in live:
        Q._require_bounded("convex_hull")
    return Polytope.from_vertices(np.vstack([Q.vertices for Q in live]))


def scale_about(P: Polytope, c: ArrayLike, factor: float) -> Polytope:
    """``c + factor (P - c)``: inflation (factor > 1) or shrinking about the point c.

    With c in the interior of P and factor = 1 + eps this is the inflation docs/theory.md uses to
    turn exact image inclusions into strictly positive certificate margins.
    """
    c = as_vector(c, "c", P.dim)
    f = as_scalar(factor, "factor", positive=True)
    cache = _moved_cache(P, lambda V: c + f * (V - c))
    return Polytope._make(P.A, f * P.b + (1.0 - f) * (P.A @ c), **cache)


def linear_map_support(M: ArrayLike, P: Polytope, D: ArrayLike) -> float | np.ndarray:
    """``h_{M P}(d) = h_P(M'd)`` for each row d of D, without forming M P.

    Parameters
    ----------
    M:
        (k, n) matrix.
    P:
        Polytope in R^n.
    D:
        One direction (k,) -> float, or rows (k_d, k) -> (k_d,).
    """
    if not isinstance(P, Polytope):
        raise DimensionError(f"P must be a Polytope; got {type(P).__name__}")
    M = as_matrix(M, "M", (None, P.dim), allow_empty_rows=False)
    if np.ndim(D) <= 1:
        return P.support(as_vector(D, "D", M.shape[0]) @ M)
    return P.support(as_matrix(D, "D", (None, M.shape[0])) @ M)


def _terms(terms: InclusionTerm | list[InclusionTerm], n: int
           ) -> list[tuple[np.ndarray | None, Any]]:
    if isinstance(terms, (Polytope, tuple)) or not isinstance(terms, (list,)):
        terms = [terms]
    out: list[tuple[np.ndarray | None, Any]] = []
    for k, t in enumerate(terms):
        if isinstance(t, Polytope):
            M, S = np.eye(n), t
        elif isinstance(t, tuple) and len(t) == 2:
            S = t[1]
            if not isinstance(S, Polytope):
                raise DimensionError(f"terms[{k}][1] must be a Polytope; got "
                                     f"{type(S).__name__}")
            M = as_matrix(t[0], f"terms[{k}][0]", (n, S.dim), allow_empty_rows=False)
        else:  # a point (a constant offset), given as a vector of R^n
            out.append((None, as_vector(t, f"terms[{k}]", n)))
            continue
        out.append((M, S))
    return out


def inclusion_margin(rhs: Polytope, terms: InclusionTerm | list[InclusionTerm]) -> float:
    """Margin of ``sum_k M_k P_k ⊆ rhs``: ``min_i (b_i - sum_k h_{P_k}(M_k' a_i))``.

    The minimum runs over rhs's normalised rows; the inclusion holds iff the margin is >= 0.
    This is the LP certificate every tube condition uses: it never forms the Minkowski sum.

    Parameters
    ----------
    rhs:
        The containing Polytope in R^n.
    terms:
        A list whose items are ``(M_k, P_k)`` (M_k (n, n_k)), a Polytope (M = I), or a vector
        of R^n (a constant offset). A single such item is accepted too.

    Returns
    -------
    float
        ``+inf`` when rhs has no rows or a term is empty (the sum is empty), ``-inf`` when a
        term is unbounded along a row of rhs or rhs is empty.
    """
    if not isinstance(rhs, Polytope):
        raise DimensionError(f"rhs must be a Polytope; got {type(rhs).__name__}")
    items = _terms(terms, rhs.dim)
    if any(M is not None and S.is_empty for M, S in items):
        return float("inf")
    if rhs._trivially_empty:
        return float("-inf")
    An, bn = rhs.normalised
    if An.shape[0] == 0:
        return float("inf")
    total = np.zeros(An.shape[0])
    for M, S in items:
        total += An @ S if M is None else S._support_raw(An @ M)
    return float(np.min(bn - total))


# ---------------------------------------------------------------------- operator binding
def _add(self: Polytope, other: Polytope | ArrayLike) -> Polytope:
    if isinstance(other, Polytope):
        return minkowski_sum(self, other)
    return translate(self, other)


def _sub(self: Polytope, other: Polytope | ArrayLike) -> Polytope:
    if isinstance(other, Polytope):
        return pontryagin_difference(self, other)
    return translate(self, -as_vector(other, "v", self.dim))


def _rsub(self: Polytope, other: ArrayLike) -> Polytope:
    return translate(scale(self, -1.0), other)


def _mul(self: Polytope, other: float) -> Polytope:
    if np.ndim(other) != 0:
        raise DimensionError(f"a * P needs a scalar a; got shape {np.shape(other)} "
                             "(use M @ P for a linear map)")
    return scale(self, other)


def _and(self: Polytope, other: Polytope) -> Polytope:
    if not isinstance(other, Polytope):
        return NotImplemented
    return intersect(self, other)


def _plot(self: Polytope, ax: Axes | None = None, **kw: Any) -> Polygon:
    from tubempc.sets._plot import plot_polytope  # matplotlib only when plotting

    return plot_polytope(self, ax, **kw)


Polytope.__add__ = _add
Polytope.__radd__ = _add
Polytope.__sub__ = _sub
Polytope.__rsub__ = _rsub
Polytope.__neg__ = lambda self: scale(self, -1.0)
Polytope.__mul__ = _mul
Polytope.__rmul__ = _mul
Polytope.__rmatmul__ = lambda self, M: linear_image(M, self)
Polytope.__and__ = _and
Polytope.translate = translate
Polytope.minkowski_sum = minkowski_sum
Polytope.pontryagin_difference = pontryagin_difference
Polytope.linear_image = lambda self, M: linear_image(M, self)
Polytope.preimage = preimage
Polytope.intersect = intersect
Polytope.cartesian = cartesian
Polytope.scale_about = scale_about
Polytope.plot = _plot
