"""Robust positively invariant outer sets for several vertex matrices (polytopic LPV systems).

For ``x+ = A(lam) x + w`` with ``A(lam) = sum_j lam_j A_j`` and ``w in W_j`` at vertex j, a
convex set S with ``A_j S + W_j ⊆ S`` for every vertex j is RPI for every convex combination:
for x in S, ``A(lam) x + w = sum_j lam_j (A_j x + w_j)`` with ``w = sum_j lam_j w_j`` is a
convex combination of points of S (docs/theory.md's "convexity then covers every lam"). The
disturbance of a convex combination is then any point of ``sum_j lam_j W_j``, which contains the
common W when all W_j = W. Raković et al. (2005) does not apply to several matrices; this module
extends it soundly in two ways:

- ``method="vertex"`` (dimension <= 3): the exact iteration ``S_1 = conv(∪_j W_j)``,
  ``S_{k+1} = conv(∪_j (A_j S_k + W_j))`` (vertices + qhull). Every S_k is contained in every
  convex RPI set (induction), hence in the minimal one; the result is
  ``c + (1 + theta)(S_k - c)`` at the first k whose LP certificate reaches the required margin,
  so ``S_k ⊆ S_min ⊆ result`` is a two-sided bound: the result is within a factor (1 + theta)
  of the minimal convex RPI set.
- ``method="template"`` (any dimension): offsets c of a fixed set of directions D,
  ``S(c) = {x : D x <= c}``, iterated by ``c_i <- max_j h_{S(c)}(A_j' d_i) + h_{W_j}(d_i)`` (one
  LP per direction and vertex) from ``c_0 = max_j h_{W_j}(D)``; the iterates grow monotonically
  to the least template-RPI set, then ``(1 + theta) c`` is certified. The result contains the
  minimal RPI set; its tightness is that of the template (no inner bound).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_matrix, as_matrix_list, as_scalar
from tubempc.errors import DimensionError, NotConvergedError
from tubempc.sets._ops import convex_hull, inclusion_margin, linear_image, minkowski_sum
from tubempc.sets.certificates import InclusionCertificate
from tubempc.sets.invariant import check_schur
from tubempc.sets.polytope import Polytope
from tubempc.tolerances import CERTIFICATE_MARGIN, CONTAINS_TOL, RPI_MULTI_INFLATION

__all__ = ["RPIApproximation", "rpi_outer_multi", "default_directions"]

# Offsets beyond this multiple of the first ones mean the template iteration diverges.
_DIVERGENCE_RATIO = 1e8
# Uniform directions on the circle for 2-D templates.
_CIRCLE_DIRECTIONS = 32

#: (M, P) pairs: the disturbance sum_k M_k P_k at one vertex.
Terms = list[tuple[np.ndarray, Polytope]]
#: One vertex's disturbance as given: a Polytope or a list of Polytopes / (M, Polytope) terms.
Disturbance = Polytope | list[Polytope | tuple[ArrayLike, Polytope]]


# eq=False: the fields hold numpy arrays (no elementwise ==); identity semantics
@dataclass(frozen=True, eq=False)
class RPIApproximation:
    """An RPI outer set for ``x+ = A_j x + w, w in W_j`` (every j, so every convex combination).

    Attributes
    ----------
    set:
        The certified RPI polytope.
    iterations:
        Iterations performed.
    method:
        ``"vertex"`` or ``"template"``.
    inflation:
        theta: the relative inflation applied to the last iterate.
    inner:
        Vertex method: the last iterate S_k, contained in the minimal convex RPI set (so
        ``inner ⊆ S_min ⊆ set``); None for the template method.
    A, W:
        The vertex matrices and per-vertex disturbance terms.
    """

    set: Polytope
    iterations: int
    method: str
    inflation: float
    inner: Polytope | None
    A: tuple[np.ndarray, ...] = field(repr=False)
    W: tuple[Terms, ...] = field(repr=False)

    def certify(self) -> tuple[InclusionCertificate, ...]:
        """One certificate per vertex j: the LP margin of ``A_j S + W_j ⊆ S``."""
        return tuple(
            InclusionCertificate("RPI", inclusion_margin(self.set, [(A, self.set), *terms]),
                                 vertex=j, detail=f"A_{j} S + W_{j} <= S ({self.method})")
            for j, (A, terms) in enumerate(zip(self.A, self.W, strict=True)))


def _terms_of(item: Disturbance, n: int, name: str) -> Terms:
    """One vertex's disturbance as a list of (M, P) terms in R^n."""
    if isinstance(item, Polytope):
        item = [item]
    if not isinstance(item, (list, tuple)) or not item:
        raise DimensionError(f"{name} must be a Polytope or a non-empty list of Polytopes / "
                             f"(M, Polytope) terms; got {type(item).__name__}")
    out: Terms = []
    for k, t in enumerate(item):
        if isinstance(t, Polytope):
            M, P = np.eye(n), t
        elif isinstance(t, tuple) and len(t) == 2 and isinstance(t[1], Polytope):
            P = t[1]
            M = as_matrix(t[0], f"{name}[{k}][0]", (n, P.dim), allow_empty_rows=False)
        else:
            raise DimensionError(f"{name}[{k}] must be a Polytope or an (M, Polytope) pair")
        if P.dim != M.shape[1] or M.shape[0] != n:
            raise DimensionError(f"{name}[{k}] maps R^{P.dim} by M of shape {M.shape}; it "
                                 f"must land in R^{n}")
        P._require_bounded(f"{name}[{k}]")
        out.append((M, P))
    return out


