"""HIL of the tracking family (issue 17): the firmware in QEMU (mps2-an386) or simavr
(ATmega328P) against the design's LPV plant under reference jumps, the reference inside the
CRC-covered STEP frame, the family's theorem checked at every sample.

Designs: case 1.1 tracking (read back through tubempc.load_design; its firmware is too large
for the ATmega328P, so it runs on the Cortex-M4) and a small design not in the repository
(the one of tests/codegen/test_tracking_codegen.py, from tests/codegen/_codegen_helpers.py),
which fits the ATmega328P. Skipped, naming `make toolchains`, where an emulator or compiler is
missing.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from tests.codegen._codegen_helpers import small_tracking

from tubempc.errors import DimensionError
from tubempc.hil.protocol import T_STEP, Layout, crc16_ccitt_false
from tubempc.tolerances import HIL_TRAJECTORY_TOL

from ._hil_helpers import needs_hil

pytestmark = pytest.mark.embedded


@pytest.fixture(scope="module")
def case11_path(tmp_path_factory):
    from tubempc.cases.case_1_1_tracking import build

    return build().save(tmp_path_factory.mktemp("track11") / "design.json")


def test_step_frames_carry_the_reference_under_the_crc():
    lay = Layout(2, 1, 2, 2, nr=1)
    assert lay.step_len == 4 * (2 + 2 + 1)
    f = lay.step_frame(7, [0.5, -1.0], [0.25, 0.75], [-13.5])
    payload = f[4:-2]
    np.testing.assert_array_equal(lay.decode_reference(payload), [-13.5])
    y, lam = lay.decode_step(payload)
    np.testing.assert_array_equal(y, [0.5, -1.0])
    np.testing.assert_array_equal(lam, [0.25, 0.75])
    # every single-bit error in the reference field is caught by the CRC
    parser = lay.request_parser()
    for bit in range(32):
        bad = bytearray(f)
        bad[4 + 16 + bit // 8] ^= 1 << (bit % 8)
        assert parser.feed(bytes(bad)) == []
    assert parser.bad_crc == 32
    assert parser.feed(f)[0].ftype == T_STEP
    assert crc16_ccitt_false(f[1:-2]) == (f[-2] << 8 | f[-1])
    with pytest.raises(DimensionError, match="r must be given"):
        lay.step_frame(1, [0.0, 0.0], [0.5, 0.5])
    with pytest.raises(DimensionError, match="r must be given"):
        Layout(2, 1, 2, 2).step_frame(1, [0.0, 0.0], [0.5, 0.5], [1.0])
    with pytest.raises(DimensionError, match="nr must be"):
        Layout(2, 1, 2, 2, nr=-1)


def test_case_1_1_tracking_in_the_loop_has_no_theorem_violation(case11_path, tmp_path,
                                                                capsys):
    """`tubempc hil --design TRACKING.json --reference=-10,3,-25,0` on QEMU: reference jumps
    (3 is unreachable), zero theorem violations, every status ok, the firmware's steps within
    HIL_TRAJECTORY_TOL of TrackingController's."""
    from tubempc.cli import main

    needs_hil("cortex-m4")
    out = tmp_path / "hil"
    code = main(["hil", "--design", str(case11_path), "--target", "cortex-m4", "--out",
                 str(out), "--steps", "80", "--reference=-10,3,-25,0", "--json"])
    s = json.loads(capsys.readouterr().out)
    print(f"case 1.1 tracking HIL: {s['theorem_violations']} violations, statuses "
          f"{s['statuses']}, max deviation {s['max_deviation_u']:.1e} (u) / "
          f"{s['max_deviation_xhat']:.1e} (xhat), instructions per step "
          f"{s['instructions_per_step']['max']:.0f} (max)")
    assert code == 0
    assert s["family"] == "tracking-tube" and s["samples"] == 80
    assert s["theorem_violations"] == 0 and s["statuses"] == ["ok"]
    assert s["reference_levels"] == [[-25.0], [-10.0], [0.0], [3.0]]
    assert s["max_deviation_u"] <= HIL_TRAJECTORY_TOL and s["within_tolerance"]
    assert s["max_deviation_u"] > 0.0  # float32 firmware, float64 Python
    lines = [json.loads(ln) for ln in (out / "hil-log.jsonl").read_text().splitlines()]
    refs = [ln["r"][0] for ln in lines if ln.get("event") == "sample"]
    assert refs[:20] == [-10.0] * 20 and refs[20:40] == [3.0] * 20 and refs[-1] == 0.0
    assert (out / "hil-tracking.png").stat().st_size > 10_000


