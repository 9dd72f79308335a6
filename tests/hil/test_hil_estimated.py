"""HIL of the bed's estimated design: the float32 firmware in QEMU against the nonlinear twin."""

from __future__ import annotations

import json

import pytest

from tubempc.cli import main
from tubempc.errors import DimensionError

from ._hil_helpers import needs_hil


@pytest.fixture(scope="module")
def estimated():
    from tubempc.cases.case_3 import estimated_designs

    return estimated_designs()


def test_case_3_2_in_the_loop_holds_its_certificate(estimated, tmp_path):
    """dH x0.8 and x1.2 from 67 C (certified transient): every certified set holds on the
    firmware's trajectory, which stays within HIL_TRAJECTORY_TOL of the all-Python loop."""
    needs_hil("cortex-m4")
    from tubempc.hil.estimated import run_hil_estimated

    s = run_hil_estimated("case-3.2", out=tmp_path, steps=70, variants=[0, 4],
                          estimated=estimated)
    assert s["constraint_violations"] == 0 and s["within_tolerance"], s
    assert all(r["statuses"] == ["ok"] and r["python_loop_flags_failed"] == 0
               for r in s["per_scenario"])
    assert (tmp_path / "fig-4-11-estimated.png").stat().st_size > 20_000
    assert json.loads((tmp_path / "summary.json").read_text())["samples"] == 140


def test_noise_outside_the_certificate_is_caught_in_the_loop(estimated, tmp_path):
    """The control: +-2 % noise (1.4 K, no certified design) leaves the sets on the firmware's
    trajectory too, and is reported apart from the certified count."""
    needs_hil("cortex-m4")
    from tubempc.hil.estimated import run_hil_estimated

    s = run_hil_estimated("case-3.3", out=tmp_path, steps=60, variants=[1], figures=False,
                          estimated=estimated)
    assert s["uncertified_flags_failed"] > 0 and s["constraint_violations"] == 0
    assert s["within_tolerance"]


def test_hil_command_runs_the_estimated_design(tmp_path):
    needs_hil("cortex-m4")
    out = tmp_path / "hil"
    code = main(["hil", "--case", "case-3.4", "--parameter-information", "estimated",
                 "--steps", "35", "--out", str(out), "--json"])
    s = json.loads((out / "summary.json").read_text())
    assert code == 0 and s["parameter_information"] == "estimated", s
    assert [r["certified"] for r in s["per_scenario"]] == [True, False]


def test_bad_requests(estimated, tmp_path):
    from tubempc.hil.estimated import run_hil_estimated

    with pytest.raises(DimensionError, match="cortex-m4"):
        run_hil_estimated("case-3.2", "avr", tmp_path, estimated=estimated)
    with pytest.raises(DimensionError, match="case"):
        run_hil_estimated("case-3.9", out=tmp_path, estimated=estimated)
    with pytest.raises(DimensionError, match="variants"):
        run_hil_estimated("case-3.2", out=tmp_path, variants=[7], estimated=estimated)


def test_estimated_with_a_saved_design_is_refused(tmp_path, capsys):
    """--parameter-information estimated names the bed's own design: with --design it is an
    error naming the option (exit 2, nothing written), before the file is read."""
    out = tmp_path / "hil"
    code = main(["hil", "--design", str(tmp_path / "design.json"), "--parameter-information",
                 "estimated", "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "--parameter-information estimated is for --case" in capsys.readouterr().err
