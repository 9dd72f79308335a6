"""Scheduled tubes: a second design family that uses the measured lambda on-line
(docs/theory.md, "Scheduled tubes", the extension to designs scheduled on the measured
lambda)."""

from tubempc.scheduled.common_input import input_spread, with_common_input
from tubempc.scheduled.controller import ScheduledController
from tubempc.scheduled.design import (
    KIND_SCHEDULED,
    ScheduledDesign,
    ScheduledStage,
    ScheduledTubeMPC,
)

__all__ = ["ScheduledTubeMPC", "ScheduledDesign", "ScheduledStage", "ScheduledController",
           "KIND_SCHEDULED", "with_common_input", "input_spread"]
