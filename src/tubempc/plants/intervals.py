"""Interval arithmetic with outward rounding, interval derivatives, and proven range bounds.

What the plants' error bounds need to become proofs instead of samples: for a smooth function
``f`` of a few variables (the bed's one-step RK4 map, docs/theory.md "Bed without the oracle"),
an outer box of ``f`` over a box of its arguments.

* :class:`Interval`: closed intervals ``[lo, hi]`` of numpy arrays (elementwise, broadcasting).
  Every operation rounds its bounds outward by one ulp with ``np.nextafter``: IEEE-754
  round-to-nearest makes each computed bound lie within half an ulp of the exact one, so one
  step outward encloses the exact real result (Moore, Kearfott & Cloud, *Introduction to
  Interval Analysis*, SIAM 2009, sec. 9.1).  ``exp`` is widened by a relative
  :data:`~tubempc.tolerances.INTERVAL_EXP_REL_ERROR` first, since libm's ``exp`` is faithful
  (error below one ulp), not correctly rounded.
* :class:`Jet`: forward-mode derivatives evaluated in interval arithmetic.  Evaluated on a box,
  ``Jet.der`` encloses the range of the gradient over that box (every partial derivative is a
  composition of the same interval operations, Rall 1981).
* :func:`mean_value_enclosure`: the centred (mean-value) form
  ``f(Z) ⊆ f(c) + J(Z) (Z - c)`` intersected with the natural extension ``f(Z)`` (Moore et al.
  2009, sec. 6.4).  Its overestimation is quadratic in the box width, which the natural extension's
  is not: for ``f(z) = Phi(z) - A z`` the natural extension loses the cancellation of the linear
  part entirely.
* :func:`prove_range`: branch and bound on the argument box for ``sup f_i`` and ``inf f_i`` of
  every output; a box is bisected (along the axis with the largest share of the mean-value
  overestimation) while its enclosure could exceed the best value seen at a box centre by more
  than the requested tolerance.  The result is an outer bound, with the gap to the inner values
  (points at which ``f`` was evaluated) reported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError, NotConvergedError
from tubempc.tolerances import INTERVAL_EXP_REL_ERROR

__all__ = ["Interval", "Jet", "as_interval", "interval_exp", "mean_value_enclosure",
           "ProvenRange", "prove_range"]


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


class Interval:
    """Closed intervals ``[lo, hi]`` elementwise over numpy arrays, outward rounded.

    Parameters
    ----------
    lo, hi : array_like
        Bounds (broadcast together); ``hi`` defaults to ``lo`` (a point interval, exact).

    Raises
    ------
    DimensionError
        If a bound is not finite or ``lo > hi`` somewhere.
    """

    __slots__ = ("lo", "hi")
    __array_ufunc__ = None  # ``ndarray op Interval`` defers to the Interval operators

    def __init__(self, lo: Any, hi: Any = None) -> None:
        a = np.asarray(lo, dtype=float)
        b = a if hi is None else np.asarray(hi, dtype=float)
        try:
            a, b = np.broadcast_arrays(a, b)
        except ValueError as exc:
            raise DimensionError(f"Interval bounds must broadcast; got shapes {np.shape(lo)} "
                                 f"and {np.shape(hi)}") from exc
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise DimensionError(f"Interval bounds must be finite; got shape {a.shape} with "
                                 "NaN/Inf")
        if np.any(a > b):
            raise DimensionError(f"Interval needs lo <= hi; {int(np.sum(a > b))} of {a.size} "
                                 "entries have lo > hi")
        self.lo, self.hi = np.array(a), np.array(b)

    @classmethod
    def _raw(cls, lo: np.ndarray, hi: np.ndarray) -> Interval:
        """Internal constructor without checks (operands already valid)."""
        out = object.__new__(cls)
        out.lo, out.hi = lo, hi
        return out

    # ---- shape and views ----
    @property
    def shape(self) -> tuple[int, ...]:
        """Broadcast shape of the bounds."""
        return self.lo.shape

    @property
    def mid(self) -> np.ndarray:
        """Midpoints (rounded; use for heuristics, never as a bound)."""
        return 0.5 * (self.lo + self.hi)

    @property
    def width(self) -> np.ndarray:
        """Widths ``hi - lo`` (rounded up)."""
        return _up(self.hi - self.lo)

    @property
    def mag(self) -> np.ndarray:
        """Magnitudes ``max(|lo|, |hi|)`` (exact)."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def __getitem__(self, index: Any) -> Interval:
        return Interval._raw(self.lo[index], self.hi[index])

    def __repr__(self) -> str:
        return f"Interval(lo={self.lo!r}, hi={self.hi!r})"

    def contains(self, x: Any) -> np.ndarray:
        """Elementwise ``lo <= x <= hi``."""
        x = np.asarray(x, dtype=float)
        return (self.lo <= x) & (x <= self.hi)

    def intersect(self, other: Interval) -> Interval:
        """Elementwise intersection; raises DimensionError if some entry is empty."""
        lo, hi = np.maximum(self.lo, other.lo), np.minimum(self.hi, other.hi)
        if np.any(lo > hi):
            raise DimensionError("interval intersection is empty: the operands enclose "
                                 "disjoint ranges (an enclosure was not sound)")
        return Interval._raw(lo, hi)

    # ---- arithmetic (outward rounded) ----
    def __neg__(self) -> Interval:
        return Interval._raw(-self.hi, -self.lo)

    def __add__(self, other: Any) -> Interval:
        if isinstance(other, Jet):
            return NotImplemented
        o = as_interval(other)
        return Interval._raw(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __sub__(self, other: Any) -> Interval:
        if isinstance(other, Jet):
            return NotImplemented
        o = as_interval(other)
        return Interval._raw(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, other: Any) -> Interval:
        return as_interval(other) - self

    def __mul__(self, other: Any) -> Interval:
        if isinstance(other, Jet):
            return NotImplemented
        if not isinstance(other, Interval):
            c = np.asarray(other, dtype=float)
            p, q = self.lo * c, self.hi * c
            return Interval._raw(_down(np.minimum(p, q)), _up(np.maximum(p, q)))
        p1, p2 = self.lo * other.lo, self.lo * other.hi
        p3, p4 = self.hi * other.lo, self.hi * other.hi
        lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
        hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
        return Interval._raw(_down(lo), _up(hi))

    __rmul__ = __mul__

    def reciprocal(self) -> Interval:
        """``1 / self``; raises DimensionError when an entry contains 0."""
        if np.any((self.lo <= 0.0) & (self.hi >= 0.0)):
            raise DimensionError("interval division: the divisor contains 0 in "
                                 f"{int(np.sum((self.lo <= 0) & (self.hi >= 0)))} entries")
        return Interval._raw(_down(1.0 / self.hi), _up(1.0 / self.lo))

    def __truediv__(self, other: Any) -> Interval:
        if isinstance(other, Jet):
            return NotImplemented
        return self * as_interval(other).reciprocal()

    def __rtruediv__(self, other: Any) -> Interval:
        return as_interval(other) * self.reciprocal()

    def exp(self) -> Interval:
        """``exp`` (monotone), widened for libm's faithful rounding."""
        lo = _down(np.exp(self.lo) * (1.0 - INTERVAL_EXP_REL_ERROR))
        hi = _up(np.exp(self.hi) * (1.0 + INTERVAL_EXP_REL_ERROR))
        return Interval._raw(np.maximum(lo, 0.0), hi)

    def expand(self) -> Interval:
        """Add a trailing axis of length 1 (for broadcasting against derivative arrays)."""
        return Interval._raw(self.lo[..., None], self.hi[..., None])

    def sum(self, axis: int = -1) -> Interval:
        """Sum along ``axis`` (rounded outward once per term, by a sequential loop)."""
        lo = np.moveaxis(self.lo, axis, 0)
        hi = np.moveaxis(self.hi, axis, 0)
        acc = Interval._raw(lo[0], hi[0])
        for k in range(1, lo.shape[0]):
            acc = acc + Interval._raw(lo[k], hi[k])
        return acc


def as_interval(x: Any) -> Interval:
    """``x`` if it is an Interval, else the point interval of the float array ``x``."""
    if isinstance(x, Interval):
        return x
    a = np.asarray(x, dtype=float)
    return Interval._raw(a, a)


def interval_exp(x: Any) -> Any:
    """``exp`` for floats/arrays, Intervals and Jets alike (generic model code calls this)."""
    if isinstance(x, (Interval, Jet)):
        return x.exp()
    return np.exp(x)


class Jet:
    """A value and its gradient with respect to ``n`` variables, both as Intervals.

    ``val`` has shape S, ``der`` shape S + (n,).  Arithmetic with Jets, Intervals and floats
    follows the sum, product, quotient and chain rules.
    """

    __slots__ = ("val", "der")
    __array_ufunc__ = None

    def __init__(self, val: Interval, der: Interval) -> None:
        if der.lo.ndim != val.lo.ndim + 1:
            raise DimensionError(f"Jet derivative must have shape value + (n,); got "
                                 f"{der.shape} for value {val.shape}")
        self.val, self.der = val, der

    @classmethod
    def variables(cls, lo: Any, hi: Any) -> list[Jet]:
        """The ``n`` coordinate functions over boxes ``lo``, ``hi`` of shape (k, n)."""
        lo = np.atleast_2d(np.asarray(lo, dtype=float))
        hi = np.atleast_2d(np.asarray(hi, dtype=float))
        n = lo.shape[1]
        eye = np.eye(n)
        return [cls(Interval(lo[:, i], hi[:, i]),
                    as_interval(np.broadcast_to(eye[i], (lo.shape[0], n)))) for i in range(n)]

    def __neg__(self) -> Jet:
        return Jet(-self.val, -self.der)

    def __add__(self, other: Any) -> Jet:
        if isinstance(other, Jet):
            return Jet(self.val + other.val, self.der + other.der)
        return Jet(self.val + other, self.der)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Jet:
        if isinstance(other, Jet):
            return Jet(self.val - other.val, self.der - other.der)
        return Jet(self.val - other, self.der)

    def __rsub__(self, other: Any) -> Jet:
        return Jet(other - self.val, -self.der)

    def __mul__(self, other: Any) -> Jet:
        if isinstance(other, Jet):
            return Jet(self.val * other.val,
                       self.der * other.val.expand() + other.der * self.val.expand())
        if isinstance(other, Interval):
            return Jet(self.val * other, self.der * other.expand())
        c = np.asarray(other, dtype=float)
        return Jet(self.val * c, self.der * (c[..., None] if c.ndim else c))

    __rmul__ = __mul__

    def reciprocal(self) -> Jet:
        """``1 / self``: derivative ``-der / val^2``."""
        r = self.val.reciprocal()
        return Jet(r, -(self.der * (r * r).expand()))

    def __truediv__(self, other: Any) -> Jet:
        if isinstance(other, Jet):
            return self * other.reciprocal()
        return self * as_interval(other).reciprocal()

    def __rtruediv__(self, other: Any) -> Jet:
        return self.reciprocal() * other

    def exp(self) -> Jet:
        """``exp``: derivative ``exp(val) der``."""
        e = self.val.exp()
        return Jet(e, self.der * e.expand())


Function = Callable[[Sequence[Any]], Sequence[Any]]

#: prove_range evaluates the function at all 2^n corners of the box when n is at most this.
_MAX_CORNER_DIM = 10


def _check_box(lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    if lo.shape != hi.shape or lo.ndim != 2:
        raise DimensionError(f"box bounds must both be (k, n); got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(hi < lo):
        raise DimensionError("box bounds must be finite with lo <= hi")
    return lo, hi


def _enclose(fun: Function, lo: np.ndarray, hi: np.ndarray
             ) -> tuple[Interval, Interval, np.ndarray]:
    """Enclosure, centre enclosure and the overestimation shares |J| (hi - lo), (k, m, n)."""
    c = np.minimum(np.maximum(0.5 * (lo + hi), lo), hi)
    centre = fun([as_interval(c[:, i]) for i in range(lo.shape[1])])
    jets = fun(Jet.variables(lo, hi))
    # the offsets z - c over the box, rounded outward
    offset = Interval._raw(_down(lo - c), _up(hi - c))
    outs = [(f_c + (jet.der * offset).sum(axis=-1)).intersect(jet.val)
            for f_c, jet in zip(centre, jets, strict=True)]
    enc = Interval._raw(np.stack([o.lo for o in outs], axis=1),
                        np.stack([o.hi for o in outs], axis=1))
    cen = Interval._raw(np.stack([o.lo for o in centre], axis=1),
                        np.stack([o.hi for o in centre], axis=1))
    share = np.stack([jet.der.mag * (hi - lo) for jet in jets], axis=1)
    return enc, cen, share


def mean_value_enclosure(fun: Function, lo: Any, hi: Any) -> tuple[Interval, Interval]:
    """Enclosures of ``fun`` over boxes, by the centred form ∩ the natural extension.

    Parameters
    ----------
    fun : callable
        ``fun(args) -> outputs``: ``args`` a list of n Intervals or Jets (one a variable), the
        outputs a list of m of the same kind; built from Interval/Jet operations only.
    lo, hi : (k, n) array_like
        k boxes.

    Returns
    -------
    (enclosure, centre)
        Intervals of shape (k, m): ``fun`` over each box, and ``fun`` at its centre (an
        enclosure of a point value: ``centre.lo`` is a proven lower bound of ``sup fun``).
    """
    lo, hi = _check_box(lo, hi)
    enc, cen, _ = _enclose(fun, lo, hi)
    return enc, cen


@dataclass(frozen=True)
class ProvenRange:
    """Proven outer bounds ``lb <= f <= ub`` over a box and how tight they are (all (m,)).

    Attributes
    ----------
    lb, ub : the proven bounds (every value of f over the box lies between them).
    inner_lb, inner_ub : the extreme values of f at evaluated points (the corners of the box
        and the centres of the boxes of the branch and bound): the true
        infimum lies in [lb, inner_lb], the supremum in [inner_ub, ub].
    n_boxes : boxes evaluated in all; iterations : bisection rounds; gap : ``(ub - inner_ub,
    inner_lb - lb)`` stacked (2, m).
    """

    lb: np.ndarray
    ub: np.ndarray
    inner_lb: np.ndarray
    inner_ub: np.ndarray
    n_boxes: int
    iterations: int

    @property
    def gap(self) -> np.ndarray:
        """How far the proof is from the values seen: rows (upper gap, lower gap)."""
        return np.stack([self.ub - self.inner_ub, self.inner_lb - self.lb])


def prove_range(fun: Function, lo: Any, hi: Any, *, initial_splits: Any = 2,
                rel_tol: float = 0.02, abs_tol: Any = 0.0, max_boxes: int = 200_000,
                batch: int = 4096, progress: Callable[[str], None] | None = None
                ) -> ProvenRange:
    """Proven bounds of every output of ``fun`` over the box ``[lo, hi]`` (branch and bound).

    Parameters
    ----------
    fun : callable
        As for :func:`mean_value_enclosure`.
    lo, hi : (n,) array_like
        The argument box.
    initial_splits : int or (n,) ints
        Uniform grid of boxes to start from, per axis.
    rel_tol, abs_tol : float, (m,)
        A box is refined while its enclosure exceeds the best inner value by more than
        ``max(abs_tol, rel_tol * (inner_ub - inner_lb))`` in an output's sup or inf.
    max_boxes : int
        Budget of box evaluations; when spent, ``NotConvergedError`` (never a weaker bound
        returned silently).
    progress : callable, optional
        Called with one line per round.

    Returns
    -------
    ProvenRange
    """
    lo = np.asarray(lo, dtype=float).reshape(-1)
    hi = np.asarray(hi, dtype=float).reshape(-1)
    _check_box(lo, hi)
    n = lo.size
    splits = np.broadcast_to(np.asarray(initial_splits, dtype=int), (n,))
    if np.any(splits < 1):
        raise DimensionError(f"initial_splits must be >= 1; got {splits}")
    edges = [np.linspace(lo[i], hi[i], splits[i] + 1) for i in range(n)]
    idx = np.stack(np.meshgrid(*[np.arange(s) for s in splits], indexing="ij"),
                   axis=-1).reshape(-1, n)
    blo = np.stack([edges[i][idx[:, i]] for i in range(n)], axis=1)
    bhi = np.stack([edges[i][idx[:, i] + 1] for i in range(n)], axis=1)
    done_ub: np.ndarray | None = None
    done_lb: np.ndarray | None = None
    # The extrema of such errors often sit at corners of the box: evaluating f there first
    # gives the inner values early and lets most boxes close at once.
    corners = np.where(np.array([[(c >> k) & 1 for k in range(n)] for c in range(2 ** n)],
                                dtype=bool), hi, lo) if n <= _MAX_CORNER_DIM else lo[None]
    pts = fun([as_interval(corners[:, i]) for i in range(n)])
    inner_ub = np.array([q.lo.max() for q in pts])
    inner_lb = np.array([q.hi.min() for q in pts])
    n_boxes, rounds = 0, 0
    while blo.shape[0]:
        rounds += 1
        encs, cens, shares = [], [], []
        for s in range(0, blo.shape[0], batch):
            e, c, sh = _enclose(fun, blo[s:s + batch], bhi[s:s + batch])
            encs.append(e)
            cens.append(c)
            shares.append(sh)
        share = np.concatenate(shares)
        n_boxes += blo.shape[0]
        e_lo = np.concatenate([e.lo for e in encs])
        e_hi = np.concatenate([e.hi for e in encs])
        c_lo = np.concatenate([c.lo for c in cens])
        c_hi = np.concatenate([c.hi for c in cens])
        # c_lo <= f(centre) <= c_hi: inner values of sup f and inf f, proven as such.
        top, bot = c_lo.max(axis=0), c_hi.min(axis=0)
        inner_ub, inner_lb = np.maximum(inner_ub, top), np.minimum(inner_lb, bot)
        tol = np.maximum(np.asarray(abs_tol, dtype=float), rel_tol * (inner_ub - inner_lb))
        open_ = np.any((e_hi > inner_ub + tol) | (e_lo < inner_lb - tol), axis=1)
        closed = ~open_
        if np.any(closed):
            ub_c, lb_c = e_hi[closed].max(axis=0), e_lo[closed].min(axis=0)
            done_ub = ub_c if done_ub is None else np.maximum(done_ub, ub_c)
            done_lb = lb_c if done_lb is None else np.minimum(done_lb, lb_c)
        if progress is not None:
            progress(f"prove_range round {rounds}: {blo.shape[0]} boxes, {int(open_.sum())} "
                     f"to split, inner [{inner_lb}, {inner_ub}]")
        if not np.any(open_):
            break
        if n_boxes + 2 * int(open_.sum()) > max_boxes:
            worst = np.max(np.maximum(e_hi[open_] - inner_ub, inner_lb - e_lo[open_]), axis=0)
            raise NotConvergedError(
                f"prove_range: box budget max_boxes={max_boxes} spent with "
                f"{int(open_.sum())} boxes still open (enclosure exceeds the inner values by "
                f"up to {worst}, tolerance {tol}); raise max_boxes or rel_tol",
                iterations=rounds)
        olo, ohi = blo[open_], bhi[open_]
        scale = np.maximum(inner_ub - inner_lb, np.finfo(float).tiny)
        # bisect along the axis with the largest share of the overestimation, summed over
        # the outputs in units of each output's range
        axis = np.argmax((share[open_] / scale[None, :, None]).sum(axis=1), axis=1)
        rows = np.arange(olo.shape[0])
        midpoint = 0.5 * (olo[rows, axis] + ohi[rows, axis])
        left_hi, right_lo = ohi.copy(), olo.copy()
        left_hi[rows, axis] = midpoint
        right_lo[rows, axis] = midpoint
        blo = np.concatenate([olo, right_lo])
        bhi = np.concatenate([left_hi, ohi])
    if done_ub is None or done_lb is None:
        raise NotConvergedError("prove_range: no box was closed", iterations=rounds)
    for arr in (done_lb, done_ub, inner_lb, inner_ub):
        arr.setflags(write=False)
    return ProvenRange(lb=done_lb, ub=done_ub, inner_lb=inner_lb, inner_ub=inner_ub,
                       n_boxes=n_boxes, iterations=rounds)
