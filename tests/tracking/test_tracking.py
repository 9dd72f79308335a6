"""Tube MPC for tracking (issue 17, docs/theory.md "Tracking"): certificate, explicit law
against the on-line QP, closed loops with reference jumps, unreachable references."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.sets import Polytope, scale_about
from tubempc.sim.scenarios import Adversarial, RandomUniform, VertexSwitching
from tubempc.tolerances import CERTIFICATE_MARGIN
from tubempc.tracking import certify_tracking, steady_state_map

from .loops import run


def _names(design):
    return {c.name for c in design.certificate}


@pytest.mark.parametrize("which", ["case11_tracking", "coupled_tracking"])
def test_certificate_holds_with_every_condition_named(which, request):
    d = request.getfixturevalue(which)
    assert {"E0", "E1", "E2", "C1", "C2", "T1-X", "T1-U", "F1-X", "F1-U", "F1-inv", "TR-inv",
            "TR-0", "TR-X", "TR-U", "TR-SS"} <= _names(d)
    assert sum(c.name == "TR-SS" for c in d.certificate) == d.system.n_vertices
    assert all(c.margin >= CERTIFICATE_MARGIN for c in d.certificate), \
        min(d.certificate, key=lambda c: c.margin)


def test_certificate_rejects_steady_states_beyond_the_stage_N_region(case11_tracking):
    d = case11_tracking
    lo, hi = d.theta_set.vertices.min(), d.theta_set.vertices.max()
    wide = Polytope.box([lo], [hi + 0.5])  # x1 = theta + Delta then exceeds Xbar_N
    certs = {c.name: c.margin for c in certify_tracking(d.system, d.stages[-1], d.K_f,
                                                         d.steady, d.delta, wide)}
    assert certs["TR-X"] < -0.4


def test_certificate_catches_the_mismatch_of_far_steady_states(coupled_tracking):
    """Steady states beyond the region the tubes bound the mismatch over (|x2| <= 5, i.e.
    |theta| <= 2.5): the stationary control tube no longer holds (A_j - Abar) xs."""
    d = coupled_tracking
    certs = [c for c in certify_tracking(d.system, d.stages[-1], d.K_f, d.steady, d.delta,
                                         Polytope.box([-3.5], [3.5])) if c.name == "TR-SS"]
    assert len(certs) == 2 and max(c.margin for c in certs) < 0
    inside = [c for c in d.certificate if c.name == "TR-SS"]
    assert min(c.margin for c in inside) >= CERTIFICATE_MARGIN


def test_steady_state_manifold_of_the_nominal_model(case11_tracking, coupled_tracking):
    for d, Mx, Mu in ((case11_tracking, [[1.0], [0.0]], [[0.0]]),
                      (coupled_tracking, [[1.0], [2.0]], [[0.2]])):
        s = d.system
        np.testing.assert_allclose(d.steady.Mx, Mx, atol=1e-12)
        np.testing.assert_allclose(d.steady.Mu, Mu, atol=1e-12)
        resid = (s.A_nominal - np.eye(s.nx)) @ d.steady.Mx + s.B_nominal @ d.steady.Mu
        assert np.max(np.abs(resid)) < 1e-12
    # a 3-state system with 2 inputs and 2 tracked outputs: theta is the steady output
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(3, 3)) * 0.4, rng.normal(size=(3, 2))
    E = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    ss = steady_state_map(A, B, E)
    np.testing.assert_allclose(E @ ss.Mx, np.eye(2), atol=1e-10)
    np.testing.assert_allclose((A - np.eye(3)) @ ss.Mx + B @ ss.Mu, 0.0, atol=1e-10)


def test_reference_enters_the_cost_only(case11_tracking):
    """The argument for reference jumps: the feasible set does not depend on r."""
    d = case11_tracking
    rng = np.random.default_rng(0)
    refs = np.linspace(-30.0, 3.0, 7)
    for i in range(1, d.n_stages + 1):
        p = d.stage_problem(i)
        assert np.all(p.B[:, d.system.nx:] == 0.0)
        law = d.stages[i - 1].law
        for x in rng.uniform([-50.0, -10.0], [3.0, 3.0], size=(40, 2)):
            feasible = {law.evaluate(np.r_[x, r]) is not None for r in refs}
            assert len(feasible) == 1, f"stage {i}, xhat {x}: feasibility depends on r"


@pytest.mark.parametrize("which", ["case11_tracking", "coupled_tracking"])
def test_explicit_law_matches_the_online_qp(which, request):
    d = request.getfixturevalue(which)
    for i, st in enumerate(d.stages, start=1):
        rep = st.law.solution.verify(400, rng=i, lp_check=False)
        assert rep.n_feasible > 50, f"stage {i}: too few feasible samples ({rep.n_feasible})"
        assert rep.misses == 0 and rep.false_positives == 0, f"stage {i}: {rep}"
        assert rep.max_error_z <= 1e-6, f"stage {i}: law differs from the QP by " \
            f"{rep.max_error_z:.3e}"


def test_online_qp_and_law_agree_on_theta_at_jumps(case11_tracking):
    """theta (the artificial steady state) from the law and from the on-line QP, at estimates
    of a closed loop and references across the range (incl. unreachable ones)."""
    d = case11_tracking
    p = d.stage_problem(d.n_stages)
    for x in ([-10.0, 0.0], [0.5, 0.2], [-40.0, -1.0]):
        for r in (-30.0, -12.0, 0.5, 2.0, 3.0):
            z, _ = p.online_qp(np.r_[x, r])
            out = d.stages[-1].law.evaluate(np.r_[x, r])
            assert (z is None) == (out is None)
            if z is not None:
                assert abs(z[-1] - out[-1]) < 1e-6


def test_closest_admissible_steady_state(case11_tracking):
    d = case11_tracking
    top = float(d.theta_set.vertices.max())
    assert 0.5 < top < 3.0  # below X's bound x1 <= 3: references near 3 are unreachable
    assert d.closest_admissible([3.0])[0] == pytest.approx(top, abs=1e-9)
    assert d.closest_admissible([-10.0])[0] == pytest.approx(-10.0, abs=1e-9)


def _segments(levels, length):
    return np.repeat(np.asarray(levels, float), length)[:, None]


def test_reference_jumps_with_an_unreachable_reference_case11(case11_tracking):
    """-10 -> 3 (unreachable) -> -25 -> 0, 40 steps each, from the report's far start."""
    d = case11_tracking
    levels, length = (-10.0, 3.0, -25.0, 0.0), 40
    chk = run(d, np.array([-3.0, -8.0]), np.array([0.4, -0.4]), _segments(levels, length),
              len(levels) * length, RandomUniform(d.system), rng=7)
    res, thetas = chk.result, np.array(chk.loop.thetas)
    St, Sb = d.stages[-1].estimation_tube, d.stages[-1].control_tube
    for j, r in enumerate(levels):
        k = (j + 1) * length - 1
        target = d.closest_admissible([r])
        assert abs(thetas[k, 0] - target[0]) < 1e-3, f"segment r={r}: theta {thetas[k]}"
        xs = d.steady.state(target)
        assert np.max(np.abs(res.xbar[k] - xs)) < 1e-2
        # x ends in xs + Sb_N + St_N (by LP: the support of the sum in every row of X's box)
        D = np.vstack([np.eye(2), -np.eye(2)])
        bound = D @ xs + Sb.support(D) + St.support(D) + 1e-2
        assert np.all(D @ res.x[k] <= bound), f"segment r={r}: x {res.x[k]} outside the tube"
    assert thetas[2 * length - 1, 0] < 3.0 - 1.0  # the unreachable 3 gives theta_max < 2


