"""The bed without the oracle: the offset-free stationary stage, certified and run on the twin."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.errors import DimensionError
from tubempc.plants import FluidizedBedPlant, bed_design_model
from tubempc.plants.bed_offset_free import (
    design_offset_free_estimator,
    equilibrium_defect,
    stationary_offset_free,
)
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


def _run(model, st, f_H, steps, rng, ramp=0.0, noise=0.1, inlet=0.2):
    """Offset-free loop on the nonlinear twin from inside the stationary tubes; returns
    (every claim held at every step, largest |T - 70 C| seen)."""
    E, d_of = equilibrium_defect(model)
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    Aa = np.block([[Ab, E[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    Ba = np.vstack([Bb, [[0.0]]])
    # start: estimation error and control error at random points of half their tubes
    zt = 0.5 * st.St.vertices[rng.integers(len(st.St.vertices))]
    xi = 0.5 * st.Sb.vertices[rng.integers(len(st.Sb.vertices))]
    d = float(d_of(1.0, f_H).mid)
    dhat = d - zt[2]
    x = xi + st.a * dhat + zt[:2]
    zhat = np.r_[x - zt[:2], dhat]
    worst_T, held = 0.0, True
    for _ in range(steps):
        z = np.r_[x, d]
        held &= bool((z - zhat) in st.St)  # estimation error in St_N
        held &= bool((zhat[:2] - st.a * zhat[2]) in st.Sb)  # control error in Sb_N
        held &= bool(abs(x[1]) <= st.setpoint_bound)
        worst_T = max(worst_T, abs(x[1]))
        v = noise * rng.choice([-1.0, 1.0])
        w = inlet * rng.choice([-1.0, 1.0])
        nu = x[1] + v - zhat[1]
        u = st.b * zhat[2] + float((st.K @ (zhat[:2] - st.a * zhat[2]))[0])
        plant = FluidizedBedPlant(k_p_factor=1.0, dH_factor=f_H)
        x = plant.step(model.x_s + x, model.u_s + u, w, model.dt_s) - model.x_s
        zhat = Aa @ zhat + Ba[:, 0] * u + st.L[:, 0] * nu
        f_H = float(np.clip(f_H + ramp, 0.8, 1.2))
        d = float(d_of(1.0, f_H).mid)
    return held, worst_T


def test_offset_free_loop_on_the_nonlinear_twin_stays_in_its_tubes(case_32):
    """Theorem for the stationary stage, on the twin (not the model): constant dH at random
    factors, inlet and noise at their vertices, 60 samples each; and dH drifting at 4e-4 per
    sample (|d+ - d| <= 0.0087 K, inside the certified drift 0.01 K)."""
    model, st = case_32
    rng = np.random.default_rng(14)
    for f_H in (0.8, 0.93, 1.0, 1.11, 1.2):
        held, worst = _run(model, st, f_H, 60, rng)
        assert held and worst <= st.setpoint_bound
    assert _run(model, st, 0.81, 60, rng, ramp=4e-4)[0]
    # the same loop with noise 15 times V must be caught leaving its tubes
    assert not _run(model, st, 1.0, 60, rng, noise=1.5)[0]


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
