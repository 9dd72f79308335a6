"""The vectorised campaign of the bed's `estimated` design: equal to the scalar loop, can fail."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tubempc.cases.case_3 import estimated_designs
from tubempc.cli import main
from tubempc.errors import DimensionError
from tubempc.plants import bed_design_model
from tubempc.plants.bed_offset_free import equilibrium_defect, stationary_offset_free
from tubempc.plants.bed_offset_free_loop import simulate_offset_free
from tubempc.sim.campaign.bed_estimated import (
    FAMILIES,
    FLAGS,
    EstimatedCampaign,
    d_of_theta_batch,
    load_estimated,
    run_estimated_campaign,
    sample_scenarios,
    simulate_estimated_batch,
)
from tubempc.systems.parameters import ParameterBox


@pytest.fixture(scope="module")
def designs_():
    return estimated_designs()


@pytest.mark.parametrize("case", ["3.1", "3.2"])
def test_vectorised_runs_equal_the_scalar_loop_step_by_step(designs_, case):
    """Ten runs (two per family) in one batch, replayed one by one through
    simulate_offset_free with the same factors, start, w and v: states, inputs, estimates
    and the per-sample flag agree (the twin's batched RK4 is the scalar plant's integrator)."""
    ec = load_estimated(case, designs_)
    scen = sample_scenarios(ec, 2 * len(FAMILIES), 40, np.random.default_rng(1))
    res = simulate_estimated_batch(ec, scen, record=True)
    for r in range(len(scen["w"])):
        run = simulate_offset_free(ec.model, ec.st, scen["factors"][r], 40,
                                   np.random.default_rng(0), transient=ec.tc,
                                   start=(scen["x0"][r], scen["zhat0"][r]),
                                   inputs=(scen["w"][r], scen["v"][r]))
        assert np.allclose(run.x, res["x"][r], rtol=0, atol=1e-9)
        assert np.allclose(run.u, res["u"][r], rtol=0, atol=1e-9)
        assert np.allclose(run.dhat, res["zhat"][r, :, 2], rtol=0, atol=1e-9)
        assert np.allclose(run.d, res["d"][r], rtol=0, atol=1e-9)
        assert np.array_equal(run.held, res["held"][r])
    assert res["violations"].sum() == 0 and not res["outside"].any()


def test_d_of_theta_in_floats_equals_the_proven_map(designs_):
    m, st, _ = designs_["3.1"]
    _, d_of = equilibrium_defect(m)
    rng = np.random.default_rng(2)
    fk, fh = rng.uniform(0.8, 1.2, 20), np.ones(20)
    exact = np.array([float(d_of(a, b).mid) for a, b in zip(fk, fh, strict=True)])
    assert np.allclose(d_of_theta_batch(m, st.E, fk, fh), exact, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("case, scale", [("3.1", (1.5, 1.0)), ("3.2", (1.0, 1.5))])
def test_a_plant_outside_the_certified_box_is_counted(designs_, case, scale, tmp_path):
    """The control: the varied factor x 1.5 (outside the +-20 % box the proofs cover) must
    make the count fail, and every such run is flagged as outside the assumptions."""
    s = run_estimated_campaign(case, tmp_path, 60, 60, chunk_size=30, designs_=designs_,
                               factor_scale=scale)
    assert s["violations"] > 0 and s["runs_with_violations"] > 0
    assert s["runs_outside_assumptions"] >= 50
    assert min(s["worst_margin"].values()) < 0.0


def test_campaign_command_holds_and_writes_its_summary(tmp_path):
    out = tmp_path / "c"
    code = main(["campaign", "case-3.2-estimated", "--runs", "40", "--steps", "35",
                 "--chunk-size", "25", "--out", str(out)])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 40 and s["violations"] == 0 and s["runs_outside_assumptions"] == 0
    assert set(s["violations_by_condition"]) == set(FLAGS)
    assert s["max_abs_T_after_30min_K"] <= s["setpoint_bound_after_30min_K"] < 2.0
    assert len((out / "runs.csv").read_text().splitlines()) == 41
    # bad requests exit 2 and write nothing
    assert main(["campaign", "case-3.2-estimated", "--runs", "4", "--steps", "5",
                 "--families", "nosuch", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()
    assert main(["campaign", "case-3.1-estimated", "--controller", "mayne2006", "--runs",
                 "4", "--steps", "5", "--out", str(tmp_path / "bad")]) == 2
    # a reference option is refused by name, not ignored
    assert main(["campaign", "case-3.2-estimated", "--reference-period", "4", "--runs", "4",
                 "--steps", "5", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


def test_bad_arguments_are_typed_errors(designs_, tmp_path):
    with pytest.raises(DimensionError, match="unknown estimated case"):
        load_estimated("case-3.3-estimated", designs_)
    ec = load_estimated("3.2", designs_)
    with pytest.raises(DimensionError, match="unknown families"):
        sample_scenarios(ec, 4, 5, np.random.default_rng(0), ("walk",))
    with pytest.raises(DimensionError, match="runs, steps"):
        run_estimated_campaign("3.2", tmp_path, 0, 5, designs_=designs_)


def test_a_bed_not_in_the_repo_narrower_dH_box(tmp_path):
    """A system not in the repo: dH within +-10 % only (a plant whose heat of reaction is
    better known), its own certified stationary stage, run by the same batched loop; the same
    design under 15 times its noise bound is caught leaving its sets."""
    m = bed_design_model(box=ParameterBox([1.0, 0.9], [1.0 + 1e-9, 1.1]))
    st = stationary_offset_free(m, x_region=(1.0, 2.0))
    assert st.ok, st.margins
    ec = EstimatedCampaign(name="dH+-10%", model=m, st=st, tc=None,
                           regions=((st.x_region[0], st.x_region[1], st.u_region),), col=1,
                           bound_30=float(st.setpoint_bound))
    res = simulate_estimated_batch(ec, sample_scenarios(ec, 200, 60, np.random.default_rng(4)))
    assert res["violations"].sum() == 0 and not res["outside"].any()
    bad = sample_scenarios(ec, 100, 60, np.random.default_rng(5), noise_K=1.5)
    res = simulate_estimated_batch(ec, bad)
    assert res["outside"].all() and res["violations"].sum() > 0
