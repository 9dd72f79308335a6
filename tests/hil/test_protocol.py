"""The framed protocol in Python (tubempc.hil.protocol): CRC, round trips, corruption,
truncation, resynchronisation. No emulator needed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubempc.errors import DimensionError
from tubempc.hil.link import Faults
from tubempc.hil.protocol import (
    NACK_CRC,
    START,
    T_ACK,
    T_NACK,
    T_STEP,
    Frame,
    FrameParser,
    Layout,
    crc16_ccitt_false,
    encode_frame,
)

LAYOUT = Layout(nx=2, nu=1, ny=1, nv=4)  # the case-3 controller


def test_crc_check_value():
    # The catalogued check value of CRC-16/CCITT-FALSE (Greg Cook's CRC catalogue).
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc16_ccitt_false(b"") == 0xFFFF


def test_step_round_trip():
    y, lam = [-2.75], [0.1, 0.2, 0.3, 0.4]
    frame = LAYOUT.step_frame(7, y, lam)
    assert frame[0] == START and frame[1] == LAYOUT.step_len and len(frame) == 4 + 20 + 2
    (got,) = LAYOUT.request_parser().feed(frame)
    assert (got.seq, got.ftype) == (7, T_STEP)
    y2, lam2 = LAYOUT.decode_step(got.payload)
    np.testing.assert_array_equal(y2, np.float32(y))
    np.testing.assert_array_equal(lam2, np.float32(lam))


def test_reply_round_trip():
    payload = LAYOUT.reply_payload(1, 3, 0xBEEF, 1234, 56, 34944, [4.5], [0.25, -2.5])
    for ftype in (T_ACK, T_NACK):
        (fr,) = LAYOUT.reply_parser().feed(encode_frame(200, ftype, payload))
        rep = LAYOUT.decode_reply(fr)
        assert (rep.seq, rep.nack, rep.status, rep.stage) == (200, ftype == T_NACK, 1, 3)
        assert rep.echo == 0xBEEF
        assert (rep.n_steps, rep.n_rejected, rep.ticks) == (1234, 56, 34944)
        assert rep.status_name == "infeasible"
        np.testing.assert_array_equal(rep.u, [4.5])
        np.testing.assert_array_equal(rep.xhat, [0.25, -2.5])
        assert not rep.u.flags.writeable


def test_every_single_bit_corruption_is_detected():
    frame = LAYOUT.step_frame(42, [1.5], [0.25] * 4)
    for bit in range(len(frame) * 8):
        bad = bytearray(frame)
        bad[bit // 8] ^= 0x80 >> (bit % 8)
        parser = LAYOUT.request_parser()
        assert parser.feed(bytes(bad)) == [], f"bit {bit} not detected"
        # ... and the link recovers: the next intact frame is received
        assert parser.feed(frame) == [Frame(42, T_STEP, frame[4:-2])], f"bit {bit}"


def test_bad_crc_and_bad_length_counted():
    frame = bytearray(LAYOUT.step_frame(1, [0.0], [0.25] * 4))
    frame[10] ^= 0x01
    p = LAYOUT.request_parser()
    assert p.feed(bytes(frame)) == [] and p.bad_crc == 1
    p2 = LAYOUT.request_parser()
    assert p2.feed(bytes((START, 99))) == [] and p2.bad_length == 1 and p2.pending == 0


def test_truncated_frame_waits_then_completes():
    frame = LAYOUT.step_frame(9, [3.0], [1.0, 0.0, 0.0, 0.0])
    for cut in range(1, len(frame)):
        p = LAYOUT.request_parser()
        assert p.feed(frame[:cut]) == []
        assert p.pending == cut
        assert len(p.feed(frame[cut:])) == 1


def test_truncated_frame_then_a_new_frame_resynchronises():
    frame = LAYOUT.step_frame(9, [3.0], [1.0, 0.0, 0.0, 0.0])
    nxt = LAYOUT.step_frame(10, [2.0], [0.0, 1.0, 0.0, 0.0])
    for cut in range(1, len(frame)):
        got = LAYOUT.request_parser().feed(frame[:cut] + nxt)
        assert [f.seq for f in got] == [10], f"cut {cut}"


def test_resynchronisation_after_garbage_with_start_bytes():
    frame = LAYOUT.step_frame(5, [1.0], [0.5, 0.5, 0.0, 0.0])
    garbage = bytes([0x00, START, START, LAYOUT.step_len, 5, T_STEP, 1, 2, 3, START, 0xFF])
    p = LAYOUT.request_parser()
    got = p.feed(garbage + frame + garbage + frame)
    assert [f.seq for f in got] == [5, 5]
    assert p.garbage_bytes > 0


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=60), st.binary(max_size=60), st.integers(1, 60))
def test_frame_recovered_from_any_garbage(pre, post, chunk):
    frame = LAYOUT.step_frame(77, [0.5], [0.25] * 4)
    p = LAYOUT.request_parser()
    data = pre + frame + post
    got = []
    for i in range(0, len(data), chunk):  # any split into reads
        got += p.feed(data[i:i + chunk])
    assert Frame(77, T_STEP, frame[4:-2]) in got


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_injected_flips_are_always_detected(seed):
    """The fault injector flips 1-3 bits in one 16-bit window: a burst CRC-16 always catches,
    so no flipped request can ever be accepted (the embedded test relies on it)."""
    frame = LAYOUT.step_frame(3, [1.0], [0.25] * 4)
    f = Faults(flip=1.0, seed=seed)
    kind, bad = f.request(frame)
    assert kind == "flip" and bad != frame
    assert LAYOUT.request_parser().feed(bad) == []


def test_faults_validation_and_kinds():
    with pytest.raises(DimensionError, match="Faults.flip"):
        Faults(flip=1.5)
    with pytest.raises(DimensionError, match="must be <= 1"):
        Faults(flip=0.6, truncate=0.6)
    frame = LAYOUT.step_frame(3, [1.0], [0.25] * 4)
    assert Faults(drop=1.0).request(frame) == ("drop", b"")
    kind, data = Faults(truncate=1.0).request(frame)
    assert kind == "truncate" and 1 <= len(data) < len(frame) and frame.startswith(data)
    kind, data = Faults(garbage=1.0).request(frame)
    assert kind == "garbage" and data.endswith(frame) and len(data) > len(frame)


def test_bad_arguments_are_typed_errors():
    with pytest.raises(DimensionError, match=r"y must have shape \(1,\)"):
        LAYOUT.step_frame(1, [1.0, 2.0], [0.25] * 4)
    with pytest.raises(DimensionError, match="seq"):
        encode_frame(256, T_STEP, b"")
    with pytest.raises(DimensionError, match="payload"):
        encode_frame(0, T_STEP, bytes(256))
    with pytest.raises(DimensionError, match="nx"):
        Layout(0, 1, 1, 1)
    with pytest.raises(DimensionError, match="not a reply"):
        LAYOUT.decode_reply(Frame(0, T_STEP, b""))
    with pytest.raises(DimensionError, match="STEP payload"):
        LAYOUT.decode_step(b"123")


def test_frames_of_the_other_families_are_unchanged_by_the_reference_field():
    """nr = 0 (offline- and scheduled-tube) keeps the STEP frame of issue 8 byte for byte;
    a tracking layout appends r (float32) inside the payload, so the CRC covers it."""
    import struct

    body = struct.pack("<5f", 0.5, 0.1, 0.2, 0.3, 0.4)
    assert LAYOUT.step_frame(9, [0.5], [0.1, 0.2, 0.3, 0.4]) == encode_frame(9, T_STEP, body)
    tracking = Layout(nx=2, nu=1, ny=1, nv=4, nr=1)
    f = tracking.step_frame(9, [0.5], [0.1, 0.2, 0.3, 0.4], [70.0])
    assert f == encode_frame(9, T_STEP, body + struct.pack("<f", 70.0))
    assert tracking.step_len == LAYOUT.step_len + 4
    assert LAYOUT.decode_reference(body).size == 0


def test_nack_status_names():
    payload = LAYOUT.reply_payload(NACK_CRC, 1, 0, 0, 1, 0, [0.0], [0.0, 0.0])
    rep = LAYOUT.decode_reply(Frame(0, T_NACK, payload))
    assert rep.nack and rep.status_name == "nack_crc"


def test_parser_with_explicit_lengths():
    p = FrameParser({0x10: 0})
    assert p.feed(encode_frame(1, 0x10, b"")) == [Frame(1, 0x10, b"")]