def _form(terms: Terms) -> Polytope:
    """The Minkowski sum of the images of one vertex's terms (vertex form)."""
    S = None
    for M, P in terms:
        img = linear_image(M, P)
        S = img if S is None else minkowski_sum(S, img)
    return S


def default_directions(n: int, extra: np.ndarray | None = None) -> np.ndarray:
    """Template directions: 32 on the circle in 2-D; +-e_i and +-e_i+-e_j otherwise; plus the
    given rows (e.g. the disturbance sets' normals); unit rows, duplicates merged."""
    if n == 1:
        D = np.array([[1.0], [-1.0]])
    elif n == 2:
        t = 2.0 * np.pi * np.arange(_CIRCLE_DIRECTIONS) / _CIRCLE_DIRECTIONS
        D = np.column_stack([np.cos(t), np.sin(t)])
    else:
        eye = np.eye(n)
        rows = [eye, -eye]
        for i in range(n):
            for j in range(i + 1, n):
                for si in (1.0, -1.0):
                    for sj in (1.0, -1.0):
                        rows.append((si * eye[i] + sj * eye[j])[None, :])
        D = np.vstack(rows)
    if extra is not None and extra.size:
        D = np.vstack([D, extra])
    from tubempc.sets._geometry import merge_rows

    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    D, _ = merge_rows(D, np.zeros(D.shape[0]))
    return D


def _h_terms(terms: Terms, D: np.ndarray) -> np.ndarray:
    return sum(P._support_raw(D @ M) for M, P in terms)


def rpi_outer_multi(A_list: ArrayLike, W: Disturbance | list[Disturbance], *,
                    method: str = "auto",
                    inflation: float = RPI_MULTI_INFLATION, max_iter: int = 300,
                    required: float = CERTIFICATE_MARGIN,
                    directions: ArrayLike | None = None) -> RPIApproximation:
    """RPI outer set S with ``A_j S + W_j ⊆ S`` for every vertex j (hence every convex
    combination of the A_j), certified by LP with margin >= ``required``.

    Parameters
    ----------
    A_list:
        The vertex matrices A_j, (J, n, n) or a list; each must be Schur stable (necessary, not
        sufficient: the switched system must admit a bounded RPI set).
    W:
        A Polytope (the same for every vertex) or a list of length J of per-vertex
        disturbances, each a Polytope or a list of Polytopes / (M, Polytope) terms whose
        Minkowski sum ``sum_k M_k P_k`` is W_j (the sum is never formed by the template
        method or the certificate).
    method:
        ``"vertex"`` (exact iteration, n <= 3), ``"template"`` (support functions on fixed
        directions, any n) or ``"auto"`` (vertex for n <= 3).
    inflation:
        theta > 0: relative inflation of the last iterate; the vertex result is within a
        factor (1 + theta) of the minimal convex RPI set.
    max_iter:
        Cap on the iterations.
    required:
        Certificate margin the result must reach (default CERTIFICATE_MARGIN).
    directions:
        Template directions (k, n) (template method only; default :func:`default_directions`).

    Raises
    ------
    InfeasibleDesignError
        If a vertex matrix is not Schur stable.
    NotConvergedError
        If no certified set is found within max_iter (e.g. no common bounded RPI set, or
        0 not in the interior of the disturbance sets so inflation cannot create a margin).
    """
    As = as_matrix_list(A_list, "A_list")
    n = As[0].shape[0]
    if As[0].shape[1] != n:
        raise DimensionError(f"A_list[0] must be square; got shape {As[0].shape}")
    J = len(As)
    for A in As:
        A.setflags(write=False)  # our copies, stored in the (immutable) result
    if isinstance(W, Polytope):
        Ws = [_terms_of(W, n, "W")] * J
    elif isinstance(W, (list, tuple)) and len(W) == J:
        Ws = [_terms_of(w, n, f"W[{j}]") for j, w in enumerate(W)]
    else:
        raise DimensionError(f"W must be a Polytope or a list of {J} per-vertex "
                             f"disturbances (one per A_j); got {type(W).__name__} of length "
                             f"{len(W) if isinstance(W, (list, tuple)) else '-'}")
    for j, A in enumerate(As):
        check_schur(A, f"A_list[{j}]")
    theta = as_scalar(inflation, "inflation", positive=True)
    if method == "auto":
        method = "vertex" if n <= 3 else "template"
    if method == "vertex":
        S, it, inner = _vertex_iteration(As, Ws, theta, int(max_iter), required)
    elif method == "template":
        # the normals of the disturbance sets themselves (terms with M = I) join the template
        extra = np.vstack([P.normalised[0] for terms in Ws for M, P in terms
                           if M.shape == (n, n) and np.array_equal(M, np.eye(n))]
                          or [np.zeros((0, n))])
        D = (default_directions(n, extra) if directions is None
             else as_matrix(directions, "directions", (None, n), allow_empty_rows=False))
        S, it = _template_iteration(As, Ws, D, theta, int(max_iter), required)
        inner = None
    else:
        raise DimensionError(f"method must be 'auto', 'vertex' or 'template'; got {method!r}")
    return RPIApproximation(set=S, iterations=it, method=method, inflation=theta, inner=inner,
                            A=tuple(As), W=tuple(Ws))


