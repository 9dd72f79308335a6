"""Issue 17: campaigns of tracking designs with random reference steps
(tubempc.sim.campaign.tracking).

The system is not in the repository: a damped oscillator x1+ = x1 + 0.1 x2,
x2+ = -0.1 k x1 + 0.9 x2 + 0.1 u with the stiffness k in [0.9, 1.1] uncertain, y = x + v,
the reference on x1 over [-4, 4]. Its steady states are xs = (theta, 0), us = theta, so the
LPV mismatch at a steady state, (0, -0.1 (k - 1) theta), grows with the set-point (TR-SS), and
the admissible set-points end at |theta| = 2.18: references beyond are unreachable.

Checked: the vectorised loop is tubempc.tracking.simulate_tracking step by step on the same
(lam, w, v) and references; every family has zero violations and every held reference settles;
a plant whose disturbance leaves W is counted; theta_s(r) as an explicit law is the design's
closest admissible steady state; the reference signals (holds, unreachable share, seeds); the
command line, its typed errors (exit 2 naming the option) and resumption.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tubempc.cli import EXIT_OK, main
from tubempc.errors import DimensionError
from tubempc.sets import Polytope
from tubempc.sim import LPVPlant
from tubempc.sim.campaign import FAMILIES, batch_model, make_sampler, simulate_batch
from tubempc.sim.campaign.families import Replay
from tubempc.sim.campaign.runner import CampaignConfig, run_chunk
from tubempc.sim.campaign.tracking import (
    TrackingBatchModel,
    sample_references,
    sample_tracking_initial,
    simulate_tracking_batch,
)
from tubempc.systems import LPVSystem
from tubempc.tracking import simulate_tracking

EXIT_USAGE = 2
#: The admissible set-points of the oscillator's design (TR-X / TR-U bound them).
THETA_MAX = 2.18


def oscillator(stiffness_spread: float = 0.1) -> LPVSystem:
    A = [np.array([[1.0, 0.1], [-0.1 * k, 0.9]])
         for k in (1.0 - stiffness_spread, 1.0 + stiffness_spread)]
    return LPVSystem(A, np.array([[0.0], [0.1]]), np.eye(2),
                     X=Polytope.box([-5.0, -5.0], [5.0, 5.0]), U=Polytope.box([-6.0], [6.0]),
                     W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                     V=Polytope.box([-0.005, -0.005], [0.005, 0.005]))


@pytest.fixture(scope="module")
def osc():
    from tubempc.synthesis import dlqr
    from tubempc.tracking import TrackingTubeMPC
    from tubempc.tubes import design_tubes

    s = oscillator()
    K = -np.asarray(dlqr(s.A_nominal, s.B_nominal, np.eye(2), np.array([[0.1]]))[0])
    tubes = design_tubes(s, np.eye(2), [[0.1]], 3, Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                         observer_gains=[b * s.A_nominal for b in (0.5, 0.7, 0.8)],
                         feedback_gains=K.reshape(1, 2), region_sizes=[1.0] * 3, horizon=5)
    return TrackingTubeMPC.design(s, np.eye(2), [[0.1]],
                                  reference_range=Polytope.box([-4.0], [4.0]),
                                  offset_weight=[[5.0]], tracked=[[1.0, 0.0]], tubes=tubes,
                                  horizon=5)


@pytest.fixture(scope="module")
def model(osc):
    m = batch_model(osc)
    assert isinstance(m, TrackingBatchModel)
    return m


class _Row:
    """Run r of (T, R, .) sequences, as a scalar scenario."""

    def __init__(self, lam, w, v, r):
        self.lam, self.w, self.v, self.r = lam, w, v, r

    def sample(self, k, info, rng):
        return self.lam[k, self.r], self.w[k, self.r], self.v[k, self.r]


def test_the_design_has_unreachable_references_and_a_steady_state_mismatch(osc):
    lo, hi = np.asarray(osc.theta_set.vertices).min(), np.asarray(osc.theta_set.vertices).max()
    assert -THETA_MAX - 0.01 < lo < -2.0 and 2.0 < hi < THETA_MAX + 0.01
    assert min(osc.info["steady_state_mismatch"]) > 0.02     # (A_j - Abar) xs != 0


def test_closest_admissible_law_is_the_designs_qp(osc, model):
    r = np.concatenate([np.linspace(-4.0, 4.0, 41), np.random.default_rng(0).uniform(-4, 4, 60)])
    got = model.closest_admissible(r[:, None])
    want = np.array([osc.closest_admissible([x]) for x in r])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert np.all(np.isnan(model.closest_admissible(np.array([[4.5]]))))  # outside the range


def test_the_batch_loop_is_simulate_tracking_on_the_same_sequences(osc, model):
    s = osc.system
    rng = np.random.default_rng(3)
    R, T = 6, 60
    x0, xhat0 = sample_tracking_initial(model, R, rng)
    refs = sample_references(model, R, T, rng, period=12.0, unreachable=0.3)
    lam = rng.dirichlet(np.ones(s.n_vertices), size=(T, R))
    w = np.stack([s.W.sample(R, rng) for _ in range(T)])
    v = np.stack([s.V.sample(R, rng) for _ in range(T)])
    # run 0's noise is 40 x V: both loops must flag the same steps
    v[:, 0] *= 40.0
    res, out = simulate_tracking_batch(model, x0, xhat0, T, Replay(lam, w, v), refs,
                                       record=True, settle=5)
    tr = res.trajectories
    assert len(np.unique(refs[:, 1:].reshape(-1))) > R   # every run has several levels
    for r in range(R):
        scalar, loop = simulate_tracking(LPVPlant(s), osc, x0[r], xhat0[r], T,
                                         _Row(lam, w, v, r), refs[:, r])
        n = scalar.n_steps
        assert res.n_steps[r] == n
        np.testing.assert_allclose(tr["x"][:n + 1, r], scalar.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr["xhat"][:n + 1, r], scalar.xhat, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr["u"][:n, r], scalar.u, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr["xbar"][:n, r], scalar.xbar, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(out.references[:n, r], np.array(loop.references))
        ok = scalar.status == "ok"
        np.testing.assert_allclose(out.thetas[:n, r][ok], np.array(loop.thetas)[ok], rtol=0,
                                   atol=1e-12)
        for key in ("estimation_margin", "control_margin", "u_margin"):
            np.testing.assert_allclose(tr[key][:n, r], getattr(scalar, key), rtol=0, atol=1e-12)
        viol = scalar.violations()
        assert dict(zip(viol, res.violations[r].tolist(), strict=True)) == viol
    assert res.violations[0].sum() > 0                  # the noisy run is caught
    assert res.violations[1:].sum() == 0 and out.value_violations[1:].sum() == 0


def test_the_batch_adversary_is_the_scalar_one_under_reference_steps(osc, model):
    """tubempc.sim.Adversarial previews the law through ReferenceLoop.preview() (at the
    current reference); the batch adversary reads the same law values off the batch step."""
    from tubempc.sim import Adversarial, simulate
    from tubempc.sim.campaign.families import BatchAdversarial
    from tubempc.tracking import ReferenceLoop

    rng = np.random.default_rng(17)
    R, T = 5, 40
    x0, xhat0 = sample_tracking_initial(model, R, rng, error="vertices")
    refs = sample_references(model, R, T, rng, period=10.0, unreachable=0.3)
    res, _ = simulate_tracking_batch(model, x0, xhat0, T, BatchAdversarial(), refs,
                                     record=True)
    for r in range(R):
        loop = ReferenceLoop(osc.controller(xhat0[r]), refs[:, r])
        scalar = simulate(LPVPlant(osc.system), loop, x0[r], xhat0[r], T,
                          Adversarial(osc.system))
        np.testing.assert_array_equal(res.trajectories["lam"][:, r], scalar.lam)
        np.testing.assert_allclose(res.trajectories["x"][:, r], scalar.x, rtol=0, atol=1e-12)
    assert res.violations.sum() == 0
    assert res.worst_margin.min() < 1e-5          # it drives a tube to its certified edge


@pytest.mark.parametrize("family", list(FAMILIES))
def test_every_family_holds_and_held_references_settle(model, family):
    rng = np.random.default_rng(list(FAMILIES).index(family))
    R, T = 120, 160
    x0, xhat0 = sample_tracking_initial(model, R, rng,
                                        error="vertices" if family == "adversarial"
                                        else "uniform")
    # x1 moves about 0.1 a step: a jump across the range needs ~40-60 steps to settle (holds
    # of 20 or 40 steps leave 10-20 % of the checked segments unsettled, measured)
    refs = sample_references(model, R, T, rng, period=70.0, unreachable=0.3)
    res, out = simulate_tracking_batch(model, x0, xhat0, T, make_sampler(family), refs,
                                       rng=rng, settle=60)
    assert res.violations.sum() == 0, (family, res.violations_by_condition())
    assert out.value_violations.sum() == 0, out.worst_value_excess.max()
    assert np.all(res.n_steps == T)
    assert out.unreachable_segments.sum() > 0           # unreachable levels were run
    assert out.settle_checked.sum() > R / 3
    assert out.unsettled.sum() == 0, out.worst_settle_depth.max()
    assert out.worst_theta_error.max() < 1e-9           # theta reached theta_s(r)


def test_a_plant_outside_W_is_counted(model):
    """The control: the same campaign with the plant's disturbance and noise at 8 x the
    vertices of W and V."""
    rng = np.random.default_rng(5)
    R, T = 100, 60
    x0, xhat0 = sample_tracking_initial(model, R, rng)
    refs = sample_references(model, R, T, rng, period=20.0)

    class Outside:
        name = "outside"

        def sample(self, k, step, rng):
            lam, w, v = make_sampler("vertex").sample(k, step, rng)
            return lam, 8.0 * w, 8.0 * v

    res, out = simulate_tracking_batch(model, x0, xhat0, T, Outside(), refs, rng=rng)
    assert res.admissible_margin.max() < 0              # every run left W
    assert res.violations[:, 2].sum() > 0               # x - xhat leaves St_i
    assert out.value_violations.sum() > 0              # and the value rises
    good, _ = simulate_tracking_batch(model, x0, xhat0, T, make_sampler("vertex"), refs,
                                      rng=np.random.default_rng(5))
    assert good.violations.sum() == 0


def test_reference_signals(model):
    rng = np.random.default_rng(0)
    refs = sample_references(model, 4000, 200, rng, period=10.0, unreachable=0.5)
    assert refs.shape == (200, 4000, 1)
    assert refs.min() >= -4.0 and refs.max() <= 4.0
    jumps = np.count_nonzero(refs[1:] != refs[:-1])
    assert abs(jumps / (199 * 4000) - 0.1) < 0.005       # geometric holds of mean 10
    levels = np.concatenate([refs[0, :, 0], refs[1:][refs[1:] != refs[:-1]]])
    out = np.abs(levels) > THETA_MAX + 0.01
    # half drawn among the unreachable, half uniform over [-4, 4] (of which 45 % unreachable)
    assert abs(out.mean() - (0.5 + 0.5 * (4.0 - THETA_MAX) / 4.0)) < 0.02
    again = sample_references(model, 4000, 200, np.random.default_rng(0), period=10.0,
                              unreachable=0.5)
    np.testing.assert_array_equal(refs, again)
    for bad in (0.0, -3.0, 0.5, float("nan")):
        with pytest.raises(DimensionError, match="--reference-period"):
            sample_references(model, 2, 5, rng, period=bad)
    with pytest.raises(DimensionError, match="--unreachable-fraction"):
        sample_references(model, 2, 5, rng, unreachable=1.5)


def test_chunks_are_reproducible_and_carry_the_tracking_columns(osc):
    spec = CampaignConfig(runs=60, steps=40, chunk_size=60, families=("uniform", "adversarial"),
                          reference_period=15.0, settle=10).chunk(0)
    a, b = run_chunk(osc, spec), run_chunk(osc, spec)
    for key in ("viol_value_decrease", "reference_segments", "unreachable_segments",
                "settle_checked", "unsettled_segments", "worst_settle_depth", "true_cost"):
        np.testing.assert_array_equal(a["runs"][key], b["runs"][key])
    assert a["runs"]["reference_segments"].sum() > 60
    assert {"r_0", "theta_0"} <= set(a["worst"])


def test_simulate_batch_refuses_a_tracking_model(model):
    x0, xhat0 = sample_tracking_initial(model, 2, np.random.default_rng(0))
    with pytest.raises(DimensionError, match="simulate_tracking_batch"):
        simulate_batch(model, x0, xhat0, 3, make_sampler("uniform"))


def test_the_campaign_command_runs_a_tracking_design(osc, tmp_path, capsys):
    path = osc.save(tmp_path / "design" / "design.json")
    out = tmp_path / "campaign"
    args = ["campaign", "--design", str(path), "--runs", "120", "--steps", "130", "--out",
            str(out), "--threads", "--workers", "1", "--chunk-size", "60",
            "--reference-period", "70", "--settle-steps", "60"]
    assert main(args) == EXIT_OK, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert '"tracking"' in printed and '"value_decrease": 0' in printed
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 120 and s["violations"] == 0
    assert s["violations_by_condition"]["value_decrease"] == 0
    assert s["tracking"]["settle_checked"] > 0 and s["tracking"]["unsettled_segments"] == 0
    assert s["tracking"]["unreachable_segments"] > 0
    assert s["config"]["reference_period"] == 70.0 and s["config"]["unreachable"] == 0.25
    assert s["design"]["kind"] == "tracking-tube"
    assert "Reference steps" in (out / "summary.md").read_text()
    # resumed with the same settings: nothing recomputed; with another period: refused
    assert main(args + ["--no-plots"]) == EXIT_OK
    assert json.loads((out / "summary.json").read_text())["tracking"] == s["tracking"]
    changed = [a if a != "70" else "30" for a in args]
    assert main(changed) == EXIT_USAGE
    assert "reference_period" in capsys.readouterr().err


class _WidePlant:
    """A picklable plant factory (as tubempc.sim.campaign.case_plants): the design's LPV
    model, but its disturbance is 8 x what the scenario draws, i.e. outside the design's W."""

    def sampler(self, s):
        return s

    def __call__(self, model):
        return self

    def output_batch(self, X, LAM, V):
        return np.einsum("rj,jab,rb->ra", LAM, self.C, X) + V

    def step_batch(self, X, U, LAM, W):
        return (np.einsum("rj,jab,rb->ra", LAM, self.A, X)
                + np.einsum("rj,jab,rb->ra", LAM, self.B, U) + 8.0 * W)


