"""B(lam) varying through the scheduled family: with_common_input moves (B(lam) - Bbar) u into
W (docs/theory.md, "B(theta) varying"); the design then holds on the ORIGINAL plant.

The systems: a 2-state positioning loop with an actuator gain uncertain by +-25 % (not in the
repo), and the library's Mayne 2006 double integrator (B varies with lambda)."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.errors import DimensionError
from tubempc.scheduled import ScheduledTubeMPC, input_spread, with_common_input
from tubempc.sets import Polytope
from tubempc.sim import LPVPlant, RandomUniform, VertexSwitching, simulate
from tubempc.systems import LPVSystem
from tubempc.systems.library import mayne2006_double_integrator


def _actuator_system() -> LPVSystem:
    A = np.array([[1.0, 0.1], [0.0, 0.95]])
    B = np.array([[0.005], [0.1]])
    return LPVSystem([A, A], [0.75 * B, 1.25 * B], [np.array([[1.0, 0.0]])] * 2,
                     X=Polytope.box([-2, -2], [2, 2]), U=Polytope.box([-1], [1]),
                     W=Polytope.box([-0.002, -0.004], [0.002, 0.004]),
                     V=Polytope.box([-0.002], [0.002]))


def test_the_spread_is_exactly_the_set_of_input_errors():
    """Sampled sum_j lam_j (B_j - Bbar) u lie in the spread, and its vertices are attained."""
    s = _actuator_system()
    spread = input_spread(s)
    Bs = np.array([np.asarray(b) for b in s.B])
    Bbar = 0.5 * (Bs[0] + Bs[1])
    rng = np.random.default_rng(0)
    lam = rng.dirichlet(np.ones(2), 2000)
    u = rng.uniform(-1, 1, (2000, 1))
    pts = np.einsum("kj,jab,kb->ka", lam, Bs - Bbar, u)
    assert spread.contains_points(pts).all()
    corner = np.asarray((Bs[1] - Bbar) @ np.array([1.0]))
    assert spread.contains(corner) and not spread.contains(1.01 * corner)


def test_a_design_for_the_common_input_model_holds_on_the_original_plant():
    s = _actuator_system()
    model = with_common_input(s)
    assert np.array_equal(np.asarray(model.B[0]), np.asarray(model.B[1]))
    assert model.W.contains_points(s.W.vertices).all()  # W' contains W
    assert model.W.volume > s.W.volume
    d = ScheduledTubeMPC.design(model, np.diag([1.0, 0.1]), 0.1,
                                Polytope.box([-0.01, -0.05], [0.01, 0.05]),
                                observer_gains=None, starts=[[1.5, 0.0]])
    assert d.start_margin([1.5, 0.0]) >= 0
    plant = LPVPlant(s)  # the real system: B(lam) varying, the original W
    rng = np.random.default_rng(4)
    V = d.stages[0].domain.vertices
    for j in range(30):
        xhat0 = np.array([1.5, 0.0]) if j == 0 else rng.dirichlet(np.ones(len(V))) @ V
        err = d.initial_error.sample(1, rng)[0]
        scenario = RandomUniform(s) if j % 2 else VertexSwitching(s, period=1 + j % 3)
        res = simulate(plant, d.controller(xhat0), xhat0 + err, xhat0, 40, scenario,
                       rng=int(rng.integers(2**31)))
        assert sum(res.violations().values()) == 0, (j, res.violations())


def test_without_the_spread_the_same_gains_leave_the_tube():
    """The control: the same structure designed on (A_j, Bbar) with the ORIGINAL W (the input
    error ignored) is flagged on the real plant under vertex switching at full input."""
    s = _actuator_system()
    model = with_common_input(s)
    naive = LPVSystem(list(model.A), list(model.B), list(model.C), X=s.X, U=s.U, W=s.W,
                      V=s.V)
    d = ScheduledTubeMPC.design(naive, np.diag([1.0, 0.1]), 0.1,
                                Polytope.box([-0.01, -0.05], [0.01, 0.05]),
                                observer_gains=None, starts=[[1.5, 0.0]])
    plant = LPVPlant(s)
    flagged = 0
    for period in (1, 2, 3, 5, 8, 13):
        res = simulate(plant, d.controller(np.array([1.5, 0.0])), np.array([1.5, 0.0]),
                       np.array([1.5, 0.0]), 40, VertexSwitching(s, period=period), rng=period)
        flagged += sum(res.violations().values()) > 0
    assert flagged > 0


def test_a_varying_B_is_refused_with_the_way_out_named():
    s = mayne2006_double_integrator()
    with pytest.raises(DimensionError, match="with_common_input"):
        ScheduledTubeMPC.design(s, np.eye(2), 0.01, Polytope.box([-0.05] * 2, [0.05] * 2),
                                observer_gains=None)
    model = with_common_input(s)  # the model the message points to: B common, W larger
    assert all(np.array_equal(np.asarray(b), np.asarray(model.B[0])) for b in model.B)
    assert model.W.volume > s.W.volume


def test_bad_arguments():
    s = _actuator_system()
    with pytest.raises(DimensionError, match="B_common"):
        with_common_input(s, np.zeros((3, 1)))
    with pytest.raises(DimensionError, match="B_common"):
        with_common_input(s, [[np.nan], [0.1]])
