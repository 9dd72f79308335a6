"""Hardware-in-the-loop: the plant digital twin in Python against the generated controller
firmware in an emulated microcontroller, over a framed serial protocol (issue 8).

- :mod:`tubempc.hil.protocol`: frames, CRC-16/CCITT-FALSE, the incremental parser.
- :mod:`tubempc.hil.link`: the firmware image, the emulator process, the serial link.
- :mod:`tubempc.hil.runner`: :func:`run_hil`, the closed loop of a case-3 scenario.
- :mod:`tubempc.hil.scheduled`: :func:`run_hil_scheduled`, a scheduled design against its own
  LPV plant, the family's theorem checked at every sample.
- :mod:`tubempc.hil.tracking`: :func:`run_hil_tracking`, a tracking design against its own LPV
  plant under reference jumps (the reference inside the CRC-covered STEP frame).
See docs/hil.md.
"""

from tubempc.hil.link import (
    EmulatorExitedError,
    EmulatorStalledError,
    Faults,
    HILError,
    build_firmware,
    missing_tools,
)
from tubempc.hil.protocol import FrameParser, Layout, crc16_ccitt_false, encode_frame

__all__ = ["run_hil", "HILResult", "run_hil_scheduled", "ScheduledHILResult",
           "run_hil_tracking", "TrackingHILResult", "HILError",
           "EmulatorStalledError", "EmulatorExitedError", "Faults", "build_firmware",
           "missing_tools", "FrameParser", "Layout", "crc16_ccitt_false", "encode_frame"]


def __getattr__(name: str):  # the runner imports the case studies: load it on first use
    if name in ("run_hil", "HILResult"):
        from tubempc.hil import runner

        return getattr(runner, name)
    if name in ("run_hil_scheduled", "ScheduledHILResult"):
        from tubempc.hil import scheduled

        return getattr(scheduled, name)
    if name in ("run_hil_tracking", "TrackingHILResult"):
        from tubempc.hil import tracking

        return getattr(tracking, name)
    raise AttributeError(name)
