"""LPV design model of the fluidized bed and its equilibrium-offset and linearisation bounds."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.plants.fluidized_bed import DEFAULT_FLUIDIZED_BED as P
from tubempc.plants.fluidized_bed import FluidizedBedPlant
from tubempc.plants.fluidized_bed_lpv import (
    bed_design_model,
    equilibrium_map,
    equilibrium_offset_bound,
    linearisation_error,
    linearisation_error_bound,
)
from tubempc.plants.lpv import bed_lpv_system, box_sum, cstr_lpv_system

# A small region: the linearisation error's proof is the costliest of the bed's bounds
# (fluidized_bed_lpv.linearisation_error_bound, notes on rel_tol).
X_LB, X_UB = np.array([-0.5, -1.0]), np.array([0.5, 1.0])
U_LB, U_UB = np.array([-3.0]), np.array([3.0])


@pytest.fixture(scope="module")
def model():
    return bed_design_model()


@pytest.fixture(scope="module")
def lin_bound(model):
    return linearisation_error_bound(model, X_LB, X_UB, U_LB, U_UB)


def test_design_model_shapes_and_exact_jacobian_weights(model):
    assert model.A.shape == (4, 2, 2) and model.B.shape == (4, 2, 1) and model.C.shape == (4, 1, 2)
    np.testing.assert_allclose(model.C[:, 0], [[0.0, 1.0]] * 4)
    assert model.dt_s == 60.0
    rng = np.random.default_rng(3)
    for _ in range(10):
        fk, fh = rng.uniform(0.8, 1.2, 2)
        lam = model.weights(fk, fh)
        Ac, _ = FluidizedBedPlant(P, fk, fh).jacobian(model.x_s, model.u_s)
        np.testing.assert_allclose(np.tensordot(lam, model.Ac, axes=1), Ac, rtol=1e-12,
                                   atol=1e-15)
    # the box of the design model contains the operating point in its interior
    assert np.all(model.x_lb < 0) and np.all(model.x_ub > 0)
    assert model.u_lb[0] < 0 < model.u_ub[0]


def test_error_vanishes_at_the_operating_point(model):
    th = np.array([[0.8, 1.2], [1.0, 1.0], [1.2, 1.2]])
    r = linearisation_error(model, th, np.zeros((3, 2)), np.zeros(3))
    np.testing.assert_allclose(r, 0.0, atol=1e-14)


def test_linearisation_bound_contains_fresh_random_samples(model, lin_bound):
    rng = np.random.default_rng(2024)   # not the bound's seed
    n = 1500
    lo = np.r_[X_LB, U_LB, model.box.lower]
    hi = np.r_[X_UB, U_UB, model.box.upper]
    pts = lo + (hi - lo) * rng.random((n, 5))
    corner = rng.random(n) < 0.3
    pts[corner, :3] = np.where(rng.random((corner.sum(), 3)) < 0.5, lo[:3], hi[:3])
    r = linearisation_error(model, pts[:, 3:], pts[:, :2], pts[:, 2])
    assert np.all(r <= lin_bound.ub) and np.all(r >= lin_bound.lb)
    assert np.all(lin_bound.margin >= 0)
    # the values the proof attained are values of r: no fresh sample lies far beyond them
    assert np.all(lin_bound.sampled_ub >= r.max(axis=0) - 1e-3)
    assert np.all(lin_bound.sampled_lb <= r.min(axis=0) + 1e-3)


def test_linearisation_error_is_second_order_in_the_region(model):
    """At the nominal parameter the error is the Taylor remainder: halving the region
    divides it by about four."""
    th = np.array([[1.0, 1.0]])
    x, u = np.array([[1.5, 2.5]]), np.array([8.0])
    r1 = linearisation_error(model, th, x, u)
    r2 = linearisation_error(model, th, x / 2, u / 2)
    ratio = np.abs(r1) / np.abs(r2)
    assert np.all((ratio > 3.5) & (ratio < 4.5))


def test_offset_bound_and_equilibrium_map(model):
    off = equilibrium_offset_bound(model)
    rng = np.random.default_rng(5)
    th = rng.uniform(0.8, 1.2, (300, 2))
    d = np.array([FluidizedBedPlant(P, fk, fh).step(model.x_s, model.u_s, 0.0, model.dt_s)
                  for fk, fh in th]) - model.x_s
    assert np.all(d <= off.ub) and np.all(d >= off.lb)
    emap = equilibrium_map()
    nominal = emap[(emap[:, 0] == 1.0) & (emap[:, 1] == 1.0)][0]
    np.testing.assert_allclose(nominal[2:4], 0.0, atol=1e-12)
    # more heat (k_p dH larger) needs colder inlet air; every theta stays inside U
    order = np.argsort(emap[:, 4])
    assert np.all(np.diff(emap[order, 3]) < 1e-9)
    assert np.all(emap[:, 3] > model.u_lb[0]) and np.all(emap[:, 3] < model.u_ub[0])


def test_lpv_wrappers(model, lin_bound):
    off = equilibrium_offset_bound(model)
    sys = bed_lpv_system(model, (off.lb, off.ub), (lin_bound.lb, lin_bound.ub))
    assert sys.n_vertices == 4 and sys.nx == 2 and sys.nu == 1 and sys.ny == 1
    w_lb, w_ub = box_sum((-model.w_inlet, model.w_inlet), (off.lb, off.ub),
                         (lin_bound.lb, lin_bound.ub))
    lb, ub = sys.W.bounding_box()
    np.testing.assert_allclose(lb, w_lb, rtol=1e-9)
    np.testing.assert_allclose(ub, w_ub, rtol=1e-9)
    np.testing.assert_allclose(sys.nominal_weights, 0.25)
    csys = cstr_lpv_system(([-0.001, -0.002], [0.001, 0.002]))
    assert csys.n_vertices == 4
    np.testing.assert_allclose(csys.W.bounding_box()[1], [0.011, 0.012], rtol=1e-9)