SCENARIOS = {"random": RandomUniform, "switching": VertexSwitching, "adversarial": Adversarial}


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_recursive_feasibility_under_random_reference_jumps(case11_tracking, scenario):
    d = case11_tracking
    rng = np.random.default_rng({"random": 1, "switching": 2, "adversarial": 3}[scenario])
    runs = 10 if scenario == "adversarial" else 40
    for _ in range(runs):
        xhat0 = _start(d, rng)
        error = rng.uniform(-0.5, 0.5, 2)
        jumps = np.sort(rng.choice(np.arange(1, 60), size=4, replace=False))
        levels = rng.uniform(-30.0, 3.0, size=5)
        ref = np.array([levels[np.searchsorted(jumps, k, side="right")] for k in range(60)])
        run(d, xhat0, error, ref[:, None], 60, SCENARIOS[scenario](d.system), rng=rng)


def _start(d, rng):
    from .loops import random_start

    return random_start(d, rng, ([-20.0, -8.0], [2.0, 2.0]))


def test_coupled_system_tracks_with_mismatch_at_the_steady_state(coupled_tracking):
    """The system not in the repository: steady states with (A_j - Abar) xs != 0, jumps
    across the admissible range and to unreachable references (|r| up to 12, |theta| <= ~1.5),
    vertex switching."""
    d = coupled_tracking
    rng = np.random.default_rng(11)
    levels, length = (1.0, 12.0, -12.0, -0.5), 40
    chk = run(d, np.array([0.5, -0.5]), np.array([0.04, -0.04]), _segments(levels, length),
              len(levels) * length, VertexSwitching(d.system), rng=rng)
    thetas = np.array(chk.loop.thetas)
    for j, r in enumerate(levels):
        k = (j + 1) * length - 1
        assert abs(thetas[k, 0] - d.closest_admissible([r])[0]) < 1e-3
    for _ in range(30):
        from .loops import random_start

        xhat0 = random_start(d, rng, ([-3.0, -3.0], [3.0, 3.0]))
        ref = np.repeat(rng.uniform(-12.0, 12.0, size=(5, 1)), 10, axis=0)
        run(d, xhat0, rng.uniform(-0.05, 0.05, 2), ref, 50, RandomUniform(d.system), rng=rng)


