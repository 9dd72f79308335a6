"""The polytopic LPV system of the report (sec. 3, eq. 3.1) and its validation.

    x+ = A(lam) x + B(lam) u + w,   y = C(lam) x + v,
    [A(lam) B(lam) C(lam)] = sum_j lam_j [A_j B_j C_j],   lam in the unit simplex,

with x in X, u in U, w in W, v in V.  The sets are duck-typed polytopes (anything with an
H-representation ``.A``, ``.b``, e.g. :class:`tubempc.sets.Polytope`); the checks here use only
that, so this module does not depend on the set layer's algorithms.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog

from tubempc._validation import as_matrix, as_vector
from tubempc.errors import (
    DimensionError,
    InfeasibleDesignError,
    SolverError,
    UnboundedSetError,
)
from tubempc.systems.discretize import c2d
from tubempc.systems.parameters import ParameterBox
from tubempc.tolerances import CONTAINS_TOL, RANK_REL_TOL, SIMPLEX_TOL

__all__ = ["LPVSystem", "is_statespace", "controllable", "observable", "HalfspaceSet",
           "StateSpaceLike", "VertexMatrices"]


class HalfspaceSet(Protocol):
    """A polytope by its H-representation ``{x : A x <= b}`` (e.g. a
    :class:`tubempc.sets.Polytope`): the duck type of the system's sets."""

    @property
    def A(self) -> np.ndarray: ...

    @property
    def b(self) -> np.ndarray: ...


class StateSpaceLike(Protocol):
    """A discrete-time ``control.StateSpace``-like model (attributes A, B, C, D and dt)."""

    A: ArrayLike
    B: ArrayLike
    C: ArrayLike
    D: ArrayLike
    dt: float | bool | None


#: Vertex matrices: a list of matrices, a (J, r, c) array, one matrix meaning the same for
#: every vertex, or StateSpace-like models (their A, B or C is read).
VertexMatrices = ArrayLike | Sequence[ArrayLike | StateSpaceLike] | StateSpaceLike


def is_statespace(obj: object) -> bool:
    """True for a ``control.StateSpace``-like object (attributes A, B, C, D and dt)."""
    return all(hasattr(obj, a) for a in ("A", "B", "C", "D", "dt")) and not isinstance(
        obj, np.ndarray)


def _rank(M: np.ndarray) -> int:
    s = np.linalg.svd(M, compute_uv=False)
    if s.size == 0 or s[0] == 0.0:
        return 0
    return int(np.sum(s > RANK_REL_TOL * s[0]))


def controllable(A: np.ndarray, B: np.ndarray) -> bool:
    """Kalman rank test: rank [B, AB, ..., A^{n-1} B] = n (relative tolerance RANK_REL_TOL)."""
    n = A.shape[0]
    blocks, M = [], B
    for _ in range(n):
        blocks.append(M)
        M = A @ M
    return _rank(np.hstack(blocks)) == n


def observable(A: np.ndarray, C: np.ndarray) -> bool:
    """Dual Kalman rank test: (A, C) observable iff (A', C') controllable."""
    return controllable(A.T, C.T)


def _matrix_list(x: VertexMatrices, name: str, attr: str, J: int | None) -> list[np.ndarray]:
    """Vertex matrices from a list (of arrays or StateSpace-likes), a 3-D array, or one matrix
    meaning the same for every vertex (then repeated J times)."""
    if is_statespace(x):
        x = [x]
    if isinstance(x, (list, tuple)) and x and any(is_statespace(e) for e in x):
        x = [getattr(e, attr) if is_statespace(e) else e for e in x]
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.ndim == 2:
        m = as_matrix(arr, name)
        return [m.copy() for _ in range(J or 1)]
    if arr is not None and arr.ndim == 1 and not isinstance(x, (list, tuple)):
        raise DimensionError(f"{name} must be a matrix or a list of matrices; got shape "
                             f"{arr.shape}")
    if not isinstance(x, (list, tuple, np.ndarray)) or len(x) == 0:
        raise DimensionError(f"{name} must be a non-empty list of matrices or one matrix; "
                             f"got {type(x).__name__}")
    out = [as_matrix(m, f"{name}[{k}]") for k, m in enumerate(x)]
    for k, m in enumerate(out):
        if m.shape != out[0].shape:
            raise DimensionError(f"{name}[{k}] has shape {m.shape} but {name}[0] has shape "
                                 f"{out[0].shape}")
    if len(out) == 1 and J is not None and J > 1:
        out = out * J
    return out


