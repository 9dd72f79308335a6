"""Case 3: the tube controller on the nonlinear fluidized bed, within its guaranteed bounds."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from tubempc.cases import case_3, designs
from tubempc.errors import DimensionError
from tubempc.plants import FluidizedBedPlant
from tubempc.sim import CallablePlant, simulate
from tubempc.sim.scenarios import Adversarial, VertexSwitching
from tubempc.tolerances import CERTIFICATE_MARGIN, SIM_FLAG_TOL
from tubempc.tubes import feasible_start

TEMPERATURE = np.array([[0.0, 1.0], [0.0, -1.0]])


@pytest.fixture(scope="module")
def case():
    return case_3.build(variants=False)


def _tube_T(design, stage):
    st = design.stages[stage - 1]
    return float(np.max((st.control_tube + st.estimation_tube).support(TEMPERATURE)))


def _check_guarantees(case, result, inlet_K=0.2, noise_K=0.1):
    """Every condition of Theorem 1, the physical limits, and the temperature bound."""
    assert result.stop_reason is None
    assert result.violations() == {k: 0 for k in result.violations()}, result.violations()
    assert result.all_hold
    assert bool(np.all(result.admissible))
    assert np.all(np.abs(result.w[:, 1]) <= inlet_K + 1e-12)
    assert np.all(np.abs(result.v[:, 0]) <= noise_K + 1e-12)
    # the plant never left the design box X, where the residual bound (W) was computed
    lb, ub = case.design.system.X.bounding_box()
    assert np.all(result.x >= lb - SIM_FLAG_TOL) and np.all(result.x <= ub + SIM_FLAG_TOL)
    assert case_3.physical_margin(case, result).min() > 0.0
    # |T_k - 70 C| <= |xbar_k,T| + h(Sb_i + St_i) along T, at every step
    x, xbar = np.asarray(result.x)[:-1], np.asarray(result.xbar)
    for k in range(result.n_steps):
        allowed = abs(xbar[k, 1]) + _tube_T(case.design, int(result.stage[k]))
        assert abs(x[k, 1]) <= allowed + SIM_FLAG_TOL, (k, x[k], xbar[k])


def test_design_is_certified_and_the_start_feasible(case):
    tubes = designs.case_3_tubes(case.design.system)
    margins = [c.margin for c in tubes.certify()]
    assert min(margins) >= CERTIFICATE_MARGIN
    assert feasible_start(tubes, case.design.system, case_3.START, designs.CASE_3["horizon"])
    assert case.design.stages[0].law.evaluate(case_3.START) is not None
    # the guaranteed set-point bound is the T extent of Sb_N + St_N and lies inside X
    bound = case_3.setpoint_bound(case.design)
    assert 0.5 < bound < designs.CASE_3["x_box"][1]


@pytest.mark.parametrize("start, error", [((0.0, -3.0), (0.3, 0.1)), ((0.5, 2.0), (-0.4, -0.2)),
                                          ((-0.5, 0.0), (0.5, 0.2))])
def test_adversarial_loop_on_the_nonlinear_bed(case, start, error):
    plant = case_3.bed_plant(case.design, case.model, 0.2)
    result = case_3.run(case, Adversarial(plant), inlet_K=0.2, noise_K=0.1, steps=40,
                        start=start, initial_error=error)
    _check_guarantees(case, result)
    # the adversary really used the extremes: corners, w and v at their bounds
    assert np.all(np.isin(result.lam, (0.0, 1.0)))
    assert np.allclose(np.abs(result.w[:, 1]), 0.2) and np.allclose(np.abs(result.v), 0.1)


@pytest.mark.parametrize("period", [1, 5])
def test_vertex_switching_loop_on_the_nonlinear_bed(case, period):
    plant = case_3.bed_plant(case.design, case.model, 0.2)
    result = case_3.run(case, VertexSwitching(plant, period=period), inlet_K=0.2, noise_K=0.1,
                        steps=40, seed=period)
    _check_guarantees(case, result)


@pytest.mark.parametrize("factors", [(1.2, 1.2), (0.8, 0.8), (1.2, 0.8)])
def test_constant_corner_with_noise_regulates_to_70C(case, factors):
    scenario = case_3.BedScenario(case.model, *factors, inlet_K=0.2, noise_K=0.1)
    result = case_3.run(case, scenario, inlet_K=0.2, noise_K=0.1, steps=60)
    _check_guarantees(case, result)
    settled = np.abs(result.x[case_3.SETTLE_STEPS:, 1])
    assert settled.max() <= case_3.setpoint_bound(case.design)
    assert settled.max() < 0.5  # observed: ~0.05 K; the bound (3.9 K) is what is guaranteed


def test_the_loop_is_flagged_when_the_feedforward_is_left_out(case):
    """The theorem test can fail: without u_ff the equilibrium offset (up to 1.2 K per sample)
    is outside W, and at k_p, dH x1.2 the loop leaves its tubes."""
    design, m = case.design, case.model

    def step(x, u, lam, w):
        fk, fh = case_3.bed_theta_from_weights(m, lam)
        return FluidizedBedPlant(m_params, fk, fh).step(m.x_s + x, m.u_s + u[0] + w[1], 0.0,
                                                        m.dt_s) - m.x_s

    from tubempc.plants import DEFAULT_FLUIDIZED_BED as m_params
    from tubempc.sets import Polytope

    plant = CallablePlant(step, lambda x, lam, v: np.array([x[1] + v[0]]), 2, 1, 1,
                          X=design.system.X, U=design.system.U,
                          W=Polytope.box([0.0, -0.2], [0.0, 0.2]), V=design.system.V,
                          model=design.system)
    xhat0 = case_3.START
    result = simulate(plant, design.controller(xhat0), xhat0 + case_3.INITIAL_ERROR, xhat0, 60,
                      case_3.BedScenario(m, 1.2, 1.2), rng=np.random.default_rng(0))
    assert not result.all_hold
    assert sum(result.violations().values()) > 0


def test_certified_levels(case):
    m, d = case.model, case.design
    assert case_3.certified(d, m, 0.2, 0.1)
    assert not case_3.certified(d, m, 0.2, designs.CASE_3_NOISE_2PCT_K)
    assert not case_3.certified(d, m, designs.CASE_3_INLET_2PCT_K, 0.1)


def test_a_W_below_the_proven_residual_is_refused(case):
    """W of the design holds the proven residual bound (plus the inlet); a W 5 % smaller in
    every direction does not, and the design step refuses it by name."""
    from tubempc.errors import InfeasibleDesignError
    from tubempc.sets import Polytope

    W = case.design.system.W
    assert case_3.residual_budget_margin(W, case.model, 0.2) >= -1e-9
    lb, ub = W.bounding_box()
    with pytest.raises(InfeasibleDesignError, match="exceeds W") as err:
        case_3.require_residual_budget(Polytope.box(0.95 * lb, 0.95 * ub), case.model, 0.2)
    assert err.value.condition == "W-residual" and err.value.margin < 0


def test_bed_plant_rejects_bad_inlet_bound(case):
    with pytest.raises(DimensionError, match="inlet_K"):
        case_3.bed_plant(case.design, case.model, -1.0)
    with pytest.raises(DimensionError, match="inlet_K"):
        case_3.bed_plant(case.design, case.model, float("nan"))


def test_reproduce_writes_figures_table_and_design(tmp_path):
    written = case_3.reproduce(tmp_path)
    for i in range(10, 14):
        for which in ("measured", "estimated"):
            png = tmp_path / f"fig-4-{i}-{which}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
            assert written[f"fig-4-{i}-{which}"] == png
    assert (tmp_path / "design.json").exists() and written["design"] == tmp_path / "design.json"
    with open(tmp_path / "table-case-3.csv") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        assert reader.fieldnames == ["case", "scenario", "parameter_information",
                                     "max_abs_setpoint_error_K", "min_constraint_margin",
                                     "violations"]
    assert {r["case"] for r in rows} >= {"3.1", "3.2", "3.3", "3.4"}
    summary = json.loads((tmp_path / "summary.json").read_text())
    bound = max(summary["setpoint_error_bound_K"], summary["setpoint_error_bound_inlet_2pct_K"])
    for r in rows:
        certified = "not certified" not in r["scenario"]
        if certified:
            assert int(r["violations"]) == 0, r
            assert float(r["max_abs_setpoint_error_K"]) <= bound, r
        assert float(r["min_constraint_margin"]) > 0.0, r
    # without the oracle (theta estimated): zero violations, error within its own bound
    est = [r for r in rows if r["parameter_information"] == "estimated"]
    assert {r["case"] for r in est} == {"3.1", "3.2", "3.3", "3.4"} and len(est) == 10
    for r in est:
        if "not certified" in r["scenario"]:
            continue
        assert int(r["violations"]) == 0, r
        # 3.3 and 3.4 run the 3.2 design (its transient from 67 C is certified)
        own = summary["setpoint_error_bound_estimated_K"][
            r["case"] if r["case"] in ("3.1", "3.2") else "3.2"]
        assert own < 2.0 and float(r["max_abs_setpoint_error_K"]) <= own, r
    # the +-2 % noise has no estimated design: run anyway, reported outside its certificate
    loud = [r for r in est if r["case"] == "3.3" and "2 %" in r["scenario"]]
    assert loud and "not certified" in loud[0]["scenario"] and int(loud[0]["violations"]) > 0
    # the +-2 % noise cases certified with the heater-power meter (issue 14 item 2): every
    # variant present, certified, 0 violations on the twin, the error within the row's bound
    heat = [r for r in rows if r["parameter_information"] == "heat release measured"]
    assert len(heat) == 5 and {r["case"] for r in heat} == {"3.3 with 3.1", "3.3 with 3.2",
                                                              "3.3 with 3.1+3.2",
                                                              "3.3+3.4 with 3.1",
                                                              "3.3+3.4 with 3.2"}
    for r in heat:
        assert "certified" in r["scenario"] and "not certified" not in r["scenario"], r
        row_bound = float(r["scenario"].split("bound ")[1].split(" K")[0])
        assert int(r["violations"]) == 0 and float(r["max_abs_setpoint_error_K"]) <= row_bound
    assert all(r["parameter_information"] == "measured" for r in rows
               if r not in est and r not in heat)
    # the +-2 % noise run is outside the certified V and is reported, violations and all
    noisy = [r for r in rows if "2 %" in r["scenario"] and r["case"] == "3.3"]
    assert noisy and "not certified" in noisy[0]["scenario"]


def test_inlet_2pct_variant_adversarial_within_its_own_bounds(case):
    """Case 3.4's +-2 % inlet disturbance (1.04 K) has its own certified design."""
    inlet = designs.CASE_3_INLET_2PCT_K
    design = case_3._design(case.model, **designs.CASE_3_INLET_2PCT)
    assert case_3.certified(design, case.model, inlet, 0.1)
    variant = case_3.Case3(design=design, model=case.model)
    plant = case_3.bed_plant(design, case.model, inlet)
    result = case_3.run(variant, Adversarial(plant), inlet_K=inlet, noise_K=0.1, steps=40,
                        design=design)
    _check_guarantees(variant, result, inlet_K=inlet)
    assert np.allclose(np.abs(result.w[:, 1]), inlet)


def test_the_explicit_law_matches_the_online_qp(case):
    """The bed's explicit law against daqp solving the stage QP at sampled points."""
    for i, st in enumerate(case.design.stages, start=1):
        report = st.law.solution.verify(400, rng=np.random.default_rng(i))
        assert report.ok, (i, report)