@pytest.mark.slow
def test_many_runs_with_random_reference_jumps(case11_tracking):
    d = case11_tracking
    rng = np.random.default_rng(2026)
    for n in range(300):
        xhat0 = _start(d, rng)
        ref = np.repeat(rng.uniform(-30.0, 3.0, size=(8, 1)), 10, axis=0)
        scenario = (RandomUniform, VertexSwitching)[n % 2](d.system)
        run(d, xhat0, rng.uniform(-0.5, 0.5, 2), ref, 80, scenario, rng=rng)


def test_delta_is_the_scaled_terminal_set(case11_tracking):
    d = case11_tracking
    expect = scale_about(d.terminal_set, np.zeros(2), d.terminal_fraction)
    assert d.delta <= expect and expect <= d.delta


@pytest.mark.slow
def test_case_1_1_script_runs_clean(tmp_path, capsys):
    from tubempc.cases.case_1_1_tracking import main

    assert main(["--out", str(tmp_path), "--runs", "4"]) == 0
    out = capsys.readouterr().out
    assert "0 violations in 320 steps" in out
    assert (tmp_path / "tracking-case-1-1.png").stat().st_size > 10_000


def test_more_tracked_outputs_than_steady_state_dimensions():
    """y_r = x (nr = 2) on case 1.1, whose steady states are (theta, 0): a reference with
    r2 != 0 is unreachable in r2, and the closest admissible steady state is theta = r1."""
    from tubempc.cases import designs
    from tubempc.tracking import TrackingTubeMPC

    tubes = designs.case_1_1_tubes()
    d = TrackingTubeMPC.design(tubes.system, np.eye(2), [[0.01]],
                               reference_range=Polytope.box([-30.0, -2.0], [3.0, 2.0]),
                               offset_weight=np.eye(2), tubes=tubes, horizon=10)
    np.testing.assert_allclose(d.steady.G, [[1.0], [0.0]], atol=1e-12)
    assert d.closest_admissible([-5.0, 1.5])[0] == pytest.approx(-5.0, abs=1e-9)
    assert d.feasible([-3.0, -8.0]) and not d.feasible([-49.9, -20.0])
    ref = np.repeat([[-5.0, 1.5], [-15.0, -2.0]], 40, axis=0)
    chk = run(d, np.array([-3.0, -8.0]), np.array([0.4, -0.4]), ref, 80,
              RandomUniform(d.system), rng=4)
    th = np.array(chk.loop.thetas)[:, 0]
    assert abs(th[39] + 5.0) < 1e-3 and abs(th[79] + 15.0) < 1e-3


def test_steady_state_mismatch_is_reported(case11_tracking, coupled_tracking):
    """Zero in case 1.1 (xs2 = 0); 0.02 * 2 * max|theta| in the coupled system."""
    assert case11_tracking.info["steady_state_mismatch"] == [0.0, 0.0]
    top = float(np.max(np.abs(coupled_tracking.theta_set.vertices)))
    np.testing.assert_allclose(coupled_tracking.info["steady_state_mismatch"],
                               [0.04 * top] * 2, rtol=1e-12)


def test_coupled_system_under_the_adversary(coupled_tracking):
    """The adversary (worst one-step vertex of lam, W, V for the tubes) while the set-point
    jumps between the ends of the admissible range, where the steady-state mismatch is
    largest."""
    d = coupled_tracking
    rng = np.random.default_rng(12)
    for levels in ((12.0, -12.0, 12.0), (-1.4, 1.4, 0.0)):
        run(d, np.zeros(2), rng.uniform(-0.05, 0.05, 2), _segments(levels, 25), 75,
            Adversarial(d.system), rng=rng)
