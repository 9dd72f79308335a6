"""The scheduled family (tubempc.scheduled) on case 1.2: certificate, controller, Theorem 1.

Theorem 1 for this family (docs/theory.md, "Scheduled tubes"): if x_0 - xhat_0 in X0_err and
xhat_0 in D_1, then for every admissible lam, w, v: every step is feasible, x_k in X,
u_k in U, x_k - xhat_k in St and xhat_k in D_{i_k}. The closed-loop runs assert all of it at
every step; the last tests show the same checks flag a real violation.
"""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.cases import designs
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.scheduled import ScheduledTubeMPC
from tubempc.scheduled.adversary import ScheduledAdversary
from tubempc.scheduled.certificate import region_polytopes
from tubempc.sets import Polytope
from tubempc.sim import LPVPlant, RandomUniform, VertexSwitching, simulate
from tubempc.tolerances import CERTIFICATE_MARGIN

STEPS = 30
START = np.array(designs.CASE_1_2_SCHEDULED["start"])


@pytest.fixture(scope="module")
def design():
    return designs.case_1_2_scheduled_design()


def _starts(design, k, rng):
    """The report's start, then random points of D_1 (convex combinations of its vertices)."""
    V = design.stages[0].domain.vertices
    return np.vstack([START] + [rng.dirichlet(np.ones(len(V))) @ V for _ in range(k - 1)])


def _errors(design, k, rng):
    V = design.initial_error.vertices
    return np.vstack([V, design.initial_error.sample(max(k - len(V), 1), rng)])[:k]


def test_certificate_holds_with_margins(design):
    names = {c.name for c in design.certificate}
    assert names == {"E0", "E1", "E2", "T1-X", "S1", "K-X", "K-U", "F0"}
    assert design.min_margin >= CERTIFICATE_MARGIN
    assert design.start_margin(START) > 0  # the report's start is feasible
    assert designs.CASE_1_2_SCHEDULED["alpha_beta"] == ((1.0, 5.0), (1.0, 5.0))  # the report's
    # The report's W and V, not reduced ones.
    assert design.system.W.bounding_box()[1].tolist() == [0.01, 0.01]
    assert design.system.V.bounding_box()[1].tolist() == [0.01, 0.01]


def test_laws_satisfy_their_constraints_at_random_points(design):
    """Independent of the LP certificate: sampled points of every region of every stage law."""
    rng = np.random.default_rng(3)
    B = np.asarray(design.system.B[0])
    for st, nxt in zip(design.stages, design.stages[1:] + design.stages[-1:], strict=True):
        for R, G, g in region_polytopes(st.law):
            P = R.sample(20, rng)
            U = P @ G.T + g
            assert np.all(np.abs(U) <= 0.5)
            assert nxt.domain.contains_points(P + U @ B.T).all()


def test_one_uniform_gain_misses_the_start_on_the_report_box():
    """With g11 = 0.05 at every vertex, [1, 5] certifies but the start lies outside D_1; the
    per-vertex gains of the recorded design hold it (the widest uniform-gain box is
    CASE_1_2_SCHEDULED_UNIFORM's)."""
    u = designs.CASE_1_2_SCHEDULED_UNIFORM
    d = designs.case_1_2_scheduled_design(1.0, 5.0, u["observer_scales"])
    assert d.min_margin >= CERTIFICATE_MARGIN and d.start_margin(START) < 0
    (lo, hi), _ = u["alpha_beta"]
    narrow = designs.case_1_2_scheduled_design(lo, hi, u["observer_scales"])
    assert narrow.start_margin(START) > 0


def test_an_open_loop_observer_is_refused_for_missing_the_origin():
    """L_j = 0 with transient tubes makes a set D_1 that holds the report's start on [1, 5],
    but its invariant set D_N lies below the origin (x2 <= -0.085): the certificate's F0
    (0 ∈ D_N) rejects it, so no design that cannot settle at the set point is returned."""
    with pytest.raises(InfeasibleDesignError) as info:
        designs.case_1_2_scheduled_design(1.0, 5.0, (0.0, 0.0, 0.0, 0.0), 8)
    assert info.value.condition == "F0"


def test_too_much_noise_is_an_infeasible_design():
    """W, V three times the report's: X ⊖ St or the invariant set is empty, a typed error."""
    p = designs.CASE_1_2_SCHEDULED
    s = designs.case_1_2_box_system(1.2, 4.8, noise=0.03)
    with pytest.raises(InfeasibleDesignError) as info:
        ScheduledTubeMPC.design(
            s, p["Q"], p["R"], Polytope.box([-0.01] * 2, [0.01] * 2),
            observer_gains=designs.scheduled_observer_gains(s, p["observer_scales"]),
            state_bounds=Polytope.box(*p["state_bounds"]))
    assert info.value.condition in {"RCI", "T1-X"}


