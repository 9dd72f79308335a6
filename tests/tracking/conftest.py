"""Tracking designs shared by the tests of tests/tracking: case 1.1 (reference on x1) and a
second system that is not in the repository, whose steady states *do* excite the LPV model
mismatch ((A_j - Abar) xs != 0 for xs != 0)."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.sets import Polytope
from tubempc.systems import LPVSystem
from tubempc.tracking import TrackingTubeMPC

#: Case 1.1: references on x1 over [-30, 3]; x1 <= 3 is X's bound, the admissible steady states
#: end below it (about 0.96), so references near 3 are unreachable.
CASE11_RANGE = (-30.0, 3.0)
CASE11_T = 10.0


def coupled_system() -> LPVSystem:
    """x+ = [[0.8, 0.1 + d], [0, 0.9]] x + [0; 1] u + w, d in [-0.02, 0.02], y = x + v: the
    steady states are xs = (theta, 2 theta), us = 0.2 theta, and the uncertain entry
    multiplies xs2 = 2 theta, so the mismatch at a steady state grows with the set-point."""
    A = [np.array([[0.8, 0.1 + d], [0.0, 0.9]]) for d in (-0.02, 0.02)]
    return LPVSystem(A, np.array([[0.0], [1.0]]), np.eye(2),
                     X=Polytope.box([-10.0, -10.0], [10.0, 10.0]), U=Polytope.box([-2.0], [2.0]),
                     W=Polytope.box([-0.02, -0.02], [0.02, 0.02]),
                     V=Polytope.box([-0.01, -0.01], [0.01, 0.01]))


def coupled_tubes(region_size: float = 0.5):
    from tubempc.synthesis import dlqr
    from tubempc.tubes import design_tubes

    s = coupled_system()
    K = -np.asarray(dlqr(s.A_nominal, s.B_nominal[:, :1], np.eye(2), np.array([[0.1]]))[0])
    return design_tubes(s, np.eye(2), [[0.1]], 3, Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                        observer_gains=[b * s.A_nominal for b in (0.5, 0.7, 0.8)],
                        feedback_gains=K.reshape(1, 2), region_sizes=[region_size] * 3,
                        horizon=5)


@pytest.fixture(scope="session")
def case11_tracking():
    from tubempc.cases import designs

    tubes = designs.case_1_1_tubes()
    return TrackingTubeMPC.design(tubes.system, np.eye(2), [[0.01]],
                                  reference_range=Polytope.box([CASE11_RANGE[0]],
                                                               [CASE11_RANGE[1]]),
                                  offset_weight=[[CASE11_T]], tracked=[[1.0, 0.0]],
                                  tubes=tubes, horizon=10)


@pytest.fixture(scope="session")
def coupled_tracking():
    return TrackingTubeMPC.design(coupled_system(), np.eye(2), [[0.1]],
                                  reference_range=Polytope.box([-12.0], [12.0]),
                                  offset_weight=[[5.0]], tracked=[[1.0, 0.0]],
                                  tubes=coupled_tubes(), horizon=5)
