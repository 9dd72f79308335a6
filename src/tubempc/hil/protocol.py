"""The framed serial protocol between the plant twin and the controller firmware (issue 8).

Every frame, in either direction, is::

    0xA5 | LEN | SEQ | TYPE | PAYLOAD (LEN bytes) | CRC_HI | CRC_LO

``LEN`` is the payload length (one byte), ``SEQ`` a sequence number (mod 256), ``TYPE`` one
byte, and the CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no
reflection, no final XOR; check value 0x29B1 for ``b"123456789"``) over ``LEN SEQ TYPE
PAYLOAD``, sent big-endian. Numbers in payloads are little-endian (float32 and uint32).
A STEP payload is ``y, lam`` (float32), followed for a tracking design (``Layout.nr > 0``,
issue 17) by the reference ``r`` (nr float32): the reference is inside the payload, so the
CRC covers it like every other field, and a frame whose reference was corrupted is rejected
(NACK_CRC) before the firmware uses it.
A CRC-16 detects every error of one or two bits and every burst of up to 16 bits in frames
this short (Koopman & Chakravarty 2004, "Cyclic redundancy code (CRC) polynomial selection for
embedded networks"). See docs/hil.md for the message types and the sequence rules.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from tubempc.errors import DimensionError

__all__ = ["START", "T_INIT", "T_STEP", "T_ACK", "T_NACK", "NACK_CRC", "NACK_LENGTH",
           "NACK_SEQUENCE", "STATUS_NAMES", "HEADER", "TRAILER", "crc16_ccitt_false",
           "encode_frame", "Frame", "FrameParser", "Layout", "Reply"]

START = 0xA5
#: Requests (host -> firmware).
T_INIT, T_STEP = 0x49, 0x53  # 'I': payload xhat0; 'S': payload y, lam (and r: tracking)
#: Replies (firmware -> host).
T_ACK, T_NACK = 0x41, 0x4E  # 'A', 'N'
#: Status byte of a NACK: why the request was rejected (estimate and stage unchanged).
NACK_CRC, NACK_LENGTH, NACK_SEQUENCE = 0x10, 0x11, 0x12
#: Status byte of a reply -> name (0..2 are tmpc_step's own statuses).
STATUS_NAMES = {0: "ok", 1: "infeasible", 2: "bad_input", NACK_CRC: "nack_crc",
                NACK_LENGTH: "nack_length", NACK_SEQUENCE: "nack_sequence"}
HEADER = 4  # start, len, seq, type
TRAILER = 2  # CRC
#: Reply payload before the float32 vectors: status u8, stage u8, echo u16 (the CRC field of
#: the request answered), n_steps u32, n_rejected u32, ticks u32.
_REPLY_HEAD = struct.Struct("<BBHIII")


def crc16_ccitt_false(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (bitwise; frames are ~30 bytes, speed is irrelevant)."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def encode_frame(seq: int, ftype: int, payload: bytes) -> bytes:
    """The bytes of one frame (see the module docstring)."""
    if not (isinstance(seq, (int, np.integer)) and 0 <= int(seq) <= 255):
        raise DimensionError(f"seq must be an integer in 0..255; got {seq!r}")
    if not (isinstance(ftype, (int, np.integer)) and 0 <= int(ftype) <= 255):
        raise DimensionError(f"ftype must be an integer in 0..255; got {ftype!r}")
    payload = bytes(payload)
    if len(payload) > 255:
        raise DimensionError(f"payload must be at most 255 bytes; got {len(payload)}")
    body = bytes((len(payload), int(seq), int(ftype))) + payload
    crc = crc16_ccitt_false(body)
    return bytes((START,)) + body + bytes((crc >> 8, crc & 0xFF))


@dataclass(frozen=True)
class Frame:
    """A received frame whose CRC and length checked."""

    seq: int
    ftype: int
    payload: bytes


class FrameParser:
    """Incremental frame parser with resynchronisation.

    ``feed(data)`` returns the frames completed by ``data``. A byte that cannot start a frame
    is garbage; a start byte whose length is not allowed for any type, or whose frame fails
    its CRC, is dropped *alone* and the scan resumes at the next byte, so a valid frame right
    after (or inside) garbage is never lost. Counters: ``garbage_bytes``, ``bad_length``,
    ``bad_crc``.

    Parameters
    ----------
    lengths:
        Allowed payload length of each frame type (``{type: LEN}``); a frame whose ``LEN``
        is not one of them is rejected at once, before waiting for its payload (a corrupt
        length must not make the parser wait for up to 255 bytes).
    """

    def __init__(self, lengths: dict[int, int]) -> None:
        self.lengths = dict(lengths)
        self._allowed = frozenset(self.lengths.values())
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.bad_length = 0
        self.bad_crc = 0

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def reset(self) -> None:
        """Drop any partial frame (the counters stay)."""
        self._buf.clear()

    def feed(self, data: bytes | bytearray | Iterable[int]) -> list[Frame]:
        self._buf.extend(bytes(data))
        out: list[Frame] = []
        buf = self._buf
        while buf:
            if buf[0] != START:
                i = buf.find(START)
                n = len(buf) if i < 0 else i
                self.garbage_bytes += n
                del buf[:n]
                continue
            if len(buf) < 2:
                break
            n = buf[1]
            if n not in self._allowed:
                self.bad_length += 1
                del buf[:1]
                continue
            if len(buf) < HEADER + n + TRAILER:
                break
            end = HEADER + n
            crc = crc16_ccitt_false(buf[1:end])
            ftype = buf[3]
            if crc != (buf[end] << 8 | buf[end + 1]):
                self.bad_crc += 1
                del buf[:1]
                continue
            if self.lengths.get(ftype) != n:
                self.bad_length += 1
                del buf[:1]
                continue
            out.append(Frame(buf[2], ftype, bytes(buf[HEADER:end])))
            del buf[:end + TRAILER]
        return out


@dataclass(frozen=True)
class Reply:
    """A decoded reply: ``status`` (0..2 tmpc_step's, NACK_* a rejection), ``stage`` the
    1-based stage the step used, ``echo`` the CRC field of the request it answers (0 for a
    length rejected before the CRC was read), the firmware's counters (``n_steps``
    tmpc_step calls since the last INIT, ``n_rejected`` rejected frames since boot), ``ticks``
    the SysTick count of the step (QEMU ``-icount``: 25.6 ticks per *instruction*, not
    cycles), ``u`` the input (the safe input on every status but ok) and ``xhat`` the
    estimate the next step uses."""

    seq: int
    nack: bool
    status: int
    stage: int
    echo: int
    n_steps: int
    n_rejected: int
    ticks: int
    u: np.ndarray
    xhat: np.ndarray

    @property
    def status_name(self) -> str:
        return STATUS_NAMES.get(self.status, f"unknown_{self.status:#04x}")


@dataclass(frozen=True)
class Layout:
    """Payload sizes and codecs for a controller of ``nx`` states, ``nu`` inputs, ``ny``
    outputs and ``nv`` vertices (all float32 on the wire), and ``nr`` references (tracking
    designs; 0 for the other families, whose STEP frames are unchanged)."""

    nx: int
    nu: int
    ny: int
    nv: int
    nr: int = 0

    def __post_init__(self) -> None:
        for name in ("nx", "nu", "ny", "nv"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and 1 <= int(v) <= 16):
                raise DimensionError(f"{name} must be an integer in 1..16; got {v!r}")
        if not (isinstance(self.nr, (int, np.integer)) and not isinstance(self.nr, bool)
                and 0 <= int(self.nr) <= 16):
            raise DimensionError(f"nr must be an integer in 0..16; got {self.nr!r}")

    @property
    def init_len(self) -> int:
        return 4 * self.nx

    @property
    def step_len(self) -> int:
        return 4 * (self.ny + self.nv + self.nr)

    @property
    def reply_len(self) -> int:
        return _REPLY_HEAD.size + 4 * (self.nu + self.nx)

    def request_parser(self) -> FrameParser:
        return FrameParser({T_INIT: self.init_len, T_STEP: self.step_len})

    def reply_parser(self) -> FrameParser:
        return FrameParser({T_ACK: self.reply_len, T_NACK: self.reply_len})

    @staticmethod
    def _f32(values: object, name: str, size: int) -> bytes:
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.shape != (size,):
            raise DimensionError(f"{name} must have shape ({size},); got {np.shape(values)}")
        return arr.astype("<f4").tobytes()

    def init_frame(self, seq: int, xhat0: object) -> bytes:
        return encode_frame(seq, T_INIT, self._f32(xhat0, "xhat0", self.nx))

    def step_frame(self, seq: int, y: object, lam: object, r: object = None) -> bytes:
        """A STEP frame; ``r`` (shape ``(nr,)``) is required exactly when ``nr > 0``."""
        if (r is None) != (self.nr == 0):
            raise DimensionError(f"r must be given with shape ({self.nr},) for a tracking "
                                 f"layout and omitted otherwise (nr = {self.nr}); got "
                                 f"{'none' if r is None else np.shape(r)}")
        ref = b"" if r is None else self._f32(r, "r", self.nr)
        return encode_frame(seq, T_STEP, self._f32(y, "y", self.ny)
                            + self._f32(lam, "lam", self.nv) + ref)

    def decode_step(self, payload: bytes) -> tuple[np.ndarray, np.ndarray]:
        """(y, lam) of a STEP payload (see :meth:`decode_reference` for r)."""
        if len(payload) != self.step_len:
            raise DimensionError(f"a STEP payload has {self.step_len} bytes; got {len(payload)}")
        v = np.frombuffer(payload, dtype="<f4").astype(float)
        return v[:self.ny], v[self.ny:self.ny + self.nv]

    def decode_reference(self, payload: bytes) -> np.ndarray:
        """r of a STEP payload of a tracking layout (empty for nr = 0)."""
        if len(payload) != self.step_len:
            raise DimensionError(f"a STEP payload has {self.step_len} bytes; got {len(payload)}")
        return np.frombuffer(payload, dtype="<f4").astype(float)[self.ny + self.nv:]

    def reply_payload(self, status: int, stage: int, echo: int, n_steps: int, n_rejected: int,
                      ticks: int, u: object, xhat: object) -> bytes:
        """A reply payload (what the firmware sends; used by tests and a Python mock)."""
        return (_REPLY_HEAD.pack(status, stage, echo, n_steps, n_rejected, ticks)
                + self._f32(u, "u", self.nu) + self._f32(xhat, "xhat", self.nx))

    def decode_reply(self, frame: Frame) -> Reply:
        if frame.ftype not in (T_ACK, T_NACK) or len(frame.payload) != self.reply_len:
            raise DimensionError(f"not a reply frame of {self.reply_len} bytes: type "
                                 f"{frame.ftype:#04x}, {len(frame.payload)} bytes")
        status, stage, echo, n_steps, n_rej, ticks = _REPLY_HEAD.unpack_from(frame.payload)
        v = np.frombuffer(frame.payload, dtype="<f4", offset=_REPLY_HEAD.size).astype(float)
        u, xhat = v[:self.nu].copy(), v[self.nu:].copy()
        u.setflags(write=False)
        xhat.setflags(write=False)
        return Reply(frame.seq, frame.ftype == T_NACK, status, stage, echo, n_steps, n_rej,
                     ticks, u, xhat)