def test_varying_B_is_refused():
    s = designs.case_1_2_box_system(2.0, 4.0)
    from tubempc.systems import LPVSystem

    B = [np.asarray(b) * (1.0 + 0.1 * j) for j, b in enumerate(s.B)]
    bad = LPVSystem(list(s.A), B, list(s.C), X=s.X, U=s.U, W=s.W, V=s.V,
                    nominal=s.nominal_weights)
    with pytest.raises(DimensionError, match="B the same"):
        ScheduledTubeMPC.design(bad, np.eye(2), 0.01, Polytope.box([-0.01] * 2, [0.01] * 2),
                                observer_gains=np.zeros((2, 2)),
                                state_bounds=Polytope.box([-1, -60], [1, 2]))


def _run(design, plant, scenario_of, xhat0, err, seed):
    ctrl = design.controller(xhat0)
    return simulate(plant, ctrl, xhat0 + err, xhat0, STEPS, scenario_of(ctrl), rng=seed)


def _assert_theorem(result, design):
    v = result.violations()
    assert sum(v.values()) == 0, v
    assert result.stop_reason is None and result.initial_error_in_tube
    assert np.all(result.admissible)
    # xhat_k in D_{i_k} (the control-tube flag) and x_k = xhat_k + xt_k in X, by hand too.
    for k, xh in enumerate(result.xhat[:-1]):
        assert design.stages[int(result.stage[k]) - 1].domain.contains(xh)
    assert np.all(np.asarray(result.x)[:, 0] <= 0.08 + 1e-9)
    assert np.all(np.asarray(result.x)[:, 1] <= 1.0 + 1e-9)


@pytest.mark.parametrize("kind,count", [("random", 100), ("vertex", 30), ("adversarial", 30)])
def test_theorem_in_closed_loop(design, kind, count):
    plant = LPVPlant(design.system)
    rng = np.random.default_rng({"random": 1, "vertex": 2, "adversarial": 3}[kind])
    starts, errors = _starts(design, count, rng), _errors(design, count, rng)
    for j in range(count):
        if kind == "random":
            def scenario(c):
                return RandomUniform(design.system)
        elif kind == "vertex":
            def scenario(c, period=1 + j % 3):
                return VertexSwitching(design.system, period=period)
        else:
            def scenario(c, f=0.25 * (j % 2)):
                return ScheduledAdversary(design, c, random_fraction=f)
        result = _run(design, plant, scenario, starts[j], errors[j], int(rng.integers(2**31)))
        _assert_theorem(result, design)


def test_noise_beyond_V_is_flagged(design):
    """The same checks fail on a real violation: measurement noise 30x the designed V (the
    design uses the x1 measurement little, so a small excess goes unseen in 30 steps)."""
    s = design.system
    loud = type(s)(list(s.A), list(s.B), list(s.C), X=s.X, U=s.U, W=s.W,
                   V=Polytope.box([-0.3, -0.3], [0.3, 0.3]), nominal=s.nominal_weights)
    flagged = 0
    for period in (1, 2, 3):
        result = _run(design, LPVPlant(s), lambda c, p=period: VertexSwitching(loud, period=p),
                      START, np.zeros(2), 5)
        assert not np.all(result.admissible)
        v = result.violations()
        flagged += v["estimation_error_in_tube"] + v["feasible"]
    assert flagged > 0


def test_plant_outside_the_parameter_box_is_flagged(design):
    """A plant whose corners lie outside the design box (alpha, beta in [0.2, 7] instead of
    the certified box) leaves the certified sets under vertex switching."""
    wide = designs.case_1_2_box_system(0.2, 7.0)
    flagged = 0
    for period in (1, 2, 3):
        result = _run(design, LPVPlant(wide), lambda c, p=period: VertexSwitching(wide,
                                                                                  period=p),
                      START, np.array([0.01, -0.01]), period)
        flagged += sum(result.violations().values())
    assert flagged > 0


def test_bad_input_returns_the_safe_input(design):
    ctrl = design.controller(START)
    u = ctrl.step(np.array([np.nan, 0.0]), np.full(4, 0.25))
    assert u.tolist() == [0.0] and ctrl.last.status == "bad_input" and ctrl.k == 0
    u = ctrl.step(START, np.array([0.5, 0.5, 0.5, -0.5]))
    assert ctrl.last.status == "bad_input"


def test_save_load_round_trip_is_exact_and_checked(design, tmp_path):
    from tubempc.control import Design
    from tubempc.errors import DesignFileError
    from tubempc.scheduled import ScheduledDesign

    path = design.save(tmp_path / "sched.json")
    again = ScheduledDesign.load(path)
    assert again.min_margin >= CERTIFICATE_MARGIN
    rng = np.random.default_rng(9)
    a, b = design.controller(START), again.controller(START)
    for _ in range(15):
        y, lam = START + rng.uniform(-0.01, 0.01, 2), rng.dirichlet(np.ones(4))
        assert np.array_equal(a.step(y, lam), b.step(y, lam))
    with pytest.raises(DesignFileError):
        Design.load(path)  # the other family's loader refuses it (typed error, no crash)
    import tubempc as tm

    assert isinstance(tm.load_design(path), ScheduledDesign)  # the dispatching loader reads it
    other = tmp_path / "other.json"
    other.write_text(path.read_text().replace('"scheduled-tube"', '"fancy-tube"'))
    with pytest.raises(DesignFileError, match="unknown design kind 'fancy-tube'"):
        tm.load_design(other)
    text = path.read_text().replace('"horizon": 0', '"horizon": 3')
    path.write_text(text)
    with pytest.raises(DesignFileError, match="edited or is corrupt"):
        ScheduledDesign.load(path)


