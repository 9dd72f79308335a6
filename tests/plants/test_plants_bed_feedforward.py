"""The equilibrium feedforward of the fluidized bed and the bound of its residual."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.errors import DimensionError
from tubempc.plants import (
    FluidizedBedPlant,
    bed_design_model,
    equilibrium_map,
    equilibrium_offset_bound,
)
from tubempc.plants.bed_feedforward import (
    bed_feedforward_input,
    bed_theta_from_weights,
    feedforward_residual,
    feedforward_residual_bound,
)


@pytest.fixture(scope="module")
def model():
    return bed_design_model()


def test_feedforward_is_the_equilibrium_input(model):
    em = equilibrium_map()
    assert np.allclose(bed_feedforward_input(model, em[:, :2]), em[:, 3], atol=1e-9)
    for fk, fh in [(0.83, 1.17), (1.2, 1.2)]:
        u_eq = FluidizedBedPlant(k_p_factor=fk, dH_factor=fh).equilibrium_input()
        assert bed_feedforward_input(model, (fk, fh))[0] == pytest.approx(u_eq - model.u_s)


def test_theta_from_weights_inverts_the_bilinear_weights(model):
    rng = np.random.default_rng(1)
    for _ in range(20):
        th = rng.uniform(0.8, 1.2, 2)
        assert np.allclose(bed_theta_from_weights(model, model.weights(*th)), th)
    with pytest.raises(DimensionError, match="lam"):
        bed_theta_from_weights(model, [0.5, 0.5])


def test_feedforward_removes_the_temperature_offset(model):
    g = np.linspace(0.8, 1.2, 9)
    th = np.array([(a, b) for a in g for b in g])
    r = feedforward_residual(model, th, np.zeros((len(th), 2)), np.zeros(len(th)))
    offset = equilibrium_offset_bound(model)
    assert np.abs(r[:, 1]).max() < 0.1 * max(-offset.lb[1], offset.ub[1])
    assert np.abs(r[:, 1]).max() < 0.1  # K per 60 s sample, against ~1.2 K without u_ff


def test_residual_bound_holds_on_fresh_samples(model):
    xb, ub = np.array([2.0, 6.0]), 12.2
    bound = feedforward_residual_bound(model, -xb, xb, [-ub], [ub])
    rng = np.random.default_rng(7)
    k = 1500
    x = rng.uniform(-xb, xb, (k, 2))
    u = rng.uniform(-ub, ub, k)
    th = rng.uniform(0.8, 1.2, (k, 2))
    corners = rng.random(k) < 0.3  # a share at box vertices, where the extremes sit
    x[corners] = np.sign(x[corners]) * xb
    u[corners] = np.sign(u[corners]) * ub
    r = feedforward_residual(model, th, x, u)
    assert np.all(r >= bound.lb) and np.all(r <= bound.ub)
    assert np.all(bound.lb <= bound.sampled_lb) and np.all(bound.sampled_ub <= bound.ub)


def test_residual_rejects_bad_arguments(model):
    with pytest.raises(DimensionError, match="theta"):
        feedforward_residual(model, [[1.5, 1.0]], [[0.0, 0.0]], [0.0])
    with pytest.raises(DimensionError, match="shapes"):
        feedforward_residual(model, [[1.0, 1.0]], [[0.0, 0.0, 0.0]], [0.0])
    with pytest.raises(DimensionError, match="theta"):
        bed_feedforward_input(model, [[1.0, np.nan]])
    with pytest.raises(DimensionError, match="lower <= upper"):
        feedforward_residual_bound(model, [1, -1], [-1, 1], [-1], [1])
