"""The stage bookkeeping shared by the tube and the tracking stage problems
(tubempc.control.design.stage_indices, parameter_box, shrunk, CertifiedStages)."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.control.design import CertifiedStages, parameter_box, shrunk, stage_indices
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.sets import Polytope
from tubempc.sets.certificates import InclusionCertificate
from tubempc.tolerances import CONSTRAINT_SHRINK


@pytest.mark.parametrize("n_stages, horizon, stage, expected", [
    (4, 3, 1, [0, 1, 2]), (4, 3, 2, [1, 2, 3]), (4, 5, 3, [2, 3, 3, 3, 3]), (1, 2, 1, [0, 0]),
])
def test_stage_sets_are_indexed_by_absolute_time(n_stages, horizon, stage, expected):
    assert stage_indices(n_stages, horizon, stage) == expected


def test_bad_stage_or_short_horizon_is_named():
    with pytest.raises(DimensionError, match=r"stage must be in 1..4, got 0"):
        stage_indices(4, 3, 0)
    with pytest.raises(DimensionError, match=r"stage must be in 1..4, got 5"):
        stage_indices(4, 3, 5)
    with pytest.raises(InfeasibleDesignError, match="use horizon >= 3") as info:
        stage_indices(4, 2, 1)                   # 1 + 2 < 4: Xf_N is not stage 1's terminal set
    assert info.value.condition == "F1"


def test_parameter_box_and_shrunk_on_a_skewed_three_state_set():
    # not in the repository: a skewed simplex-like region and a box tube in 3-D
    region = Polytope(np.array([[1.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0],
                                [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]),
                      np.array([2.0, 1.0, 1.0, 0.5, 0.5]))
    tube = Polytope.box([-0.1, -0.2, -0.3], [0.1, 0.2, 0.3])
    box = parameter_box(region, tube)
    # Xbar + Sb: x1 in [-1.1, 3.1], x2 in [-1.2, 3.2], x3 in [-0.8, 0.8]
    assert np.allclose(box.b, [3.1, 3.2, 0.8, 1.1, 1.2, 0.8])
    inner = shrunk(region)
    A, b = region.normalised
    assert np.allclose(inner.b, b - CONSTRAINT_SHRINK) and np.allclose(inner.A, A)


def test_certified_stages_summary():
    class Fake(CertifiedStages):
        def __init__(self, stages, certificate):
            self.stages, self.certificate = stages, certificate

    cert = tuple(InclusionCertificate(name=f"c{i}", margin=m, stage=1, vertex=None)
                 for i, m in enumerate((0.3, -0.2, 0.1)))
    assert Fake((1, 2, 3), cert).n_stages == 3
    assert Fake((1, 2, 3), cert).min_margin == -0.2
    assert Fake((), ()).min_margin == float("inf")