def _hrep(P: object, name: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    if not (hasattr(P, "A") and hasattr(P, "b")):
        raise DimensionError(f"{name} must be a polytope with attributes A, b; got "
                             f"{type(P).__name__}")
    A = as_matrix(P.A, f"{name}.A", (None, n))
    b = as_vector(P.b, f"{name}.b", A.shape[0])
    return A, b


def _max_lp(c: np.ndarray, A: np.ndarray, b: np.ndarray) -> float:
    """max c'x over {A x <= b}; +inf if unbounded, -inf if empty."""
    if A.shape[0] == 0:
        return 0.0 if not np.any(c) else np.inf
    res = linprog(-c, A_ub=A, b_ub=b, bounds=(None, None), method="highs")
    if res.status == 0:
        return float(-res.fun)
    if res.status == 3:
        return np.inf
    if res.status == 2:
        return -np.inf
    raise SolverError(f"HiGHS failed on a boundedness LP: {res.message}", solver="highs",
                      status=res.status)


def _check_set(P: object, name: str, n: int, *, interior: bool, bounded: bool) -> None:
    A, b = _hrep(P, name, n)
    norms = np.linalg.norm(A, axis=1)
    zero = norms == 0.0
    if np.any(zero & (b < 0)):
        raise InfeasibleDesignError(f"{name} is empty (a row 0'x <= b with b < 0)",
                                    condition="origin")
    bn = b[~zero] / norms[~zero]
    if interior and np.any(bn <= CONTAINS_TOL):
        raise InfeasibleDesignError(f"{name} must contain 0 in its interior; min normalised "
                                    f"b = {bn.min():.3g}", condition="origin")
    if not interior and bn.size and np.any(bn < -CONTAINS_TOL):
        raise InfeasibleDesignError(f"{name} must contain 0; min normalised b = "
                                    f"{bn.min():.3g}", condition="origin")
    if bounded:
        for k in range(n):
            for s in (1.0, -1.0):
                e = np.zeros(n)
                e[k] = s
                if not np.isfinite(_max_lp(e, A, b)):
                    raise UnboundedSetError(f"{name} must be bounded; it is unbounded along "
                                            f"{'+' if s > 0 else '-'}x[{k}]")


class LPVSystem:
    """Polytopic LPV system with constraint and uncertainty sets (report eq. 3.1).

    Parameters
    ----------
    A : list of (n, n) arrays, a (J, n, n) array, or StateSpace-like objects
        Vertex state matrices A_j (from StateSpace-likes, B and C default to theirs).
    B : list of (n, m) arrays or one (n, m) matrix (the same for every vertex)
    C : list of (p, n) arrays or one (p, n) matrix
    X, U, W, V : polytopes (``.A``, ``.b``)
        State and input constraints (0 in the interior; U bounded; X may be unbounded) and the
        disturbance / noise sets (bounded, containing 0).
    nominal : (J,) array_like, optional
        Nominal weights on the simplex; default the centre ``1/J``.

    Raises
    ------
    DimensionError
        Mismatched shapes, NaN/Inf, weights not on the simplex.
    InfeasibleDesignError
        ``condition="controllability"`` / ``"observability"`` naming the failing vertex, or
        ``condition="origin"`` when X, U do not hold 0 in their interior or W, V do not hold 0.
    UnboundedSetError
        U, W or V unbounded.
    """

    def __init__(self, A: VertexMatrices, B: VertexMatrices | None = None,
                 C: VertexMatrices | None = None, *, X: HalfspaceSet, U: HalfspaceSet,
                 W: HalfspaceSet, V: HalfspaceSet, nominal: ArrayLike | None = None) -> None:
        src = A if isinstance(A, (list, tuple)) else [A]
        if B is None and src and all(is_statespace(s) for s in src):
            B = [s.B for s in src]
        if C is None and src and all(is_statespace(s) for s in src):
            C = [s.C for s in src]
        if B is None or C is None:
            raise DimensionError("B and C are required unless A is a list of StateSpace-like "
                                 "objects")
        A_l = _matrix_list(A, "A", "A", None)
        J = len(A_l)
        B_l = _matrix_list(B, "B", "B", J)
        C_l = _matrix_list(C, "C", "C", J)
        for name, lst in (("B", B_l), ("C", C_l)):
            if len(lst) != J:
                raise DimensionError(f"{name} has {len(lst)} vertices but A has {J}")
        n = A_l[0].shape[0]
        if A_l[0].shape != (n, n):
            raise DimensionError(f"A[0] must be square; got shape {A_l[0].shape}")
        if B_l[0].shape[0] != n:
            raise DimensionError(f"B[0] must have {n} rows to match A (n={n}); got shape "
                                 f"{B_l[0].shape}")
        if C_l[0].shape[1] != n:
            raise DimensionError(f"C[0] must have {n} columns to match A (n={n}); got shape "
                                 f"{C_l[0].shape}")
        self._A = np.stack(A_l)
        self._B = np.stack(B_l)
        self._C = np.stack(C_l)
        for arr in (self._A, self._B, self._C):
            arr.setflags(write=False)
        for j in range(J):
            if not controllable(self._A[j], self._B[j]):
                raise InfeasibleDesignError(f"vertex {j}: (A[{j}], B[{j}]) is not controllable",
                                            condition="controllability")
            if not observable(self._A[j], self._C[j]):
                raise InfeasibleDesignError(f"vertex {j}: (A[{j}], C[{j}]) is not observable",
                                            condition="observability")
        m, p = self._B.shape[2], self._C.shape[1]
        _check_set(X, "X", n, interior=True, bounded=False)
        _check_set(U, "U", m, interior=True, bounded=True)
        _check_set(W, "W", n, interior=False, bounded=True)
        _check_set(V, "V", p, interior=False, bounded=True)
        self.X, self.U, self.W, self.V = X, U, W, V
        if nominal is None:
            w = np.full(J, 1.0 / J)
        else:
            w = self.check_weights(nominal, "nominal")
        w.setflags(write=False)
        self._nominal = w

    # --- shapes ------------------------------------------------------------------------------
    A = property(lambda self: self._A, doc="Vertex state matrices, (J, n, n), read-only.")
    B = property(lambda self: self._B, doc="Vertex input matrices, (J, n, m), read-only.")
    C = property(lambda self: self._C, doc="Vertex output matrices, (J, p, n), read-only.")
    n_vertices = property(lambda self: int(self._A.shape[0]), doc="Number J of vertices.")
    nx = property(lambda self: int(self._A.shape[1]), doc="State dimension n.")
    nu = property(lambda self: int(self._B.shape[2]), doc="Input dimension m.")
    ny = property(lambda self: int(self._C.shape[1]), doc="Output dimension p.")
    nominal_weights = property(lambda self: self._nominal, doc="Nominal weights, (J,).")

    @property
    def A_nominal(self) -> np.ndarray:
        """Nominal A (the model at the nominal weights)."""
        return self.matrices(self._nominal)[0]

    @property
    def B_nominal(self) -> np.ndarray:
        """Nominal B."""
        return self.matrices(self._nominal)[1]

    @property
    def C_nominal(self) -> np.ndarray:
        """Nominal C."""
        return self.matrices(self._nominal)[2]

    def check_weights(self, lam: ArrayLike, name: str = "lam") -> np.ndarray:
        """Validate simplex weights: shape (J,), >= -SIMPLEX_TOL, summing to 1 within SIMPLEX_TOL.

        Returns a float copy clipped to >= 0 and renormalised.
        """
        w = as_vector(lam, name, self.n_vertices)
        if np.any(w < -SIMPLEX_TOL) or abs(w.sum() - 1.0) > SIMPLEX_TOL:
            raise DimensionError(f"{name} must lie on the unit simplex (>= 0, sum 1); got {w} "
                                 f"(sum {w.sum():.12g})")
        w = np.clip(w, 0.0, None)
        return w / w.sum()

    def matrices(self, lam: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A(lam), B(lam), C(lam))`` as convex combinations of the vertices."""
        w = self.check_weights(lam)
        return (np.tensordot(w, self._A, axes=1), np.tensordot(w, self._B, axes=1),
                np.tensordot(w, self._C, axes=1))

    def vertex(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_j, B_j, C_j)``."""
        if not 0 <= int(j) < self.n_vertices:
            raise DimensionError(f"vertex index must be in [0, {self.n_vertices}); got {j}")
        return self._A[j], self._B[j], self._C[j]

    def __repr__(self) -> str:
        return (f"LPVSystem(J={self.n_vertices}, nx={self.nx}, nu={self.nu}, ny={self.ny}, "
                f"nominal={np.round(self._nominal, 4).tolist()})")

    # --- constructors -----------------------------------------------------------------------
    @classmethod
    def from_statespace(cls, systems: StateSpaceLike | Sequence[StateSpaceLike], *,
                        X: HalfspaceSet, U: HalfspaceSet, W: HalfspaceSet, V: HalfspaceSet,
                        nominal: ArrayLike | None = None) -> LPVSystem:
        """Build from a list of discrete-time ``control.StateSpace``-like vertex models.

        Raises
        ------
        DimensionError
            If an element is not StateSpace-like, is continuous-time (``dt`` 0 or None when
            ``dt`` is read as python-control does) or has a non-zero D (the report's model has
            no direct feedthrough).
        """
        systems = list(systems) if isinstance(systems, (list, tuple)) else [systems]
        for k, s in enumerate(systems):
            if not is_statespace(s):
                raise DimensionError(f"systems[{k}] is not StateSpace-like (needs A, B, C, D, "
                                     f"dt); got {type(s).__name__}")
            if s.dt is None or s.dt is False or (not isinstance(s.dt, bool) and s.dt == 0):
                raise DimensionError(f"systems[{k}] is continuous-time (dt={s.dt}); "
                                     "discretise it first (c2d_zoh)")
            D = np.asarray(s.D, dtype=float)
            if D.size and np.any(D != 0):
                raise DimensionError(f"systems[{k}] has a non-zero D of shape {D.shape}; "
                                     "the LPV model has no direct feedthrough")
        return cls([s.A for s in systems], [s.B for s in systems], [s.C for s in systems],
                   X=X, U=U, W=W, V=V, nominal=nominal)

    @classmethod
    def from_continuous(cls, Ac_list: VertexMatrices, Bc_list: VertexMatrices,
                        C: VertexMatrices, dt: float, *, method: str = "zoh",
                        X: HalfspaceSet, U: HalfspaceSet, W: HalfspaceSet, V: HalfspaceSet,
                        nominal: ArrayLike | None = None) -> LPVSystem:
        """Discretise continuous-time vertex models (``method`` "zoh" or "euler").

        Note that zero-order hold is not affine in Ac: the polytope of the discretised vertices
        need not contain the discretisation of an interior parameter value.  Euler keeps the
        vertex structure exactly (it is affine), which is why the report designs with it.
        """
        Ac_l = _matrix_list(Ac_list, "Ac_list", "A", None)
        Bc_l = _matrix_list(Bc_list, "Bc_list", "B", len(Ac_l))
        if len(Bc_l) != len(Ac_l):
            raise DimensionError(f"Bc_list has {len(Bc_l)} vertices but Ac_list has "
                                 f"{len(Ac_l)}")
        pairs = [c2d(a, b, dt, method) for a, b in zip(Ac_l, Bc_l, strict=True)]
        return cls([p[0] for p in pairs], [p[1] for p in pairs], C, X=X, U=U, W=W, V=V,
                   nominal=nominal)

    @classmethod
    def from_parameter_box(cls, fun: Callable[[np.ndarray], tuple[ArrayLike, ArrayLike,
                                                                    ArrayLike]],
                           box: ParameterBox, *, X: HalfspaceSet, U: HalfspaceSet,
                           W: HalfspaceSet, V: HalfspaceSet,
                           nominal_parameter: ArrayLike | None = None) -> LPVSystem:
        """Vertices ``fun(corner) -> (A, B, C)`` over a :class:`ParameterBox`.

        Exact for models multi-affine in the parameters (see :mod:`.parameters`); the nominal
        weights are the interpolation weights of ``nominal_parameter`` (default the centre).
        """
        mats = box.vertex_values(fun)
        theta0 = box.centre if nominal_parameter is None else nominal_parameter
        return cls([m[0] for m in mats], [m[1] for m in mats], [m[2] for m in mats],
                   X=X, U=U, W=W, V=V, nominal=box.weights(theta0))
