"""The bed without the oracle: the offset-free stationary stage, certified and run on the twin."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants import bed_design_model
from tubempc.plants.bed_offset_free import design_offset_free_estimator, stationary_offset_free
from tubempc.plants.bed_offset_free_loop import simulate_offset_free, transient_offset_free
from tubempc.systems.parameters import ParameterBox
from tubempc.tolerances import CERTIFICATE_MARGIN

#: Case 3.2: dH x 0.8 .. 1.2 with k_p nominal (a box of zero width in k_p: 1e-9).
BOX_32 = ParameterBox([1.0, 0.8], [1.0 + 1e-9, 1.2])
REGION_32 = (1.0, 2.5)


@pytest.fixture(scope="module")
def case_32():
    model = bed_design_model(box=BOX_32)
    return model, stationary_offset_free(model, x_region=REGION_32)


def test_stationary_stage_of_case_3_2_is_certified(case_32):
    model, st = case_32
    assert st.ok, st.margins
    assert min(st.margins.values()) >= CERTIFICATE_MARGIN
    # the target: the guaranteed set-point bound under 2 K at +-0.1 K noise
    assert 0.5 < st.setpoint_bound < 2.0
    # dH alone leaves [M]_eq unchanged: E is Bbar's direction and the target moves no state
    Bb = model.B.mean(axis=0)[:, 0]
    assert abs(st.E @ Bb) / (np.linalg.norm(st.E) * np.linalg.norm(Bb)) > 0.999
    assert np.allclose(st.a, 0.0, atol=1e-3)


def test_more_noise_is_refused_not_hidden(case_32):
    """At the report's +-2 % noise (1.4 K) the stationary tubes leave the region the error
    bound g was proven on: a margin goes negative and ``ok`` is False."""
    model, _ = case_32
    loud = stationary_offset_free(model, x_region=REGION_32, noise_K=1.4)
    assert not loud.ok and min(loud.margins.values()) < 0.0


def test_offset_free_loop_on_the_nonlinear_twin_stays_in_its_tubes(case_32):
    """Theorem for the stationary stage, on the twin (not the model): constant dH at random
    factors, inlet and noise at their vertices, 60 samples each; and dH drifting at 4e-4 per
    sample (|d+ - d| <= 0.0087 K, inside the certified drift 0.01 K)."""
    model, st = case_32
    rng = np.random.default_rng(14)
    for f_H in (0.8, 0.93, 1.0, 1.11, 1.2):
        run = simulate_offset_free(model, st, (1.0, f_H), 60, rng)
        assert run.violations == 0 and np.abs(run.x[:, 1]).max() <= st.setpoint_bound
    ramp = np.column_stack([np.ones(61), 0.81 + 4e-4 * np.arange(61)])
    run = simulate_offset_free(model, st, ramp, 60, rng)
    assert run.violations == 0 and np.abs(np.diff(run.d)).max() <= 0.01
    # the same loop with noise 15 times V must be caught leaving its tubes
    assert simulate_offset_free(model, st, (1.0, 1.0), 60, rng, noise_K=1.5).violations > 0


def test_estimator_from_no_knowledge_is_certified_and_its_tubes_stay_large():
    """The transient estimator with the input-disturbance model on the full +-20 % box: its
    certificate holds, and its stationary d error stays at the size of the prior (the finding
    of docs/theory.md, "Bed without the oracle": g over the whole design box is too large)."""
    model = bed_design_model()
    est = design_offset_free_estimator(model, poles=(0.7, 0.75, 0.8))
    assert min(m for _, _, m in est.certificate) >= CERTIFICATE_MARGIN
    lo, hi = est.d_range
    assert est.stationary_d > 0.8 * 0.5 * (hi - lo)
    with pytest.raises(DimensionError, match="poles"):
        design_offset_free_estimator(model, poles=(0.5, 1.2, 0.3))
    with pytest.raises(DimensionError, match="stages"):
        design_offset_free_estimator(model, stages=1)


def test_transient_from_the_report_start_is_certified_and_run_on_the_twin(case_32):
    """Case 3.2 from the report's start (estimate 67 C, dH unknown: dhat0 the centre of the d
    range, true state + (0.3, 0.1)): the reachable error sets enter the stationary tubes (hand-
    over certified by LP), the bound on |T - 70 C| from 30 min on is under 2 K, and loops on
    the nonlinear twin hold every set at every sample (dH 0.8, 1.0, 1.2; inlet, noise at
    their vertices)."""
    model, st = case_32
    tc = transient_offset_free(model, st, (0.0, -3.0), (0.3, 0.2),
                               [(1.5, 4.0, 16.0), (2.0, 6.0, 22.0), (3.0, 8.0, 28.0)])
    assert 0 < tc.steps < 90 and min(tc.handover_margins) >= CERTIFICATE_MARGIN
    after_30 = max(tc.T_bound(k, st.setpoint_bound) for k in range(30, 91))
    assert after_30 < 2.0
    rng = np.random.default_rng(33)
    for f_H in (0.8, 1.0, 1.2):
        run = simulate_offset_free(model, st, (1.0, f_H), 90, rng, transient=tc,
                                   initial_error=(0.3, 0.1))
        assert run.violations == 0
        assert np.abs(run.x[30:, 1]).max() <= after_30
    # a start the level list cannot hold is refused, not run
    with pytest.raises(InfeasibleDesignError, match="level"):
        transient_offset_free(model, st, (0.0, -3.0), (0.3, 0.2), [(1.5, 4.0, 16.0)])
