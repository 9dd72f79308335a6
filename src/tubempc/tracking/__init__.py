"""Tube MPC for tracking piecewise constant references (Limon et al. 2008, 2010) on the
off-line output-feedback LPV tubes of docs/theory.md (section "Tracking"; docs/tracking.md)."""

from tubempc.tracking.controller import (
    ReferenceLoop,
    TrackingController,
    TrackingStepRecord,
    as_reference_signal,
    simulate_tracking,
)
from tubempc.tracking.design import (
    KIND_TRACKING,
    TrackingDesign,
    TrackingStage,
    TrackingTubeMPC,
    certify_tracking,
)
from tubempc.tracking.steady import SteadyStateMap, admissible_steady_states, steady_state_map
from tubempc.tracking.storage import load_tracking, save_tracking

__all__ = ["TrackingTubeMPC", "TrackingDesign", "TrackingStage", "TrackingController",
           "TrackingStepRecord", "ReferenceLoop", "simulate_tracking", "as_reference_signal",
           "SteadyStateMap", "steady_state_map", "admissible_steady_states", "certify_tracking",
           "save_tracking", "load_tracking", "KIND_TRACKING"]