def _min_margin(S: Polytope, As: list[np.ndarray], Ws: list[Terms]) -> float:
    return min(inclusion_margin(S, [(A, S), *terms]) for A, terms in zip(As, Ws, strict=True))


def _vertex_iteration(As: list[np.ndarray], Ws: list[Terms], theta: float, max_iter: int,
                      required: float) -> tuple[Polytope, int, Polytope]:
    n = As[0].shape[0]
    if n > 3:
        raise DimensionError(f"method='vertex' is for dimension <= 3 (qhull cost); got n={n}: "
                             "use method='template'")
    Wsets = [_form(terms) for terms in Ws]
    S = convex_hull(*Wsets)
    margin = float("-inf")
    for k in range(1, max_iter + 1):
        An, bn = S.normalised
        c = np.zeros(n) if np.min(bn) > CONTAINS_TOL else S.interior_point()
        cand = S.scale_about(c, 1.0 + theta)
        margin = _min_margin(cand, As, Ws)
        if margin >= required:
            return cand, k, S
        V = S.vertices
        pts = [((V @ A.T)[:, None, :] + Wj.vertices[None, :, :]).reshape(-1, n)
               for A, Wj in zip(As, Wsets, strict=True)]
        S = Polytope.from_vertices(np.vstack(pts))
    raise NotConvergedError(f"rpi_outer_multi (vertex): no certified set within "
                            f"max_iter={max_iter} iterations (last margin {margin:.3g}, "
                            f"required {required:.3g})", iterations=max_iter, residual=margin)


def _template_iteration(As: list[np.ndarray], Ws: list[Terms], D: np.ndarray, theta: float,
                        max_iter: int, required: float) -> tuple[Polytope, int]:
    hW = [_h_terms(terms, D) for terms in Ws]
    c = np.max(np.vstack(hW), axis=0)
    scale0 = float(np.max(np.abs(c))) or 1.0
    margin = float("-inf")
    for k in range(1, max_iter + 1):
        S = Polytope._make(D, c)
        # h_{S(c)}(A_j' d_i): one LP per direction and vertex; S((1+theta)c) = (1+theta)S(c).
        H = [S._support_raw(D @ A) for A in As]
        nxt = np.max(np.vstack([h + w for h, w in zip(H, hW, strict=True)]), axis=0)
        margin = float(min(np.min((1.0 + theta) * (c - h) - w)
                           for h, w in zip(H, hW, strict=True)))
        if margin >= required:
            cand = Polytope._make(D, (1.0 + theta) * c)
            return cand, k
        if not np.all(np.isfinite(nxt)) or np.max(np.abs(nxt)) > _DIVERGENCE_RATIO * scale0:
            break
        c = np.maximum(c, nxt)
    raise NotConvergedError(f"rpi_outer_multi (template): no certified set within "
                            f"{max_iter} iterations (last margin {margin:.3g}, required "
                            f"{required:.3g}); the template may admit no invariant set",
                            iterations=max_iter, residual=margin)
