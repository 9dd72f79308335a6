"""The HIL firmware image, the emulator process and the serial link to it (issue 8).

- :func:`build_firmware`: :func:`~tubempc.codegen.export_c` (float32) plus the UART main loop
  (:mod:`tubempc.codegen._c_uart`), compiled for QEMU mps2-an386 (Cortex-M4F) or the
  ATmega328P (with the libsimavr UART-to-TCP bridge) with the strict C99 flags of the codegen
  Makefile (``-std=c99``: no FP contraction, so both give the same float32 bits).
- :class:`Emulator`: a context manager around ``qemu-system-arm`` with
  ``-serial tcp:127.0.0.1:PORT,server=on,wait=on,nodelay=on`` (without ``nodelay`` each round
  trip costs ~47 ms: Nagle + delayed ACK). The process runs in its own process group, which is
  killed on exit, whatever happened inside the ``with``.
- :class:`Link`: request/reply exchanges with retransmission (see docs/hil.md), optional fault
  injection (:class:`Faults`), and a typed error when the emulator stalls or dies.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.errors import (
    CodegenError,
    DimensionError,
    EmulatorExitedError,
    EmulatorStalledError,
    HILError,
)
from tubempc.hil.protocol import Layout, Reply

__all__ = ["HILError", "EmulatorStalledError", "EmulatorExitedError", "TOOLS",
           "missing_tools", "build_firmware", "Emulator", "Faults", "Attempt", "Link"]

#: Programs each HIL target needs (Debian: ``make toolchains``); avr also needs libsimavr.
TOOLS = {"cortex-m4": ("arm-none-eabi-gcc", "qemu-system-arm"), "avr": ("avr-gcc", "cc")}
_SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")
_AVR = ["-mmcu=atmega328p", "-DF_CPU=16000000UL", "-mcall-prologues", "-mrelax"]
_M4 = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]
_STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
_LD = ["-nostartfiles", "-T", "cortexm.ld", "--specs=nano.specs", "--specs=nosys.specs",
       "-Wl,--gc-sections"]


def missing_tools(target: str = "cortex-m4") -> list[str]:
    """The programs the HIL ``target`` needs but cannot find."""
    if target not in TOOLS:
        raise CodegenError(f"HIL target must be one of {', '.join(TOOLS)}; got {target!r}")
    missing = [t for t in TOOLS[target] if shutil.which(t) is None]
    if target == "avr" and not _SIMAVR_HEADER.exists():
        missing.append(str(_SIMAVR_HEADER) + " (libsimavr-dev)")
    return missing


def require_build_tools(target: str) -> None:
    """Raise unless the HIL ``target``'s programs are all found.

    Parameters
    ----------
    target:
        A key of :data:`TOOLS`.

    Raises
    ------
    CodegenError
        A tool is missing (the message names them and ``make toolchains``).
    """
    missing = missing_tools(target)
    if missing:
        raise CodegenError(f"cannot build the HIL firmware: missing {', '.join(missing)} "
                           "(install them with `make toolchains`)")


def cortex_m4_build_steps(bdir: Path) -> list[list[str]]:
    """The compiler calls of a Cortex-M4F HIL image, run in the source folder: the platform
    file (-Wall), then ``tubempc.c``, ``tubempc_data.c`` and ``hil_main.c`` with the strict
    C99 flags, linked into ``bdir/hil.elf``.

    Parameters
    ----------
    bdir:
        The build folder (``build/hil`` of the source folder).

    Returns
    -------
    list of list of str
        The command lines, in order.
    """
    cc = "arm-none-eabi-gcc"
    return [[cc, *_M4, "-std=c99", "-Wall", "-Os", "-c", "-o", str(bdir / "platform.o"),
             "platform_cortexm.c"],
            [cc, *_M4, *_STRICT, "-Os", "-ffunction-sections", "-fdata-sections", *_LD,
             "-o", str(bdir / "hil.elf"), "tubempc.c", "tubempc_data.c", "hil_main.c",
             str(bdir / "platform.o")]]


def run_build_steps(steps: list[list[str]], out: Path) -> None:
    """Run the build's command lines in ``out``, in order, each within 300 s.

    Parameters
    ----------
    steps:
        The command lines.
    out:
        The source folder they run in.

    Raises
    ------
    CodegenError
        A command exits non-zero (the command and the end of its output are quoted).
    """
    for cmd in steps:
        proc = subprocess.run(cmd, cwd=out, capture_output=True, text=True, check=False,
                              timeout=300)
        if proc.returncode != 0:
            raise CodegenError(f"HIL firmware build failed in {out} (exit {proc.returncode}):"
                               f"\n{' '.join(cmd)}\n{(proc.stdout + proc.stderr)[-3000:]}")


def build_firmware(design: Any, outdir: str | Path, target: str = "cortex-m4") -> Path:
    """Export ``design`` (float32) into ``outdir`` and build ``build/hil/hil.elf``.

    Raises
    ------
    CodegenError
        A tool is missing (the message names ``make toolchains``) or the build fails (the
        compiler's output is quoted).
    """
    from tubempc.codegen import export_c
    from tubempc.codegen._c_uart import HIL_MAIN_C

    require_build_tools(target)
    out = Path(outdir).resolve()
    export_c(design, out, target=target, precision="float32")
    (out / "hil_main.c").write_text(HIL_MAIN_C)
    bdir = out / "build" / "hil"
    bdir.mkdir(parents=True, exist_ok=True)
    if target == "cortex-m4":
        steps = cortex_m4_build_steps(bdir)
    else:
        from tubempc.codegen._c_uart import SIMAVR_BRIDGE_C

        (out / "simavr_hil_bridge.c").write_text(SIMAVR_BRIDGE_C)
        cc = "avr-gcc"
        # avr-libc's headers are not -pedantic clean: the platform and main files get -Wall
        steps = [[cc, *_AVR, "-std=c99", "-Wall", "-Os", "-c", "-o", str(bdir / "platform.o"),
                  "platform_avr.c"],
                 [cc, *_AVR, "-std=c99", "-Wall", "-Werror", "-Os", "-c", "-o",
                  str(bdir / "hil_main.o"), "hil_main.c"],
                 [cc, *_AVR, *_STRICT, "-Os", "-ffunction-sections", "-fdata-sections",
                  "-Wl,--gc-sections", "-o", str(bdir / "hil.elf"), "tubempc.c",
                  "tubempc_data.c", str(bdir / "hil_main.o"), str(bdir / "platform.o")],
                 ["cc", "-O2", f"-I{_SIMAVR_HEADER.parent}", "-o",
                  str(bdir / "simavr_hil_bridge"), "simavr_hil_bridge.c", "-lsimavr",
                  "-lsimavrparts", "-lelf", "-lpthread"]]
    run_build_steps(steps, out)
    return bdir / "hil.elf"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Emulator:
    """The emulator running ``elf`` with its UART on a local TCP port: for ``cortex-m4``
    ``qemu-system-arm -M mps2-an386``, for ``avr`` the libsimavr bridge built beside the elf
    (``simavr_hil_bridge``, ATmega328P at 16 MHz).

    Use as a context manager: ``with Emulator(elf, log_path) as emu: emu.sock ...``. The
    process (its whole group) is terminated on exit, also when the body raised; its stderr
    goes to ``log_path``. ``icount`` (default) runs QEMU with ``-icount shift=10`` so the
    step's SysTick count is a deterministic instruction count (25.6 ticks per instruction).
    """

    def __init__(self, elf: str | Path, log_path: str | Path | None = None, *,
                 connect_timeout: float = 20.0, icount: bool = True,
                 target: str = "cortex-m4") -> None:
        if target not in TOOLS:
            raise CodegenError(f"HIL target must be one of {', '.join(TOOLS)}; got {target!r}")
        self.target = target
        self.elf = Path(elf)
        if not self.elf.exists():
            raise CodegenError(f"elf {self.elf} does not exist: build it first")
        self.log_path = Path(log_path) if log_path is not None else None
        self.connect_timeout = float(connect_timeout)
        self.icount = bool(icount)
        self.proc: subprocess.Popen | None = None
        self.sock: socket.socket | None = None
        self.port: int | None = None
        self._log: Any = None

    def command(self, port: int) -> list[str]:
        if self.target == "avr":
            return [str(self.elf.parent / "simavr_hil_bridge"), str(self.elf), str(port)]
        cmd = ["qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
               "-serial", f"tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on",
               "-semihosting-config", "enable=on,target=native"]
        if self.icount:
            cmd += ["-icount", "shift=10,align=off,sleep=off"]
        return cmd + ["-kernel", str(self.elf)]

    def __enter__(self) -> Emulator:
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start(self) -> None:
        self._log = open(self.log_path, "ab") if self.log_path else subprocess.DEVNULL
        for _ in range(5):  # the free port may be taken between probe and bind: retry
            self.port = _free_port()
            self.proc = subprocess.Popen(self.command(self.port), stdin=subprocess.DEVNULL,
                                         stdout=self._log, stderr=self._log,
                                         start_new_session=True)
            deadline = time.monotonic() + self.connect_timeout
            while time.monotonic() < deadline and self.proc.poll() is None:
                try:
                    sock = socket.create_connection(("127.0.0.1", self.port), timeout=1.0)
                except OSError:
                    time.sleep(0.02)
                    continue
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                sock.setblocking(False)
                self.sock = sock
                return
            if self.proc.poll() is None:
                break
        code = None if self.proc is None else self.proc.poll()
        raise EmulatorExitedError(f"the {self.target} emulator did not accept a connection on "
                                  f"127.0.0.1:{self.port} within {self.connect_timeout:g} s "
                                  f"(exit code {code}; log: {self.log_path})")

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """Kill the emulator's process group now (fault injection, stalls)."""
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(timeout=10)

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=3)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                self.kill()
        if self._log not in (None, subprocess.DEVNULL):
            self._log.close()
            self._log = None


