"""Case 1.2 (CSTR): the report's setting fails with a named condition; the certified variant
holds every condition of the theorem on the exact ZOH plant at the true (alpha, beta)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tubempc.cases import case_1_2, designs
from tubempc.errors import DimensionError
from tubempc.plants import cstr_euler, cstr_euler_error_bound, cstr_lpv_system, cstr_zoh
from tubempc.plants import cstr_parameter_box as plant_box
from tubempc.sets import Polytope
from tubempc.sim import CallablePlant, simulate
from tubempc.sim.scenarios import Adversarial, VertexSwitching
from tubempc.tolerances import CERTIFICATE_MARGIN
from tubempc.tubes import feasible_start

P = designs.CASE_1_2_ZOH


@pytest.fixture(scope="module")
def case():
    return case_1_2.build()


def test_variant_is_certified_from_the_reports_start(case):
    system = case.design.system
    tubes = designs.case_1_2_zoh_tubes(system)
    assert min(c.margin for c in tubes.certify()) >= CERTIFICATE_MARGIN
    assert feasible_start(tubes, system, P["start"], P["horizon"])
    assert case.design.stages[0].law.evaluate(np.array(P["start"])) is not None


def test_W_holds_the_reports_W_plus_the_proven_model_error(case):
    u_lb, u_ub = cstr_lpv_system().U.bounding_box()
    err = cstr_euler_error_bound(P["x_lb"], P["x_ub"], u_lb, u_ub, box=case.box, design="zoh",
                                 grid_points=P["error_grid_points"])
    needed = Polytope.box(err.lb - P["noise"], err.ub + P["noise"])
    assert needed <= case.design.system.W
    # the model error is several times the report's W in temperature: not negligible
    assert err.ub[1] > 4 * P["noise"]
    # and X is the region the error bound was computed over (the theorem keeps x in it)
    lb, ub = case.design.system.X.bounding_box()
    assert np.allclose(lb, P["x_lb"]) and np.allclose(ub, P["x_ub"])


def test_plant_is_the_exact_zoh_model_not_euler(case):
    plant = case_1_2.cstr_plant(case.design, case.box, 0.01)
    lam = np.asarray(case.box.weights([3.2, 2.8]))
    x, u = np.array([-0.2, -0.5]), np.array([0.3])
    Ad, Bd = cstr_zoh(3.2, 2.8)
    assert np.allclose(plant.step(x, u, lam, np.zeros(2)), Ad @ x + Bd @ u)
    Ae, Be = cstr_euler(3.2, 2.8)
    assert not np.allclose(Ad @ x + Bd @ u, Ae @ x + Be @ u, atol=1e-3)
    with pytest.raises(DimensionError, match="noise"):
        case_1_2.cstr_plant(case.design, case.box, 0.0)


def _check(result):
    assert result.stop_reason is None
    assert result.all_hold, result.violations()
    assert bool(np.all(result.admissible))
    lb, ub = np.array(P["x_lb"]), np.array(P["x_ub"])
    assert np.all(result.x >= lb - 1e-6) and np.all(result.x <= ub + 1e-6)


def test_adversarial_loop_on_the_exact_plant(case):
    plant = case_1_2.cstr_plant(case.design, case.box, P["noise"])
    _check(case_1_2.run(case, Adversarial(plant), steps=25))


@pytest.mark.parametrize("period", [1, 3])
def test_vertex_switching_loop_on_the_exact_plant(case, period):
    plant = case_1_2.cstr_plant(case.design, case.box, P["noise"])
    _check(case_1_2.run(case, VertexSwitching(plant, period=period), steps=25,
                        initial_error=np.array([-0.01, 0.01])))


@pytest.mark.parametrize("seed", [0, 1])
def test_random_parameters_loop_reaches_the_target(case, seed):
    result = case_1_2.run(case, case_1_2.CSTRScenario(case.box, P["noise"]), steps=30,
                          seed=seed)
    _check(result)
    # the nominal state reaches the terminal set, x ends in Xf + Sb_N + St_N
    last = case.design.stages[-1]
    target = case.design.terminal_set + last.control_tube + last.estimation_tube
    assert target.contains(result.x[-1])


def test_a_plant_outside_the_box_is_flagged(case):
    """The theorem test can fail: the exact plant at alpha = beta = 5 (the report's box
    corner, outside the variant's) leaves the tubes."""
    def step(x, u, lam, w):
        Ad, Bd = cstr_zoh(5.0, 5.0)
        return Ad @ x + Bd @ u + w

    system = case.design.system
    n = Polytope.box([-0.01, -0.01], [0.01, 0.01])
    plant = CallablePlant(step, lambda x, lam, v: x + v, 2, 1, 2, X=system.X, U=system.U, W=n,
                          V=n, model=system)
    xhat0 = np.array(P["start"])
    result = simulate(plant, case.design.controller(xhat0), xhat0 + case_1_2.INITIAL_ERROR,
                      xhat0, 25, Adversarial(plant), rng=np.random.default_rng(0))
    assert not result.all_hold


def test_the_reports_setting_fails_with_its_condition():
    failures = case_1_2.report_setting_failures()
    assert len(failures) == 2
    for f in failures:
        assert f["certified"] is False
        assert f["condition"] == "T1" and f["margin"] < 0


def test_reproduce_writes_the_figure_design_and_summary(tmp_path):
    written = case_1_2.reproduce(tmp_path)
    png = tmp_path / "fig-4-7.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert written["design"] == tmp_path / "design.json" and written["design"].exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["closed_loop"]["all_hold"] is True
    assert [f["certified"] for f in summary["report_setting"]] == [False, False]
    assert plant_box(*P["alpha_beta"]).lower.tolist() == [2.7, 2.7]
    # The scheduled family (tubempc.scheduled) on the report's Euler reading.
    ranges = {(r["design_model"], r["method"]): r for r in summary["certified_ranges"]}
    sched = ranges[("euler", "scheduled")]
    assert sched["alpha"] == [1.0, 5.0] and sched["beta"] == [1.0, 5.0]  # the report's box
    assert sched["start_feasible"] and sched["min_margin"] >= 1e-6
    assert ranges[("zoh", "offline-tube")]["alpha"] == [2.7, 3.3]
    assert summary["scheduled"]["closed_loop"]["all_hold"] is True
    assert summary["scheduled"]["report_box"]["certified"] is True
    assert summary["scheduled"]["report_box"]["start_feasible"] is True
    uniform = ranges[("euler", "scheduled (one gain g11 = 0.05)")]
    assert uniform["start_feasible"] and uniform["alpha"][0] <= 1.02
    png = tmp_path / "fig-4-7-scheduled.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    # The scheduled family in the exact-ZOH reading: at least the issue's [2.3, 3.7], and the
    # reading's limits by computation ([1, 5]: no robust control invariant set at all).
    zoh = ranges[("zoh", "scheduled")]
    assert zoh["alpha"][0] <= 2.3 and zoh["alpha"][1] >= 3.7 and zoh["start_feasible"]
    assert zoh["min_margin"] >= CERTIFICATE_MARGIN and zoh["start_margin"] > 0
    limits = {tuple(item["alpha"]): item for item in summary["scheduled_zoh"]["limits"]}
    assert limits[(1.0, 5.0)]["maximal_rci_empty"] is True
    lo_in, lo_out = case_1_2.ZOH_RCI_PROBES[2], case_1_2.ZOH_RCI_PROBES[1]
    assert limits[(lo_in, 6.0 - lo_in)]["start_in_maximal_rci"] is True
    assert limits[(lo_out, 6.0 - lo_out)]["start_in_maximal_rci"] is False
    assert lo_in <= zoh["alpha"][0]  # no design beats the bound
    assert summary["scheduled_zoh"]["closed_loop"]["all_hold"] is True
    png = tmp_path / "fig-4-7-scheduled-zoh.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_scheduled_zoh_W_covers_the_exact_plant_against_the_design_model():
    """Sampled (theta, x, u) in the box, X and U: the exact ZOH step minus the design model's
    (sum_j lam_j Ad_j x + Bbar u) lies in W minus the report's noise (a test that fails if the
    common-B term or the interpolation bound were left out)."""
    p = designs.CASE_1_2_SCHEDULED_ZOH
    (lo, hi), _ = p["alpha_beta"]
    system = designs.case_1_2_scheduled_zoh_system(lo, hi)
    box = plant_box((lo, hi), (lo, hi))
    rng = np.random.default_rng(5)
    A = np.asarray(system.A)
    B = np.asarray(system.B[0])
    e = p["noise"]
    W_lb, W_ub = system.W.bounding_box()
    xl, xu = np.asarray(p["x_lb"]), np.asarray(p["x_ub"])
    worst = np.zeros(2)
    for _ in range(3000):
        theta = rng.uniform(lo, hi, 2)
        lam = np.asarray(box.weights(theta))
        x = np.where(rng.random(2) < 0.5, xl, xu) if rng.random() < 0.5 else \
            rng.uniform(xl, xu)
        u = rng.choice([-0.5, 0.5], 1) if rng.random() < 0.5 else rng.uniform(-0.5, 0.5, 1)
        Ad, Bd = cstr_zoh(*theta)
        d = Ad @ x + Bd @ u - (np.tensordot(lam, A, axes=1) @ x + B @ u)
        assert np.all(d >= W_lb + e - 1e-12) and np.all(d <= W_ub - e + 1e-12), (theta, x, u)
        worst = np.maximum(worst, np.abs(d))
    print("sampled worst", worst, "bound", W_ub - e)
    assert np.all(worst > 0.3 * (W_ub - e))  # the proven bound is within about 3x of samples
    # Without the common-B term the sampled error leaves the remaining bound.
    Bs = np.array([np.asarray(b) for b in cstr_lpv_system(box=box, design="zoh").B])
    assert not np.allclose(Bs, Bs[0])


def test_scheduled_zoh_bisection_brackets_the_recorded_box():
    """The recorded ZOH box is certified with the start feasible; 0.01 wider is not."""
    lo = designs.CASE_1_2_SCHEDULED_ZOH["alpha_beta"][0][0]
    r = case_1_2.scheduled_certified_range(lo, lo - 0.01, tol=0.02, design_model="zoh")
    assert r["alpha"][0] == pytest.approx(lo) and r["start_feasible"]
    assert r["steps"][1] == (lo - 0.01, False)
    with pytest.raises(DimensionError, match="design_model"):
        case_1_2.scheduled_certified_range(design_model="rk4")


def test_scheduled_bisection_brackets_the_recorded_box():
    """One bisection step each side of the uniform-gain box: its lower end is certified with
    the start feasible, 0.01 lower is not."""
    u = designs.CASE_1_2_SCHEDULED_UNIFORM
    lo = u["alpha_beta"][0][0]
    r = case_1_2.scheduled_certified_range(lo, lo - 0.01, tol=0.02, scales=u["observer_scales"])
    assert r["alpha"][0] == pytest.approx(lo) and r["start_feasible"]
    assert r["steps"][1] == (lo - 0.01, False)


def test_every_explicit_law_matches_the_online_qp(case):
    """Each stage's explicit law against daqp solving the stage QP at sampled points."""
    for i, st in enumerate(case.design.stages, start=1):
        report = st.law.solution.verify(300, rng=np.random.default_rng(i))
        assert report.ok, (i, report)
