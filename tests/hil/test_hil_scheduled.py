"""HIL of the scheduled family (issue 13): the firmware in QEMU (mps2-an386) or simavr
(ATmega328P) against the design's LPV plant, the family's theorem checked at every sample.

Designs: the reference case-1.2 CSTR design (read back through tubempc.load_design) and an
oscillator that is not in the repository (the system of tests/codegen/test_scheduled_codegen.py,
shared through tests/codegen/_codegen_helpers.py). Skipped, naming `make toolchains`, where an
emulator or compiler is missing.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from tests.codegen._codegen_helpers import oscillator_design

from tubempc.errors import DimensionError
from tubempc.hil import run_hil_scheduled
from tubempc.tolerances import HIL_TRAJECTORY_TOL

from ._hil_helpers import needs_hil

pytestmark = pytest.mark.embedded


@pytest.fixture(scope="module")
def cstr_path(tmp_path_factory):
    from tubempc.cases.designs import case_1_2_scheduled_design

    return case_1_2_scheduled_design().save(tmp_path_factory.mktemp("cstr") / "design.json")


@pytest.fixture(scope="module")
def cstr(cstr_path):
    from tubempc import load_design

    return load_design(cstr_path)


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_scheduled_firmware_in_qemu_keeps_the_theorem(cstr, tmp_path):
    needs_hil("cortex-m4")
    res = run_hil_scheduled(cstr, "cortex-m4", tmp_path, steps=120, seed=3)
    s = res.summary
    print(json.dumps({k: s[k] for k in ("theorem_violations", "max_deviation_u",
                                        "max_deviation_xhat", "instructions_per_step")}))
    assert s["family"] == "scheduled-tube" and s["samples"] == 120
    assert s["theorem_violations"] == 0 and set(s["violations_by_check"].values()) == {0}
    assert s["statuses"] == ["ok"] and s["within_tolerance"]
    assert s["regions_per_stage"] == [st.law.n_regions for st in cstr.stages]
    # float32 firmware, not a copy of the float64 Python controller
    assert 0 < s["max_deviation_u"] <= HIL_TRAJECTORY_TOL
    assert list(res.stage[:9]) == list(range(1, 10)) and np.all(res.stage[8:] == 9)
    assert np.any(res.lam.max(axis=1) == 1.0)  # vertex weights were sent too
    for k, xh in enumerate(res.xhat[:-1]):  # the theorem, re-checked from the arrays
        assert cstr.stages[min(k + 1, cstr.n_stages) - 1].domain.contains(xh)
    assert s["instructions_per_step"]["max"] > 500
    assert json.loads((tmp_path / "summary.json").read_text())["family"] == "scheduled-tube"
    assert res.files["figure"] == tmp_path / "hil-scheduled.png"
    assert res.files["figure"].stat().st_size > 10_000
    rows = _lines(tmp_path / "hil-log.jsonl")
    assert rows[0]["event"] == "start" and rows[-1]["event"] == "end"
    assert sum(r["event"] == "sample" for r in rows) == 120


def test_the_theorem_checks_are_live(cstr, tmp_path):
    """Disturbances 40 times W and V leave the certified sets: the checks must say so."""
    needs_hil("cortex-m4")
    res = run_hil_scheduled(cstr, "cortex-m4", tmp_path, steps=40, seed=3, noise=40.0)
    s = res.summary
    assert s["theorem_violations"] > 0, s["violations_by_check"]
    assert s["violations_by_check"]["error_in_St"] > 0


def test_oscillator_not_in_the_repo_in_qemu(tmp_path):
    needs_hil("cortex-m4")
    d = oscillator_design()
    res = run_hil_scheduled(d, "cortex-m4", tmp_path, steps=60, seed=1)
    s = res.summary
    assert s["theorem_violations"] == 0 and s["statuses"] == ["ok"] and s["within_tolerance"]


def test_scheduled_firmware_in_simavr_keeps_the_theorem(cstr, tmp_path):
    needs_hil("avr")
    res = run_hil_scheduled(cstr, "avr", tmp_path, steps=40, seed=4)
    s = res.summary
    assert s["target"] == "avr" and s["theorem_violations"] == 0
    assert s["statuses"] == ["ok"] and s["within_tolerance"]


def test_hil_command_with_a_scheduled_design(cstr_path, tmp_path, capsys):
    needs_hil("cortex-m4")
    from tubempc.cli import main

    assert main(["hil", "--design", str(cstr_path), "--out", str(tmp_path / "o"),
                 "--steps", "30", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["family"] == "scheduled-tube" and s["samples"] == 30
    assert s["theorem_violations"] == 0


def test_bad_arguments_are_typed_errors(cstr, tmp_path):
    needs_hil("cortex-m4")
    with pytest.raises(DimensionError, match="scheduled-tube"):
        run_hil_scheduled(SimpleNamespace(kind="offline-tube"), "cortex-m4", tmp_path)
    with pytest.raises(DimensionError, match="not in D_1"):
        run_hil_scheduled(cstr, "cortex-m4", tmp_path, xhat0=[1e3, 1e3])
    with pytest.raises(DimensionError, match="steps"):
        run_hil_scheduled(cstr, "cortex-m4", tmp_path, steps=0)


def test_link_faults_do_not_change_what_the_firmware_does(cstr, tmp_path):
    """Bit flips, truncations, dropped and corrupted replies on the scheduled layout (2 outputs,
    4 weights): every bad frame is rejected, no sample is stepped twice, the run is the clean
    run."""
    needs_hil("cortex-m4")
    from tubempc.hil import Faults

    clean = run_hil_scheduled(cstr, "cortex-m4", tmp_path / "clean", steps=40, seed=6)
    faults = Faults(flip=0.3, truncate=0.05, drop=0.05, drop_reply=0.1, corrupt_reply=0.05,
                    seed=2)
    res = run_hil_scheduled(cstr, "cortex-m4", tmp_path / "faulty", steps=40, seed=6,
                            faults=faults, reply_timeout=0.02)
    s = res.summary
    assert s["frames_sent"] > 41 and s["bad_frames_detected"] > 0
    assert s["theorem_violations"] == 0 and s["statuses"] == ["ok"]
    np.testing.assert_array_equal(res.u, clean.u)  # same firmware steps, bit for bit
    np.testing.assert_array_equal(res.xhat, clean.xhat)
