"""Map a physical parameter box to simplex weights over its corners.

A model whose matrices are *multi-affine* in q physical parameters theta (affine in each one
when the others are held fixed, e.g. A(alpha, beta) with entries in 1, alpha, alpha*beta as in
the CSTR of the report's case 1.2) equals, on the box lower <= theta <= upper, the multilinear
interpolation of its values at the 2^q corners.  The interpolation weights are products of
one-dimensional barycentric coordinates, hence non-negative and summing to one: a point of the
unit simplex.  That is the polytopic LPV embedding of the report (sec. 3): for a matrix that is
*not* multi-affine the corner polytope is only an approximation and the caller must enlarge it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_vector
from tubempc.errors import DimensionError

#: What a corner function returns (e.g. the vertex matrices (A, B, C)).
_T = TypeVar("_T")

__all__ = ["ParameterBox"]


@dataclass(frozen=True)
class ParameterBox:
    """The box ``lower <= theta <= upper`` of q physical parameters.

    Parameters
    ----------
    lower, upper : (q,) array_like
        Bounds with ``lower < upper`` componentwise.

    Notes
    -----
    Corner ``c`` (row ``c`` of :attr:`corners`) takes ``upper[k]`` where bit ``k`` of ``c`` is
    set and ``lower[k]`` otherwise (bit 0 = parameter 0), so with q = 2 the order is
    (lo, lo), (hi, lo), (lo, hi), (hi, hi).
    """

    lower: np.ndarray
    upper: np.ndarray

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        lo = as_vector(lower, "lower")
        hi = as_vector(upper, "upper", lo.size)
        if not np.all(hi > lo):
            raise DimensionError(f"upper must exceed lower componentwise; got lower={lo}, "
                                 f"upper={hi}")
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def n_params(self) -> int:
        """Number q of parameters."""
        return int(self.lower.size)

    @property
    def corners(self) -> np.ndarray:
        """The 2^q corners, shape (2^q, q), in the bit order of the class notes."""
        q = self.n_params
        bits = np.array([[(c >> k) & 1 for k in range(q)] for c in range(2 ** q)], dtype=bool)
        out = np.where(bits, self.upper, self.lower)
        out.setflags(write=False)
        return out

    @property
    def centre(self) -> np.ndarray:
        """The centre of the box (its weights are 2^-q each)."""
        return 0.5 * (self.lower + self.upper)

    def weights(self, theta: ArrayLike) -> np.ndarray:
        """Multilinear interpolation weights of ``theta`` over the corners.

        Returns
        -------
        (2^q,) ndarray
            Non-negative, summing to one; ``sum_c w_c f(corner_c) = f(theta)`` for every
            multi-affine ``f``.

        Raises
        ------
        DimensionError
            If ``theta`` has the wrong size or lies outside the box.
        """
        th = as_vector(theta, "theta", self.n_params)
        if np.any(th < self.lower) or np.any(th > self.upper):
            raise DimensionError(f"theta={th} lies outside the parameter box "
                                 f"[{self.lower}, {self.upper}]")
        t = (th - self.lower) / (self.upper - self.lower)
        q = self.n_params
        w = np.ones(2 ** q)
        for c in range(2 ** q):
            for k in range(q):
                # corner c takes upper[k] where bit k of c is set (see the class notes)
                w[c] *= t[k] if (c >> k) & 1 else 1.0 - t[k]
        return w

    def vertex_values(self, fun: Callable[[np.ndarray], _T]) -> list[_T]:
        """``fun`` evaluated at every corner, in corner order."""
        return [fun(np.array(c)) for c in self.corners]