def test_small_tracking_design_on_the_atmega328p_and_a_bad_reference(tmp_path):
    """The system not in the repo on simavr with the default jumps (the range's ends are
    unreachable); then a reference outside the range, sent in a valid frame, is answered
    bad_input with the safe input and the estimate kept."""
    from tubempc.hil.link import Emulator, Link
    from tubempc.hil.tracking import run_hil_tracking

    needs_hil("avr")
    d = small_tracking()
    res = run_hil_tracking(d, "avr", tmp_path / "hil", steps=60, seed=3)
    s = res.summary
    print(f"small tracking design on simavr: {s['theorem_violations']} violations, max "
          f"deviation {s['max_deviation_u']:.1e}")
    assert s["theorem_violations"] == 0 and s["statuses"] == ["ok"]
    assert s["within_tolerance"]
    assert {tuple(r) for r in s["reference_levels"]} == {(-2.0,), (0.0,), (2.0,)}
    elf = res.files["elf"]
    sys_ = d.system
    with Emulator(elf, tmp_path / "probe.log", target="avr") as emu:
        link = Link(emu.sock, Layout(sys_.nx, sys_.nu, sys_.ny, sys_.n_vertices, 1),
                    emulator=emu)
        link.init([0.1, -0.1])
        ok = link.step([0.1], [0.5, 0.5], [1.0])
        assert ok.status_name == "ok"
        bad = link.step([0.1], [0.5, 0.5], [2.5])  # the range is [-2, 2]
        assert bad.status_name == "bad_input" and bad.stage == ok.stage + 1
        np.testing.assert_array_equal(bad.u, d.safe_input)
        np.testing.assert_array_equal(bad.xhat, ok.xhat)
        nan = link.step([0.1], [0.5, 0.5], [float("nan")])
        assert nan.status_name == "bad_input"
        again = link.step([0.1], [0.5, 0.5], [1.0])  # a good reference: stepping resumes
        assert again.status_name == "ok" and again.stage == min(ok.stage + 1, d.n_stages)


def test_bad_arguments_are_typed(tmp_path, case11_path):
    from tubempc import load_design
    from tubempc.hil.cli import _reference
    from tubempc.hil.tracking import run_hil_tracking

    d = load_design(case11_path)
    with pytest.raises(DimensionError, match="tracking-tube"):
        run_hil_tracking(SimpleNamespace(kind="offline-tube"), "cortex-m4", tmp_path)
    needs_hil("cortex-m4")
    with pytest.raises(DimensionError, match="reference range"):
        run_hil_tracking(d, "cortex-m4", tmp_path, steps=5, reference=[[40.0]])
    with pytest.raises(DimensionError, match="infeasible"):
        run_hil_tracking(d, "cortex-m4", tmp_path, steps=5, xhat0=[-49.0, 40.0])
    args = SimpleNamespace(reference="-10,x", reference_period=None)
    with pytest.raises(DimensionError, match="--reference must be numbers"):
        _reference(args, d, 10)
    args = SimpleNamespace(reference="1,2;3,4", reference_period=None)
    with pytest.raises(DimensionError, match="1 component"):
        _reference(args, d, 10)
    args = SimpleNamespace(reference="-10,3", reference_period=3)
    R = _reference(args, d, 8)
    np.testing.assert_array_equal(R[:, 0], [-10, -10, -10, 3, 3, 3, 3, 3])


def test_link_faults_do_not_change_the_tracking_loop(tmp_path):
    """Bit flips (the reference field included), truncations, drops, garbage and reply faults
    on QEMU: the firmware rejects every bad frame, steps once per sample, and the loop is bit
    for bit the fault-free one (same seed), with no theorem violation."""
    from tubempc.hil import Faults
    from tubempc.hil.tracking import run_hil_tracking

    needs_hil("cortex-m4")
    d = small_tracking()
    clean = run_hil_tracking(d, "cortex-m4", tmp_path / "clean", steps=40, seed=5,
                             figures=False)
    faulty = run_hil_tracking(d, "cortex-m4", tmp_path / "faulty", steps=40, seed=5,
                              figures=False,
                              faults=Faults(flip=0.25, truncate=0.1, drop=0.05, garbage=0.1,
                                            drop_reply=0.05, corrupt_reply=0.05, seed=2))
    s = faulty.summary
    print(f"tracking HIL with faults: {s['frames_sent']} frames, {s['bad_frames_detected']} "
          f"rejected by the firmware, {s['theorem_violations']} violations")
    assert s["theorem_violations"] == 0 and s["statuses"] == ["ok"]
    assert s["bad_frames_detected"] > 5 and s["frames_sent"] > 50
    np.testing.assert_array_equal(faulty.u, clean.u)
    np.testing.assert_array_equal(faulty.xhat, clean.xhat)
