"""Issue 13: campaigns of scheduled designs (tubempc.sim.campaign.scheduled).

The vectorised scheduled loop must agree with tubempc.sim.simulate driving a
ScheduledController on the same (lam, w, v) sequences, and its batch adversary with
ScheduledAdversary; a campaign of case 1.2's scheduled design (through ``tubempc campaign``)
and of a system that is not in the repository has zero violations in every family, and a
design whose estimation tubes were halved has them counted.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tubempc import LPVSystem, Polytope, ScheduledTubeMPC
from tubempc.cli import EXIT_OK, main
from tubempc.scheduled.adversary import ScheduledAdversary
from tubempc.sim import LPVPlant, simulate
from tubempc.sim.campaign import (
    FAMILIES,
    batch_model,
    make_sampler,
    sample_initial,
    simulate_batch,
)
from tubempc.sim.campaign.families import BatchAdversarial, Replay
from tubempc.sim.campaign.runner import CampaignConfig, run_chunk
from tubempc.sim.campaign.scheduled import ScheduledBatchModel


@pytest.fixture(scope="module")
def cstr():
    from tubempc.cases.designs import case_1_2_scheduled_design

    return case_1_2_scheduled_design()


@pytest.fixture(scope="module")
def own():
    """Not in the repository: 2 states, one output, A_2 unstable, one common gain."""
    s = LPVSystem(A=[[[0.8, 0.3], [0.0, 0.9]], [[0.8, 0.3], [-0.2, 1.1]]], B=[[[0.0], [1.0]]],
                  C=[[[1.0, 0.0]]], X=Polytope.box([-4, -3], [4, 3]),
                  U=Polytope.box([-1], [1]), W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                  V=Polytope.box([-0.01], [0.01]))
    return ScheduledTubeMPC.design(s, np.eye(2), [[0.1]],
                                   Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                                   observer_gains=[[0.8], [0.5]], transient=3)


class _Row:
    """Run r of a (T, R, .) sequence, as a scalar scenario."""

    def __init__(self, lam, w, v, r):
        self.lam, self.w, self.v, self.r = lam, w, v, r

    def sample(self, k, info, rng):
        return self.lam[k, self.r], self.w[k, self.r], self.v[k, self.r]


@pytest.mark.parametrize("which", ["cstr", "own"])
def test_the_batch_loop_is_simulate_on_the_same_sequences(which, request):
    d = request.getfixturevalue(which)
    model = batch_model(d)
    assert isinstance(model, ScheduledBatchModel)
    rng = np.random.default_rng(7)
    R, T = 8, 30
    x0, xhat0 = sample_initial(model, R, rng)
    s = d.system
    lam = rng.dirichlet(np.ones(s.n_vertices), size=(T, R))
    w = np.stack([s.W.sample(R, rng) for _ in range(T)])
    v = np.stack([s.V.sample(R, rng) for _ in range(T)])
    # run 0 starts with an estimation error far outside X0_err (and St_1), and its noise is
    # 30 x V: both loops must flag the same steps
    x0[0] = xhat0[0] + np.array([0.0, 0.3])
    v[:, 0] *= 30.0
    batch = simulate_batch(model, x0, xhat0, T, Replay(lam, w, v), record=True)
    tr = batch.trajectories
    for r in range(R):
        res = simulate(LPVPlant(s), d.controller(xhat0[r]), x0[r], xhat0[r], T,
                       _Row(lam, w, v, r))
        n = res.n_steps
        assert batch.n_steps[r] == n
        np.testing.assert_allclose(tr["x"][:n + 1, r], res.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr["xhat"][:n + 1, r], res.xhat, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr["u"][:n, r], res.u, rtol=0, atol=1e-12)
        for key, attr in (("estimation_margin", "estimation_margin"),
                          ("control_margin", "control_margin"), ("u_margin", "u_margin")):
            np.testing.assert_allclose(tr[key][:n, r], getattr(res, attr), rtol=0, atol=1e-12)
        viol = res.violations()
        assert dict(zip(viol, batch.violations[r].tolist(), strict=True)) == viol
    assert batch.violations[0, 2] > 0             # the bad start is caught
    assert batch.violations[1:].sum() == 0        # the admissible ones hold
    assert np.all(np.isnan(batch.nominal_cost))   # no nominal trajectory in this family


@pytest.mark.parametrize("which", ["cstr", "own"])
def test_the_batch_adversary_picks_what_the_scalar_adversary_picks(which, request):
    d = request.getfixturevalue(which)
    model = batch_model(d)
    rng = np.random.default_rng(11)
    R, T = 5, 20
    x0, xhat0 = sample_initial(model, R, rng, error="vertices")
    batch = simulate_batch(model, x0, xhat0, T, BatchAdversarial(), record=True)
    for r in range(R):
        c = d.controller(xhat0[r])
        res = simulate(LPVPlant(d.system), c, x0[r], xhat0[r], T, ScheduledAdversary(d, c))
        np.testing.assert_array_equal(batch.trajectories["lam"][:, r], res.lam)
        np.testing.assert_allclose(batch.trajectories["x"][:, r], res.x, rtol=0, atol=1e-12)
    assert batch.violations.sum() == 0
    # the adversary drives some condition to its certified edge (SCHEDULED_SHRINK ~ 2e-6)
    assert batch.worst_margin.min() < 1e-3


def test_initial_conditions_satisfy_the_theorem(cstr):
    model = batch_model(cstr)
    x0, xhat0 = sample_initial(model, 500, np.random.default_rng(0))
    D1, E0 = cstr.stages[0].domain, cstr.initial_error
    assert all(cstr.start_margin(p) >= 0 for p in xhat0)
    A, b = E0.normalised
    assert np.all((x0 - xhat0) @ A.T - b <= 1e-12)
    # spread over D_1, not piled at one point: the samples' box covers most of D_1's box
    lo, hi = D1.bounding_box()
    assert np.all(xhat0.max(0) - xhat0.min(0) > 0.8 * (hi - lo))


def test_the_campaign_command_runs_a_scheduled_design(cstr, tmp_path, capsys):
    path = cstr.save(tmp_path / "design" / "design.json")
    out = tmp_path / "campaign"
    code = main(["campaign", "--design", str(path), "--runs", "180", "--steps", "30",
                 "--out", str(out), "--threads", "--workers", "1", "--chunk-size", "90"])
    assert code == EXIT_OK, capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 180 and s["chunks"] == 2 and s["violations"] == 0
    assert set(s["by_family"]) == set(FAMILIES)
    assert all(f["runs"] == 30 and f["violations"] == 0 for f in s["by_family"].values())
    assert s["worst_margin"] > 0
    assert s["nominal_cost"]["mean"] is None          # undefined, not u'Ru in disguise
    assert s["design"]["kind"] == "scheduled-tube"
    # resumed with the same settings: nothing recomputed, the same summary
    assert main(["campaign", "--design", str(path), "--runs", "180", "--steps", "30",
                 "--out", str(out), "--threads", "--workers", "1", "--chunk-size", "90",
                 "--no-plots"]) == EXIT_OK
    again = json.loads((out / "summary.json").read_text())
    assert again["violations_by_condition"] == s["violations_by_condition"]


def test_every_family_holds_on_a_system_not_in_the_repo(own):
    model = batch_model(own)
    for position, family in enumerate(FAMILIES):
        rng = np.random.default_rng(position)
        x0, xhat0 = sample_initial(model, 60, rng, error="vertices")
        res = simulate_batch(model, x0, xhat0, 40, make_sampler(family), rng=rng)
        assert res.violations.sum() == 0, (family, res.violations_by_condition())
        assert np.all(res.n_steps == 40)


def test_halved_estimation_tubes_are_counted(cstr):
    stages = tuple(dataclasses.replace(st, estimation_tube=0.5 * st.estimation_tube)
                   for st in cstr.stages)
    bad = dataclasses.replace(cstr, stages=stages)
    spec = CampaignConfig(runs=60, steps=20, chunk_size=60,
                          families=("uniform", "adversarial")).chunk(0)
    res = run_chunk(bad, spec)
    assert res["runs"]["viol_estimation_error_in_tube"].sum() > 0
    good = run_chunk(cstr, spec)
    assert sum(good["runs"][f"viol_{c}"].sum() for c in (
        "x_in_X", "u_in_U", "estimation_error_in_tube", "control_error_in_tube", "feasible",
        "stage_monotone")) == 0
