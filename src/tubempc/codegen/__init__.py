"""C99 firmware of the on-line controller, its builds and its emulator runs (issue 7).

- :func:`export_c` writes the firmware of a design (header, step, const tables, harness,
  Makefile, README); see docs/codegen.md. Tube designs (``offline-tube``) and scheduled designs
  (``scheduled-tube``, issue 13: the step of :mod:`tubempc.codegen._c_scheduled`) share the
  API, the status codes and the table formats.
- :mod:`tubempc.codegen.build`: ``make`` the targets, sizes from ``*-size``.
- :mod:`tubempc.codegen.host`: the host build through ctypes (equivalence tests).
- :mod:`tubempc.codegen.emulate`: closed loops on QEMU (Cortex-M) and simavr (ATmega328P).
"""

from tubempc.codegen.emit import TARGETS, ExportResult, LoopScenario, export_c
from tubempc.codegen.tables import PRECISIONS, CodegenError, FirmwareTables, firmware_tables

__all__ = ["export_c", "ExportResult", "LoopScenario", "TARGETS", "PRECISIONS", "CodegenError",
           "FirmwareTables", "firmware_tables"]
