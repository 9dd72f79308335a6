"""`tubempc campaign case-1.2 / case-3` run on the cases' own plants, not their design models."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tubempc.cli import main


@pytest.mark.parametrize("case, plant", [("case-1.2", "CSTRPlantFactory"),
                                         ("case-3", "BedPlantFactory")])
def test_campaign_of_a_case_runs_on_its_true_plant(tmp_path, case, plant):
    out = tmp_path / "campaign"
    code = main(["campaign", case, "--runs", "40", "--steps", "12", "--chunk-size", "20",
                 "--workers", "1", "--threads", "--no-plots", "--out", str(out)])
    assert code == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["design"]["plant"] == plant
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 40 and summary["violations"] == 0


def test_grade_transition_campaign_draws_reference_steps_on_the_twin(tmp_path):
    """case-3-transition is a tracking design: its campaign runs on the nonlinear twin (the
    BedPlantFactory of the transition's enlarged model box) with random grade changes."""
    from tubempc.cases.designs_transition import transition_model
    from tubempc.sim.campaign.registry import case_plant

    factory = case_plant("case-3-transition")
    assert np.array_equal(factory.bed_model.box.corners, transition_model().box.corners)
    out = tmp_path / "campaign"
    code = main(["campaign", "case-3-transition", "--runs", "40", "--steps", "40",
                 "--chunk-size", "20", "--reference-period", "8", "--workers", "1",
                 "--threads", "--no-plots", "--out", str(out)])
    assert code == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["design"]["plant"] == "BedPlantFactory"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 40 and summary["violations"] == 0
    # the references did move: about 40 * 40 / 8 jumps, every held segment settled
    assert summary["tracking"]["reference_segments"] > 100
    assert summary["tracking"]["unsettled_segments"] == 0
