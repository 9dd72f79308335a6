"""Interval arithmetic, interval derivatives, proven ranges, and the bed's proven error bounds."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest

from tubempc.errors import DimensionError, NotConvergedError
from tubempc.plants import bed_design_model
from tubempc.plants.bed_enclosure import bed_residual_function
from tubempc.plants.bed_feedforward import feedforward_residual, feedforward_residual_bound
from tubempc.plants.fluidized_bed_lpv import equilibrium_offset_bound, linearisation_error
from tubempc.plants.intervals import (
    Interval,
    Jet,
    as_interval,
    interval_exp,
    mean_value_enclosure,
    prove_range,
)
from tubempc.tolerances import BED_TWIN_ROUNDING_ALLOWANCE

# The case-3 design box (designs.CASE_3: |x| <= (2, 6), |u| <= 12 + 0.2 inlet).
XB = np.array([2.0, 6.0])
UB = 12.2


def _random_intervals(rng, n, lo=-3.0, hi=3.0, positive=False):
    a = rng.uniform(lo, hi, (2, n))
    if positive:
        a = np.abs(a) + 0.1
    return Interval(a.min(axis=0), a.max(axis=0))


def _points_in(rng, iv, k=5):
    t = rng.random((k,) + iv.shape)
    return iv.lo + t * (iv.hi - iv.lo)


def test_interval_operations_enclose_random_evaluations():
    rng = np.random.default_rng(11)
    a, b = _random_intervals(rng, 400), _random_intervals(rng, 400)
    p = _random_intervals(rng, 400, positive=True)
    cases = [(a + b, lambda x, y, q: x + y), (a - b, lambda x, y, q: x - y),
             (a * b, lambda x, y, q: x * y), (a / p, lambda x, y, q: x / q),
             (3.0 - a * 2.5, lambda x, y, q: 3.0 - x * 2.5), (1.0 / p, lambda x, y, q: 1.0 / q),
             (interval_exp(a), lambda x, y, q: np.exp(x)), (-(b * p), lambda x, y, q: -(y * q))]
    xs, ys, qs = _points_in(rng, a), _points_in(rng, b), _points_in(rng, p)
    for enc, f in cases:
        vals = f(xs, ys, qs)
        assert np.all(enc.contains(vals))
    # the interval of a product over a box is the hull of the corner products (no more)
    prod = a * b
    corners = np.stack([a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi])
    assert np.all(prod.lo <= corners.min(axis=0)) and np.all(prod.hi >= corners.max(axis=0))
    assert np.all(prod.lo >= np.nextafter(np.nextafter(corners.min(axis=0), -np.inf), -np.inf))


def test_outward_rounding_encloses_the_exact_real_result():
    """Rational arithmetic decides: round-to-nearest alone would miss the exact result."""
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-1, 1, 300), rng.uniform(0.1, 1, 300)
    missed_by_nearest = 0
    for op, exact in [("add", lambda s, t: s + t), ("mul", lambda s, t: s * t),
                      ("div", lambda s, t: s / t)]:
        X, Y = as_interval(x), as_interval(y)
        enc = {"add": X + Y, "mul": X * Y, "div": X / Y}[op]
        near = {"add": x + y, "mul": x * y, "div": x / y}[op]
        for k in range(x.size):
            e = exact(Fraction(x[k]), Fraction(y[k]))
            assert Fraction(enc.lo[k]) <= e <= Fraction(enc.hi[k])
            missed_by_nearest += Fraction(near[k]) != e
    assert missed_by_nearest > 100  # the rounding is real, so the test can fail
    # exp at points against math.exp
    z = rng.uniform(-50, 5, 500)
    ez = interval_exp(as_interval(z))
    assert all(ez.lo[k] <= math.exp(z[k]) <= ez.hi[k] for k in range(z.size))


def test_interval_rejects_bad_input():
    with pytest.raises(DimensionError, match="lo <= hi"):
        Interval([1.0, 2.0], [0.0, 3.0])
    with pytest.raises(DimensionError, match="finite"):
        Interval([np.nan])
    with pytest.raises(DimensionError, match="contains 0"):
        Interval(-1.0, 1.0).reciprocal()
    with pytest.raises(DimensionError, match="empty"):
        Interval(0.0, 1.0).intersect(Interval(2.0, 3.0))


def test_jets_enclose_the_gradient_over_a_box():
    def f(z):
        x, y = z
        return [interval_exp(x * y) / (1.0 + x * x), x - y * y * 0.5]

    rng = np.random.default_rng(2)
    lo = rng.uniform(-1, 0.5, (50, 2))
    hi = lo + rng.uniform(0.01, 0.5, (50, 2))
    out = f(Jet.variables(lo, hi))
    for _ in range(20):
        x = lo[:, 0] + rng.random(50) * (hi[:, 0] - lo[:, 0])
        y = lo[:, 1] + rng.random(50) * (hi[:, 1] - lo[:, 1])
        e = np.exp(x * y)
        d = 1.0 + x * x
        grad0 = np.stack([(y * e * d - e * 2 * x) / d ** 2, x * e / d], axis=1)
        grad1 = np.stack([np.ones(50), -y], axis=1)
        assert np.all(out[0].der.contains(grad0)) and np.all(out[1].der.contains(grad1))
        assert np.all(out[0].val.contains(e / d))


def _vdp_step(z, h=0.05, mu=1.5):
    """One RK4 step of the Van der Pol oscillator (not in the repo) minus its linearisation
    at the origin: the same kind of error the bed's bounds prove."""
    x, v = z

    def rhs(a, b):
        return b, mu * (1.0 - a * a) * b - a

    k1 = rhs(x, v)
    k2 = rhs(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
    k3 = rhs(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
    k4 = rhs(x + h * k3[0], v + h * k3[1])
    x1 = x + (h / 6.0) * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    v1 = v + (h / 6.0) * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    # minus the explicit-Euler linear map, so that the result is small and nonlinear
    return [x1 - (x + h * v), v1 - (v + h * (mu * v - x))]


def test_prove_range_on_a_system_outside_the_repo():
    lo, hi = np.array([-2.0, -3.0]), np.array([2.0, 3.0])
    res = prove_range(_vdp_step, lo, hi, initial_splits=2, rel_tol=0.02)
    rng = np.random.default_rng(8)
    z = lo + (hi - lo) * rng.random((10_000, 2))
    z = np.vstack([z, np.array(list(itertools.product(*zip(lo, hi, strict=True))))])
    vals = np.stack([np.asarray(o) for o in _vdp_step([z[:, 0], z[:, 1]])], axis=1)
    assert np.all(vals <= res.ub) and np.all(vals >= res.lb)
    span = vals.max(axis=0) - vals.min(axis=0)
    # tight: the proof lies within 3 % of the range of the sampled values on each side
    assert np.all(res.ub - vals.max(axis=0) <= 0.03 * span)
    assert np.all(vals.min(axis=0) - res.lb <= 0.03 * span)
    with pytest.raises(NotConvergedError, match="max_boxes"):
        prove_range(_vdp_step, lo, hi, rel_tol=1e-9, max_boxes=12)


def test_mean_value_form_beats_the_natural_extension():
    lo, hi = np.array([[1.0, 1.0]]), np.array([[1.5, 1.5]])
    enc, centre = mean_value_enclosure(_vdp_step, lo, hi)
    natural = _vdp_step([Interval(lo[:, 0], hi[:, 0]), Interval(lo[:, 1], hi[:, 1])])
    width_mv = enc.hi - enc.lo
    width_nat = np.array([natural[0].hi - natural[0].lo, natural[1].hi - natural[1].lo]).T
    assert np.all(width_mv < 0.25 * width_nat)
    assert np.all(centre.lo <= enc.hi) and np.all(centre.hi >= enc.lo)


@pytest.fixture(scope="module")
def model():
    return bed_design_model()


def test_bed_enclosure_contains_the_twin(model):
    """Point enclosures of the generic RK4 map hold the twin's float values, within 1e-10."""
    fun = bed_residual_function(model, "feedforward")
    rng = np.random.default_rng(3)
    lo = np.r_[-XB, -UB, model.box.lower]
    hi = np.r_[XB, UB, model.box.upper]
    z = lo + (hi - lo) * rng.random((500, 5))
    enc = fun([as_interval(z[:, i]) for i in range(5)])
    twin = feedforward_residual(model, z[:, 3:], z[:, :2], z[:, 2])
    for k in range(2):
        assert np.all(enc[k].lo - BED_TWIN_ROUNDING_ALLOWANCE <= twin[:, k])
        assert np.all(twin[:, k] <= enc[k].hi + BED_TWIN_ROUNDING_ALLOWANCE)
        assert np.max(enc[k].hi - enc[k].lo) < 1e-10
    lin = bed_residual_function(model, "linearisation")
    enc = lin([as_interval(z[:, i]) for i in range(5)])
    twin = linearisation_error(model, z[:, 3:], z[:, :2], z[:, 2])
    assert all(np.all(enc[k].lo - 1e-9 <= twin[:, k]) and np.all(twin[:, k] <= enc[k].hi + 1e-9)
               for k in range(2))


def test_feedforward_residual_bound_is_proven_and_tight(model):
    """The proven bound holds at 10^4 random points and all 32 corners of the case-3 box, and
    lies within 5 % of the sampled range beyond the sampled extremes.  Measured (rel_tol 0.03,
    31,502 boxes, ~35 s): proven [-0.1967, -0.0617] .. [0.1503, 0.2541] against sampled
    [-0.1910, -0.0509] .. [0.1458, 0.2453]: gaps 1.3-3.6 % of the sampled range, the T upper
    bound 1.036 times the sampled maximum; the old sampled bound with the Lipschitz safety
    factor was 0.410 in T (1.67 times)."""
    bound = feedforward_residual_bound(model, -XB, XB, [-UB], [UB])
    rng = np.random.default_rng(2026)
    lo = np.r_[-XB, -UB, model.box.lower]
    hi = np.r_[XB, UB, model.box.upper]
    z = lo + (hi - lo) * rng.random((10_000, 5))
    z = np.vstack([z, np.array(list(itertools.product(*zip(lo, hi, strict=True))))])
    r = feedforward_residual(model, z[:, 3:], z[:, :2], z[:, 2])
    assert np.all(r <= bound.ub) and np.all(r >= bound.lb)
    smax, smin = r.max(axis=0), r.min(axis=0)
    span = smax - smin
    assert np.all(bound.ub - smax <= 0.05 * span) and np.all(smin - bound.lb <= 0.05 * span)
    # the slack: within the W the sampled design used (0.08 mol/m3, 0.17 K margins)
    assert bound.ub[1] <= 0.41026741 and bound.lb[0] >= -0.2719683


def test_offset_bound_is_proven(model):
    off = equilibrium_offset_bound(model)
    g = np.linspace(0.8, 1.2, 41)
    th = np.array(list(itertools.product(g, g)))
    d = bed_residual_function(model, "offset")
    enc = d([as_interval(np.zeros(len(th))), as_interval(np.zeros(len(th))),
             as_interval(np.zeros(len(th))), as_interval(th[:, 0]), as_interval(th[:, 1])])
    vals = np.stack([enc[0].mid, enc[1].mid], axis=1)
    assert np.all(vals >= off.lb) and np.all(vals <= off.ub)
    assert np.all(off.ub - vals.max(axis=0) <= 0.03 * (vals.max(axis=0) - vals.min(axis=0)))
