"""What the HIL tests share: the skip when a target's emulator or compiler is missing."""

from __future__ import annotations

import pytest

from tubempc.hil import missing_tools


def needs_hil(target: str) -> None:
    """Skip, naming `make toolchains`, when the HIL toolchain of ``target`` is missing
    (:func:`tubempc.hil.missing_tools`: compiler, emulator, bridge)."""
    missing = missing_tools(target)
    if missing:
        pytest.skip(f"{'AVR ' if target == 'avr' else ''}HIL toolchain missing "
                    f"({', '.join(missing)}): run `make toolchains`")