def test_a_plant_outside_W_is_counted_by_the_runner(osc):
    plant = _WidePlant()
    plant.A, plant.B, plant.C = osc.system.A, osc.system.B, osc.system.C
    spec = CampaignConfig(runs=60, steps=40, chunk_size=60, families=("vertex", "uniform"),
                          reference_period=15.0).chunk(0)
    bad = run_chunk(osc, spec, plant)["runs"]
    assert bad["viol_estimation_error_in_tube"].sum() > 0
    assert np.count_nonzero(bad["first_violation"] >= 0) > 0
    good = run_chunk(osc, spec)["runs"]
    assert all(good[f"viol_{c}"].sum() == 0 for c in (
        "x_in_X", "u_in_U", "estimation_error_in_tube", "control_error_in_tube", "feasible",
        "value_decrease"))


@pytest.mark.parametrize("option,value", [("--reference-period", "0"),
                                          ("--reference-period", "-5"),
                                          ("--settle-steps", "0"),
                                          ("--unreachable-fraction", "2")])
def test_bad_reference_options_exit_2_naming_the_option(osc, tmp_path, capsys, option, value):
    path = osc.save(tmp_path / "d" / "design.json")
    out = tmp_path / "c"
    code = main(["campaign", "--design", str(path), "--runs", "4", "--steps", "5", "--out",
                 str(out), "--threads", "--workers", "1", option, value])
    assert code == EXIT_USAGE
    assert option in capsys.readouterr().err
    assert not out.exists()


def test_reference_options_on_a_regulation_design_exit_2(case11, tmp_path, capsys):
    path = case11.proposed.save(tmp_path / "d" / "design.json")
    out = tmp_path / "c"
    for option, value in (("--reference-period", "10"), ("--settle-steps", "5"),
                          ("--unreachable-fraction", "0.1")):
        code = main(["campaign", "--design", str(path), "--runs", "4", "--steps", "5",
                     "--out", str(out), "--threads", "--workers", "1", option, value])
        assert code == EXIT_USAGE
        err = capsys.readouterr().err
        assert option in err and "tracking designs" in err
        assert not out.exists()
