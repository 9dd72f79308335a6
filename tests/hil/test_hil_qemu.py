"""The case-3 closed loop with the firmware in QEMU (mps2-an386) over the emulated UART.

Skipped, with a message naming `make toolchains`, where qemu-system-arm or arm-none-eabi-gcc
is missing. One design build (~4 s) is shared; each run starts its own emulator.
"""

from __future__ import annotations

import json
import os
import signal
import threading

import numpy as np
import pytest

from tubempc.hil import (
    EmulatorExitedError,
    EmulatorStalledError,
    Faults,
    Layout,
    run_hil,
)
from tubempc.tolerances import HIL_TRAJECTORY_TOL

from ._hil_helpers import needs_hil

pytestmark = pytest.mark.embedded


@pytest.fixture(scope="module")
def case3():
    needs_hil("cortex-m4")
    from tubempc.cases import case_3

    return case_3.build(variants=False)


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_hil_closed_loop_matches_python(case3, tmp_path):
    res = run_hil("case-3.1", "cortex-m4", tmp_path, built=case3)
    s = res.summary
    assert s["samples"] == 5 * 90 and len(res.runs) == 5
    assert s["max_deviation_x"] <= HIL_TRAJECTORY_TOL
    assert s["max_deviation_u"] <= HIL_TRAJECTORY_TOL
    assert s["within_tolerance"] and s["constraint_violations"] == 0
    assert s["bad_frames_detected"] == 0 and s["deadline_misses"] == 0
    assert s["instructions_per_step"]["max"] > 0
    for r in res.runs:
        assert set(r.status) == {"ok"}
        # float32 firmware, not a copy of the Python loop: the inputs differ in the last bits
        assert 0 < np.max(np.abs(r.u - r.u_python)) <= HIL_TRAJECTORY_TOL
    assert (tmp_path / "fig-4-10.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "summary.json").read_text())["samples"] == 450
    rows = _lines(tmp_path / "hil-log.jsonl")
    samples = [r for r in rows if r["event"] == "sample"]
    assert len(samples) == 450 and samples[-1]["n_steps"] == 90
    frames = [r for r in rows if r["event"] == "frame"]
    assert sum(r["outcome"] == "ack" for r in frames) == 450 + 5  # + 5 INIT frames
    # the only other outcome on a clean link: the first INIT may time out while QEMU boots
    assert all(r["k"] == -1 and r["outcome"] == "timeout" for r in frames
               if r["outcome"] != "ack")
    assert rows[0]["event"] == "start" and rows[-1]["event"] == "end"


def test_fault_injection_every_bad_frame_detected(case3, tmp_path):
    faults = Faults(flip=0.45, truncate=0.05, drop=0.03, garbage=0.2, drop_reply=0.1,
                    corrupt_reply=0.05, seed=8)
    steps = 450
    res = run_hil("case-3.1", "cortex-m4", tmp_path, built=case3, steps=steps, variants=[4],
                  faults=faults, reply_timeout=0.02, figures=False)
    s = res.summary
    assert s["frames_sent"] >= 1000
    rows = _lines(tmp_path / "hil-log.jsonl")
    frames = [r for r in rows if r["event"] == "frame"]
    bad = [r for r in frames if r["fault"] in ("flip", "truncate")]
    assert len(bad) >= 300
    # No corrupted or cut request was ever acknowledged: every ACK echoes the CRC of the intact
    # frame (an ACK read after a bad attempt answers an earlier intact retransmission)
    acks = [r for r in frames if r["outcome"] == "ack"]
    assert all(r["echo"] == int(r["frame"][-4:], 16) for r in acks)
    flipped_acked = [r for r in bad if r["outcome"] == "ack" and r["tx"] != r["frame"]]
    assert all(r["echo"] != int(r["tx"][-4:], 16) or r["tx"][-4:] == r["frame"][-4:]
               for r in flipped_acked)
    assert s["bad_frames_detected"] >= sum(r["outcome"] == "nack" for r in bad) > 0
    # Exactly one firmware step per sample: no bad frame and no retransmission stepped it
    samples = [r for r in rows if r["event"] == "sample"]
    assert [r["n_steps"] for r in samples] == list(range(1, steps + 1))
    # Hence the loop is the fault-free one, and the plant stays inside its constraints
    assert s["max_deviation_x"] <= HIL_TRAJECTORY_TOL
    assert s["constraint_violations"] == 0
    # corrupted replies were caught by the host's parser (and the request retransmitted)
    assert s["host_rejected_reply_frames"] > 0
    # Every NACK carried the design's safe input
    safe = np.float32(np.asarray(case3.design.safe_input, dtype=float).reshape(-1))
    nacks = [r for r in frames if r["outcome"] == "nack"]
    assert nacks
    # Re-parse the whole received stream in order: a reply can straddle two attempts (a timeout
    # mid-frame, the rest read by the next attempt), so one attempt's bytes need not hold it.
    layout = Layout(2, 1, 1, 4)
    stream = b"".join(bytes.fromhex(r["rx"]) for r in frames)
    nack_replies = [rep for rep in (layout.decode_reply(f)
                                    for f in layout.reply_parser().feed(stream)) if rep.nack]
    assert len(nack_replies) >= len(nacks)
    for rep in nack_replies:
        np.testing.assert_array_equal(rep.u, safe)


def test_killed_emulator_clear_error_and_log_kept(case3, tmp_path):
    seen = {}

    def kill_later(emu):
        seen["emu"] = emu
        threading.Timer(0.6, emu.kill).start()

    with pytest.raises(EmulatorExitedError, match="closed the serial link"):
        run_hil("case-3.1", "cortex-m4", tmp_path, built=case3, variants=[0],
                realtime_factor=600.0, on_connected=kill_later, figures=False)
    assert seen["emu"].proc.poll() is not None
    rows = _lines(tmp_path / "hil-log.jsonl")
    assert rows[0]["event"] == "start" and rows[-1]["event"] == "error"
    assert rows[-1]["type"] == "EmulatorExitedError"
    assert 0 < sum(r["event"] == "sample" for r in rows) < 90


def test_stalled_emulator_is_stopped(case3, tmp_path):
    seen = {}

    def freeze(emu):
        seen["emu"] = emu
        os.killpg(emu.proc.pid, signal.SIGSTOP)

    with pytest.raises(EmulatorStalledError, match="no valid reply"):
        run_hil("case-3.1", "cortex-m4", tmp_path, built=case3, variants=[0], steps=5,
                stall_timeout=0.5, on_connected=freeze, figures=False)
    seen["emu"].proc.wait(timeout=10)  # killed, not left stopped
    assert _lines(tmp_path / "hil-log.jsonl")[-1]["type"] == "EmulatorStalledError"


def test_paced_run_counts_deadline_misses(case3, tmp_path):
    res = run_hil("case-3.1", "cortex-m4", tmp_path, built=case3, variants=[2], steps=8,
                  realtime_factor=3000.0, deadline_s=1e-7, figures=False)
    assert res.summary["deadline_misses"] == 8  # nothing finishes in 0.1 us
    res = run_hil("case-3.1", "cortex-m4", tmp_path / "b", built=case3, variants=[2], steps=8,
                  realtime_factor=3000.0, figures=False)
    assert res.summary["deadline_s"] == pytest.approx(60.0 / 3000.0)


# --- ATmega328P in simavr (the libsimavr UART-to-TCP bridge) -----------------------------

@pytest.fixture(scope="module")
def avr_ready(case3):
    needs_hil("avr")
    return case3


def test_avr_closed_loop_matches_python_and_cortex_m4(avr_ready, tmp_path):
    avr = run_hil("case-3.1", "avr", tmp_path / "avr", built=avr_ready, variants=[0, 4],
                  figures=False)
    m4 = run_hil("case-3.1", "cortex-m4", tmp_path / "m4", built=avr_ready, variants=[0, 4],
                 figures=False)
    assert avr.summary["within_tolerance"] and avr.summary["constraint_violations"] == 0
    for a, b in zip(avr.runs, m4.runs, strict=True):
        assert set(a.status) == {"ok"}
        # strict C99 float32 on both: the same bits on the AVR and on the Cortex-M4F
        np.testing.assert_array_equal(a.u, b.u)


def test_avr_fault_injection(avr_ready, tmp_path):
    faults = Faults(flip=0.45, truncate=0.05, drop=0.03, garbage=0.2, drop_reply=0.1,
                    corrupt_reply=0.05, seed=3)
    res = run_hil("case-3.1", "avr", tmp_path, built=avr_ready, steps=120, variants=[4],
                  faults=faults, figures=False)
    s = res.summary
    rows = _lines(tmp_path / "hil-log.jsonl")
    frames = [r for r in rows if r["event"] == "frame"]
    assert s["frames_sent"] >= 250 and s["bad_frames_detected"] > 0
    assert all(r["echo"] == int(r["frame"][-4:], 16) for r in frames if r["outcome"] == "ack")
    samples = [r for r in rows if r["event"] == "sample"]
    assert [r["n_steps"] for r in samples] == list(range(1, 121))
    assert s["max_deviation_x"] <= HIL_TRAJECTORY_TOL and s["constraint_violations"] == 0


def test_emulator_cleaned_up_when_the_body_raises(case3, tmp_path):
    from tubempc.hil import build_firmware
    from tubempc.hil.link import Emulator

    elf = build_firmware(case3.design, tmp_path / "fw")
    with pytest.raises(RuntimeError, match="boom"):
        with Emulator(elf, tmp_path / "emu.log") as emu:
            assert emu.alive
            raise RuntimeError("boom")
    assert emu.proc.poll() is not None and emu.sock is None