def test_transient_tubes_grow_into_the_stationary_one(design):
    d = design
    assert d.n_stages == designs.CASE_1_2_SCHEDULED["transient"] + 1
    tubes = [st.estimation_tube for st in d.stages]
    for small, big in zip(tubes, tubes[1:], strict=False):
        assert big.volume >= small.volume
    assert tubes[-1].equals(d.estimation_tube) and tubes[0].contains(np.array([0.01, 0.01]))
    # Smaller tubes early: the stage-1 set is larger than the stationary one, and without the
    # transient stages the same box misses the report's start (or does not certify).
    assert d.stages[0].domain.volume > d.terminal_set.volume
    (lo, hi), _ = designs.CASE_1_2_SCHEDULED["alpha_beta"]
    try:
        plain = designs.case_1_2_scheduled_design(lo, hi, transient=0)
    except InfeasibleDesignError:
        return
    assert plain.start_margin(START) < 0 < d.start_margin(START)




@pytest.mark.slow
def test_theorem_over_a_thousand_runs(design):
    """1,000 closed loops (400 random, 200 vertex switching, 400 adversarial), every claim of
    the theorem asserted at every step of every run."""
    plant = LPVPlant(design.system)
    rng = np.random.default_rng(1000)
    runs = 0
    for kind, count in (("random", 400), ("vertex", 200), ("adversarial", 400)):
        starts, errors = _starts(design, count, rng), _errors(design, count, rng)
        for j in range(count):
            if kind == "random":
                def scenario(c):
                    return RandomUniform(design.system)
            elif kind == "vertex":
                def scenario(c, period=1 + j % 4):
                    return VertexSwitching(design.system, period=period)
            else:
                def scenario(c, f=0.1 * (j % 4)):
                    return ScheduledAdversary(design, c, random_fraction=f)
            _assert_theorem(_run(design, plant, scenario, starts[j], errors[j],
                                 int(rng.integers(2**31))), design)
            runs += 1
    assert runs == 1000


def test_bad_arguments_are_dimension_errors():
    s = designs.case_1_2_box_system(2.0, 4.0)
    X0 = Polytope.box([-0.01] * 2, [0.01] * 2)
    bounds = Polytope.box([-1, -60], [1, 2])
    for Q, R, L in ((np.eye(3), 0.01, np.zeros((2, 2))), (np.eye(2), -1.0, np.zeros((2, 2))),
                    (np.eye(2), 0.01, np.zeros((3, 2)))):
        with pytest.raises(DimensionError):
            ScheduledTubeMPC.design(s, Q, R, X0, observer_gains=L, state_bounds=bounds)
    with pytest.raises(DimensionError, match="unbounded"):
        ScheduledTubeMPC.design(s, np.eye(2), 0.01, X0, observer_gains=np.zeros((2, 2)))


def test_case_1_1_tubes_shrink_from_a_large_initial_error():
    """Case 1.1 (initial error box 0.5, larger than the stationary St): the transient tubes
    shrink into St, every condition certified, (-3, -8) feasible, and a closed loop from it
    under the adversary keeps every claim."""
    d = designs.case_1_1_scheduled_design()
    assert d.min_margin >= CERTIFICATE_MARGIN and d.start_margin([-3.0, -8.0]) > 0
    vols = [st.estimation_tube.volume for st in d.stages]
    assert vols[0] > vols[-1] and vols[-1] == pytest.approx(d.estimation_tube.volume)
    start = np.array([-3.0, -8.0])
    result = _run(d, LPVPlant(d.system), lambda c: ScheduledAdversary(d, c), start,
                  np.array([0.4, -0.4]), 0)
    _assert_theorem_generic(result, d)


def _assert_theorem_generic(result, design):
    assert sum(result.violations().values()) == 0 and result.stop_reason is None
    for k, xh in enumerate(result.xhat[:-1]):
        assert design.stages[int(result.stage[k]) - 1].domain.contains(xh)


def test_every_law_covers_its_domain_and_matches_the_online_qp(design):
    """The covering the certificate checks by area, checked by points too: random points of
    each P_i and points just inside its vertices all get an input, equal to daqp's answer of
    the same QP."""
    rng = np.random.default_rng(17)
    for st in design.stages:
        P = st.law_domain
        c = P.interior_point()
        pts = np.vstack([P.sample(300, rng), c + (1 - 1e-4) * (P.vertices - c)])
        problem = st.law.solution.problem
        for p in pts:
            u = st.law.evaluate(p)
            assert u is not None, f"stage {st.index}: no input at {p} in P_i"
            z, _ = problem.online_qp(p)
            assert z is not None and np.allclose(u, z[: u.size], atol=1e-6)