@dataclass
class Faults:
    """Random link faults injected by the host, per request attempt (probabilities).

    ``flip``: 1-3 bits flipped inside one 16-bit window of the request (a burst the CRC is
    guaranteed to catch); ``truncate``: only a prefix of the request is sent; ``drop``: the
    request is not sent; ``garbage``: 1-8 random bytes before an intact request (not a bad
    frame); ``drop_reply``: the reply is read and thrown away (the retransmission must get
    the cached reply, not a second step); ``corrupt_reply``: a bit of the reply is flipped
    (the host's parser must reject it).
    """

    flip: float = 0.0
    truncate: float = 0.0
    drop: float = 0.0
    garbage: float = 0.0
    drop_reply: float = 0.0
    corrupt_reply: float = 0.0
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("flip", "truncate", "drop", "garbage", "drop_reply", "corrupt_reply"):
            p = getattr(self, name)
            if not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
                raise DimensionError(f"Faults.{name} must be a probability in [0, 1]; got {p!r}")
        if self.flip + self.truncate + self.drop > 1.0:
            raise DimensionError("Faults.flip + truncate + drop must be <= 1")
        self.rng = np.random.default_rng(self.seed)

    def request(self, frame: bytes) -> tuple[str, bytes]:
        """(fault name or "", the bytes to send)."""
        r = self.rng.random()
        if r < self.flip:
            buf = bytearray(frame)
            start = int(self.rng.integers(0, len(buf) * 8 - 15))
            for bit in self.rng.choice(16, size=int(self.rng.integers(1, 4)), replace=False):
                pos = start + int(bit)
                buf[pos // 8] ^= 0x80 >> (pos % 8)
            return "flip", bytes(buf)
        if r < self.flip + self.truncate:
            return "truncate", frame[:int(self.rng.integers(1, len(frame)))]
        if r < self.flip + self.truncate + self.drop:
            return "drop", b""
        if self.rng.random() < self.garbage:
            junk = self.rng.integers(0, 256, size=int(self.rng.integers(1, 9)), dtype=np.uint8)
            return "garbage", junk.tobytes() + frame
        return "", frame

    def reply(self) -> str:
        r = self.rng.random()
        if r < self.drop_reply:
            return "drop_reply"
        if r < self.drop_reply + self.corrupt_reply:
            return "corrupt_reply"
        return ""


@dataclass(frozen=True)
class Attempt:
    """One request sent (or dropped) and what came of it: ``outcome`` is ``"ack"``,
    ``"nack"`` (the firmware rejected it; ``status`` says why), ``"timeout"`` or
    ``"lost_reply"`` (an injected reply fault). ``frame`` is the intact request, ``tx`` what
    was sent, ``echo`` the reply's echo of the CRC field it answers: an ACK echoes the CRC of
    the intact frame (a late ACK may answer an earlier, intact, retransmission of it)."""

    seq: int
    fault: str
    outcome: str
    status: int | None
    echo: int | None
    frame: bytes
    tx: bytes
    rx: bytes
    seconds: float


class Link:
    """Request/reply exchanges with the firmware over ``sock`` (see docs/hil.md).

    Parameters
    ----------
    sock:
        A connected, non-blocking socket (``Emulator.sock``).
    layout:
        The payload layout of the design.
    reply_timeout:
        Seconds to wait for a reply before retransmitting.
    stall_timeout:
        Seconds without any valid reply after which the run ends with
        :class:`EmulatorStalledError`.
    faults:
        Injected faults (None: a clean link).
    """

    def __init__(self, sock: socket.socket, layout: Layout, *, reply_timeout: float = 0.05,
                 stall_timeout: float = 10.0, faults: Faults | None = None,
                 emulator: Emulator | None = None) -> None:
        if not (reply_timeout > 0 and stall_timeout > 0):
            raise DimensionError("reply_timeout and stall_timeout must be > 0 seconds; got "
                                 f"{reply_timeout!r}, {stall_timeout!r}")
        self.sock, self.layout = sock, layout
        self.reply_timeout, self.stall_timeout = float(reply_timeout), float(stall_timeout)
        self.faults, self.emulator = faults, emulator
        self.parser = layout.reply_parser()
        self.seq = 0
        self.attempts: list[Attempt] = []
        self.nacks: list[Reply] = []
        #: The firmware's count of rejected frames (since boot), from its latest reply.
        self.firmware_rejected = 0
        self._last_ok = time.monotonic()

    def _send(self, data: bytes) -> None:
        try:
            if data:
                self.sock.sendall(data)
        except OSError as exc:
            raise self._exited(f"sending failed ({exc})") from exc

    def _exited(self, why: str) -> EmulatorExitedError:
        code = None
        if self.emulator is not None and self.emulator.proc is not None:
            try:
                code = self.emulator.proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                code = None
        return EmulatorExitedError(f"the emulator closed the serial link: {why} (exit code "
                                   f"{code})")

    def _await(self, seq: int, crc: int, timeout: float,
               reply_fault: str) -> tuple[str, Reply | None, bytes]:
        end = time.monotonic() + timeout
        got = bytearray()
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return "timeout", None, bytes(got)
            ready, _, _ = select.select([self.sock], [], [], left)
            if not ready:
                continue
            try:
                chunk = self.sock.recv(4096)
            except BlockingIOError:
                continue
            except OSError as exc:
                raise self._exited(f"receiving failed ({exc})") from exc
            if not chunk:
                raise self._exited("end of stream")
            got += chunk
            if reply_fault == "corrupt_reply":  # one bit inside the frame, past its start
                mid = len(chunk) // 2
                chunk = chunk[:mid] + bytes((chunk[mid] ^ 0x10,)) + chunk[mid + 1:]
                reply_fault = "corrupted"
            for frame in self.parser.feed(chunk):
                rep = self.layout.decode_reply(frame)
                if reply_fault == "drop_reply":
                    return "lost_reply", rep, bytes(got)
                if rep.nack:
                    return "nack", rep, bytes(got)
                if rep.seq == seq and rep.echo == crc:
                    return "ack", rep, bytes(got)
                # an ACK of an earlier attempt (late): ignore it

    def _exchange(self, frame_of: Any) -> Reply:
        # Stop-and-wait: the same sequence number is retransmitted until it is acknowledged
        # (a repeated number never steps twice: the firmware resends its cached reply), so
        # the firmware's and the host's sequence numbers cannot drift apart.
        while True:
            frame = frame_of(self.seq)
            fault, data = self.faults.request(frame) if self.faults else ("", frame)
            rfault = self.faults.reply() if self.faults and not fault else ""
            t0 = time.monotonic()
            self._send(data)
            crc = frame[-2] << 8 | frame[-1]
            outcome, rep, rx = self._await(self.seq, crc, self.reply_timeout, rfault)
            self.attempts.append(Attempt(self.seq, fault or rfault, outcome,
                                         None if rep is None else rep.status,
                                         None if rep is None else rep.echo, frame, data, rx,
                                         time.monotonic() - t0))
            if rep is not None:
                self.firmware_rejected = max(self.firmware_rejected, rep.n_rejected)
            if outcome == "ack":
                self._last_ok = time.monotonic()
                return rep
            if rep is not None:
                self._last_ok = time.monotonic()
                if rep.nack:
                    self.nacks.append(rep)
            elif time.monotonic() - self._last_ok > self.stall_timeout:
                if self.emulator is not None and not self.emulator.alive:
                    raise self._exited("the process ended")
                if self.emulator is not None:
                    self.emulator.kill()
                raise EmulatorStalledError(
                    f"no valid reply from the firmware for {self.stall_timeout:g} s "
                    f"(sequence number {self.seq}); the emulator was stopped")

    def init(self, xhat0: Any) -> Reply:
        """Start the firmware's controller at ``xhat0`` (stage 1); resets its step count."""
        self.seq = (self.seq + 1) % 256
        return self._exchange(lambda s: self.layout.init_frame(s, xhat0))

    def step(self, y: Any, lam: Any, r: Any = None) -> Reply:
        """One sample: the firmware's acknowledged reply (retransmitting as needed); ``r``
        the reference of a tracking design (``layout.nr > 0``), sent inside the frame."""
        self.seq = (self.seq + 1) % 256
        return self._exchange(lambda s: self.layout.step_frame(s, y, lam, r))
