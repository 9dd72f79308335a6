"""The +-2 % noise cases of the bed without the oracle: the present instrumentation refused
(with the bisection's bracket and the failing condition), the changes that do not help
(faster sampling, an [M] analyser), and the heater-power variant certified and run on the twin."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants import FluidizedBedPlant, bed_design_model
from tubempc.plants.bed_instrumentation import (
    heat_release_constants,
    heat_release_design,
    heat_release_transient,
    noise_threshold,
)
from tubempc.plants.bed_instrumentation_loop import (
    engineered_variant_rows,
    engineered_variants,
    heat_release_campaign,
    simulate_heat_release,
    variant_campaign,
)
from tubempc.plants.bed_offset_free import stationary_offset_free
from tubempc.systems.parameters import ParameterBox
from tubempc.tolerances import CERTIFICATE_MARGIN

BOXES = {"3.1": ParameterBox([0.8, 1.0], [1.2, 1.0 + 1e-9]),
         "3.2": ParameterBox([1.0, 0.8], [1.0 + 1e-9, 1.2])}
NOISE_2PCT = 1.4  # +-2 % of 70 C


@pytest.fixture(scope="module")
def variants():
    return engineered_variants(["3.1", "3.2", "3.1-inlet"])


@pytest.mark.parametrize("name", ["3.1", "3.2", "3.1-inlet"])
def test_heat_release_variant_certified_at_2pct_noise(variants, name):
    m, d, tc = variants[name]
    assert d.noise_K == NOISE_2PCT and d.ok, d.margins
    assert min(d.margins.values()) >= CERTIFICATE_MARGIN
    # under 2 K at the +-2 % noise; with the +-2 % inlet (1.04 K) as well, under 2.5 K
    assert d.setpoint_bound < (2.5 if d.inlet_K > 1.0 else 2.0)
    # E2 by hand: the e interval's image under e+ = (a - l) e + r + b w - c v_Q - l v_T
    alpha = d.a - d.gain_T
    spread = d.b * d.inlet_K + d.c * d.power_noise_W + d.gain_T * d.noise_K
    img = (alpha * d.e_set[0] + d.r_range[0] - spread, alpha * d.e_set[1] + d.r_range[1] + spread)
    assert min(img[0] - d.e_set[0], d.e_set[1] - img[1]) == pytest.approx(d.margins["E2"],
                                                                          rel=1e-6, abs=1e-9)
    # the transient from 67 C hands over into the stationary intervals before 30 min
    assert 0 < tc.steps < 30 and min(tc.margins.values()) >= CERTIFICATE_MARGIN
    assert min(tc.handover_margins) >= CERTIFICATE_MARGIN
    assert tc.T_bound(30, d.setpoint_bound) == d.setpoint_bound


def test_proven_residual_holds_at_sampled_points(variants):
    """r = T+ - a x_T - b u - c q on the twin at random points of the region lies in the
    proven range (the proof is of the exact map; samples are a check that can fail)."""
    m, d, _ = variants["3.2"]
    a, b, c, Qs = heat_release_constants(m)
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(200):
        xM = rng.uniform(*d.M_range)
        xT, uw = rng.uniform(-d.T_half, d.T_half), rng.uniform(-d.u_half, d.u_half)
        fh = rng.uniform(0.8, 1.2)
        plant = FluidizedBedPlant(dH_factor=fh)
        x1 = plant.step(m.x_s + [xM, xT], m.u_s + uw, 0.0, m.dt_s) - m.x_s
        q = float(plant.heat_release(m.x_s[1] + xT, m.x_s[0] + xM)) - Qs
        r = x1[1] - a * xT - b * uw - c * q
        assert d.r_range[0] <= r <= d.r_range[1]
        assert d.q_range[0] <= q <= d.q_range[1]
        worst = max(worst, abs(r))
    assert worst > 0.3 * max(-d.r_range[0], d.r_range[1])  # the bound is not vacuous


@pytest.mark.parametrize("name", ["3.1", "3.2", "3.1-inlet"])
def test_twin_runs_hold_every_set(variants, name):
    m, d, tc = variants[name]
    col = 0 if name.startswith("3.1") else 1
    rng = np.random.default_rng(11)
    t = np.arange(91)
    paths = [np.full(91, 0.8), np.full(91, 1.2), 1.0 + 0.2 * np.sin(2 * np.pi * t / 17),
             np.where((t // 7) % 2 == 0, 0.8, 1.2)]
    for path in paths:
        f = np.ones((91, 2))
        f[:, col] = path
        run = simulate_heat_release(m, d, f, 90, rng, transient=tc)
        assert run.violations == 0
        assert np.max(np.abs(run.x[30:, 1])) <= d.setpoint_bound
        assert np.all(np.abs(run.v_T) == NOISE_2PCT)  # the noise is at its +-2 % vertices
    camp = heat_release_campaign(m, d, tc, 200, 90, rng)
    assert int(camp.violations.sum()) == 0
    assert camp.max_error_after.max() <= d.setpoint_bound and camp.min_margin.min() > 0.0


def test_campaign_replays_through_the_scalar_loop(variants):
    """The batched campaign (twin's batched RK4, vectorised law) and the scalar loop (the
    twin's public step) give the same trajectories and flags for the same draws."""
    m, d, tc = variants["3.1"]
    camp = heat_release_campaign(m, d, tc, 8, 60, np.random.default_rng(9), record=True)
    vT0, vT, vQ, w = camp.replay
    for i in range(8):
        run = simulate_heat_release(m, d, camp.factors[i], 60, np.random.default_rng(0),
                                    transient=tc, replay=(vT0[i], vT[i], vQ[i], w[i]))
        assert np.allclose(run.x, camp.x[i], atol=1e-9, rtol=0.0)
        assert run.violations == camp.violations[i]


def test_a_tampered_certificate_is_flagged(variants):
    """Control: the same loop checked against an e interval a third as wide fails."""
    m, d, tc = variants["3.2"]
    small = dataclasses.replace(d, e_set=(d.e_set[0] / 3.0, d.e_set[1] / 3.0))
    run = simulate_heat_release(m, small, np.array([1.0, 1.2]), 90, np.random.default_rng(2),
                                transient=None, start=(0.0, 0.0))
    assert run.violations > 0


def test_variant_campaign_in_chunks(variants):
    res = variant_campaign(runs=900, chunk=400, variants={"3.1-inlet": variants["3.1-inlet"]})
    r = res["3.1-inlet"]
    assert r["runs"] == 900 and r["violations"] == 0
    assert 0.0 < r["max_error_after_K"] <= r["bound_after_K"] < 2.5
    with pytest.raises(DimensionError):
        variant_campaign(runs=0, variants=variants)


def test_engineered_rows(variants):
    rows = engineered_variant_rows(runs=40, variants={"3.2": variants["3.2"]})
    (row,) = rows
    assert row.violations == 0 and row.certified
    assert row.parameter_information == "heat release measured"
    assert "1.4 K" in row.scenario and "bound 1.56 K" in row.scenario


def test_present_instrumentation_refused_at_2pct_noise():
    """Control that fails: the thermocouple-only offset-free design at 1.4 K, on the grid
    point that comes nearest, leaves the proven region (X-region, by more than 2 K); a faster
    sampling period (30 s, same continuous poles) and an [M] analyser (+-0.1 mol/m3) do not
    change that (the worst case of the noise is not averaged away)."""
    m = bed_design_model(box=BOXES["3.2"])
    st = stationary_offset_free(m, poles=(0.85, 0.88, 0.9), x_region=(1.5, 4.0), u_region=16.0,
                                noise_K=NOISE_2PCT)
    worst = min(st.margins, key=st.margins.get)
    assert not st.ok and worst == "X-region" and st.margins[worst] < -2.0
    an = stationary_offset_free(m, poles=(0.85, 0.88, 0.9), x_region=(1.5, 4.0), u_region=16.0,
                                noise_K=NOISE_2PCT, monomer_noise=0.1)
    assert an.margins["X-region"] < -2.0 and an.L.shape == (3, 2)
    m30 = bed_design_model(dt=30.0, box=BOXES["3.2"])
    fast = stationary_offset_free(m30, poles=tuple(p ** 0.5 for p in (0.85, 0.88, 0.9)),
                                  x_region=(1.5, 4.0), u_region=16.0, noise_K=NOISE_2PCT)
    assert fast.margins["X-region"] < -1.5
    with pytest.raises(DimensionError):
        stationary_offset_free(m, noise_K=0.1, monomer_noise=0.0)


def test_noise_threshold_bracket():
    """3.2 on one grid point: a bracket 0.05 K wide, certified below, refused above with the
    named condition; a bracket that is not one is refused."""
    m = bed_design_model(box=BOXES["3.2"])
    grid = dict(regions=((1.5, 4.0, 16.0),), poles=((0.8, 0.85, 0.9),))
    thr = noise_threshold(m, 0.3, 0.8, tol_K=0.05, **grid)
    assert 0.3 <= thr.certified_K < thr.refused_K <= 0.8
    assert thr.refused_K - thr.certified_K <= 0.05
    assert thr.refused_margin < 0.0 and thr.refused_condition in thr.certified_margins
    at_ok = stationary_offset_free(m, poles=(0.8, 0.85, 0.9), x_region=(1.5, 4.0),
                                   u_region=16.0, noise_K=thr.certified_K)
    at_bad = stationary_offset_free(m, poles=(0.8, 0.85, 0.9), x_region=(1.5, 4.0),
                                    u_region=16.0, noise_K=thr.refused_K)
    assert at_ok.ok and not at_bad.ok
    assert at_bad.margins[thr.refused_condition] == pytest.approx(thr.refused_margin)
    with pytest.raises(InfeasibleDesignError):
        noise_threshold(m, 1.0, NOISE_2PCT, **grid)
    with pytest.raises(DimensionError):
        noise_threshold(m, 0.7, 0.5)


def test_another_bed_both_factors_30s():
    """A system not in the repo: the bed sampled every 30 s with k_p and dH both unknown
    within +-10 %; certified at the +-2 % noise and run on the twin."""
    m = bed_design_model(dt=30.0, box=ParameterBox([0.9, 0.9], [1.1, 1.1]))
    d = heat_release_design(m, kappa=0.7, gain_T=0.01)
    assert d.ok, d.margins
    assert heat_release_constants(m)[0] == pytest.approx(
        heat_release_constants(bed_design_model())[0] ** 0.5)
    tc = heat_release_transient(m, d, -3.0, levels=((3.0, 16.0), (4.0, 20.0), (5.0, 30.0)),
                                max_steps=120)
    camp = heat_release_campaign(m, d, tc, 60, 120, np.random.default_rng(4), settle=60)
    assert int(camp.violations.sum()) == 0


def test_bad_input_is_refused():
    m = bed_design_model(box=BOXES["3.2"])
    a = heat_release_constants(m)[0]
    for kw in (dict(noise_K=0.0), dict(power_noise_W=-1.0), dict(M_range=(0.5, 1.0)),
               dict(gain_T=a + 0.1), dict(kappa=1.0), dict(inlet_K=-0.1)):
        with pytest.raises(DimensionError):
            heat_release_design(m, **kw)


def test_bad_loop_input_is_refused(variants):
    m, d, tc = variants["3.2"]
    with pytest.raises(DimensionError, match="levels"):
        heat_release_transient(m, d, -3.0, levels=(1.0, 2.0, 3.0))
    with pytest.raises(DimensionError, match="factors"):
        simulate_heat_release(m, d, np.ones((5, 2)), 90, np.random.default_rng(0))
    with pytest.raises(DimensionError, match="runs"):
        heat_release_campaign(m, d, tc, 0, 90, np.random.default_rng(0))
