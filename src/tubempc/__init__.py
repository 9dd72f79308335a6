"""tubempc: off-line output-feedback tube-based robust MPC for uncertain polytopic LPV systems.

The public names below are loaded lazily so that importing :mod:`tubempc` stays cheap and one
stage of the flow does not pull in the ones after it.
"""

from __future__ import annotations

import importlib
from typing import Any

from tubempc import errors
from tubempc.errors import (
    DimensionError,
    EmptySetError,
    InfeasibleDesignError,
    NotConvergedError,
    SolverError,
    TubeMPCError,
)

__version__ = "0.1.0"

# public name -> module that defines it
_LAZY: dict[str, str] = {
    "Polytope": "tubempc.sets",
    "LPVSystem": "tubempc.systems",
    "OfflineTubeMPC": "tubempc.control",
    "MayneTubeMPC": "tubempc.control",
    "Design": "tubempc.control",
    "simulate": "tubempc.sim",
    "ScheduledTubeMPC": "tubempc.scheduled",
    "ScheduledDesign": "tubempc.scheduled",
    "TrackingTubeMPC": "tubempc.tracking",
    "TrackingDesign": "tubempc.tracking",
}
#: public name -> (module, attribute) where the two differ
_ALIASES: dict[str, tuple[str, str]] = {
    "load_design": ("tubempc.control.storage", "load_any_design"),
}
_SUBMODULES = {"sets", "systems", "synthesis", "tubes", "mpqp", "control", "plants", "sim",
               "codegen", "hil", "cases", "tolerances", "scheduled", "tracking"}

__all__ = ["errors", "TubeMPCError", "DimensionError", "EmptySetError", "InfeasibleDesignError",
           "NotConvergedError", "SolverError", "__version__", *_LAZY, *_ALIASES,
           *sorted(_SUBMODULES)]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    if name in _ALIASES:
        module, attr = _ALIASES[name]
        return getattr(importlib.import_module(module), attr)
    if name in _SUBMODULES:
        return importlib.import_module(f"tubempc.{name}")
    raise AttributeError(f"module 'tubempc' has no attribute {name!r}")
