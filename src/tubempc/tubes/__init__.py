"""Off-line design of the tube sequence and its certificate (docs/theory.md; docs/tubes.md)."""

from tubempc.tubes.bounds import RCIBound, maximal_rci_outer, set_volume
from tubempc.tubes.design import (
    build_tubes,
    check_certificate,
    default_region_shape,
    design_tubes,
    mismatch_coordinates,
)
from tubempc.tubes.feasibility import StartCheck, feasible_start
from tubempc.tubes.noise_scale import noise_scaled
from tubempc.tubes.quality import DesignQuality, design_quality
from tubempc.tubes.sequence import TubeSequence, TubeStage

__all__ = ["design_tubes", "build_tubes", "check_certificate", "TubeSequence", "TubeStage",
           "feasible_start", "StartCheck", "default_region_shape", "mismatch_coordinates",
           "design_baseline_tubes", "search_design",
           "RCIBound", "maximal_rci_outer", "set_volume", "DesignQuality", "design_quality",
           "noise_scaled"]


def __getattr__(name: str):  # the search imports design; load it lazily
    if name in ("search_design", "design_baseline_tubes"):
        from tubempc.tubes import search

        return getattr(search, name)
    raise AttributeError(name)
