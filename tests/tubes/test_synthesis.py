"""The tube synthesis (issue 12): policy-iteration RPI sets, the search, its objective, its
diagnosis of infeasibility, the quality report and the CLI path of a user's own system."""

from __future__ import annotations

import json

import numpy as np
import pytest

import tubempc as tm
from tubempc import Polytope
from tubempc.cases import designs
from tubempc.errors import InfeasibleDesignError
from tubempc.sets import inclusion_margin
from tubempc.synthesis import kalman_observer_gain
from tubempc.tolerances import CERTIFICATE_MARGIN
from tubempc.tubes import design_tubes, feasible_start
from tubempc.tubes._build import (
    lyapunov_directions,
    sphere_directions,
    template_directions,
    template_polytope,
    template_rpi,
)
from tubempc.tubes.domain import domain_extents, inner_domain_volume


def _scalar_system(w: float) -> tm.LPVSystem:
    """x+ = x + g u + w, g in [0.9, 1.1], y = x + v: |u| <= 1 cannot reject |w| near 1."""
    return tm.LPVSystem([np.array([[1.0]])] * 2, [np.array([[0.9]]), np.array([[1.1]])],
                        np.array([[1.0]]), X=Polytope.box([-10.0], [10.0]),
                        U=Polytope.box([-1.0], [1.0]), W=Polytope.box([-w], [w]),
                        V=Polytope.box([-0.01], [0.01]))


def _in_domain(design, x) -> bool:
    """x lies in the stage-1 domain of attraction (a critical region of the explicit law)."""
    regions, _ = design.domain_of_attraction(1)
    return any(np.asarray(x, dtype=float) in r for r in regions)


# ----------------------------------------------------------------------------- RPI sets
def test_policy_iteration_gives_the_minimal_rpi_interval():
    # x+ = 0.5 x + w, |w| <= 1: the minimal RPI set is [-2, 2] (sum 0.5^k); the template
    # result must contain it, be strictly invariant, and lie within the inflation above it.
    D = template_directions(1)
    h = template_rpi([np.array([[0.5]])], [], [(np.eye(1), Polytope.box([-1.0], [1.0]))], D,
                     np.zeros(2), "S")
    assert np.all(h >= 2.0) and np.all(h <= 2.0 * (1.0 + 1e-3))
    S = Polytope(D, h)
    margin = inclusion_margin(S, [(np.array([[0.5]]), S), (np.eye(1), Polytope.box([-1], [1]))])
    assert margin >= 2 * CERTIFICATE_MARGIN


def test_policy_iteration_handles_slow_contraction_and_several_vertices():
    # rates 0.995 and a rotation: the plain iteration needs thousands of steps here
    th = 0.3
    Rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    maps = [0.995 * Rot, 0.99 * Rot.T]
    W = Polytope.box([-0.01, -0.01], [0.01, 0.01])
    # the maps contract the 2-norm by 0.995; a 64-gon is within 1/cos(pi/64) = 1.0012 of the
    # circle, so it is contractive too (a 16-gon, 1.0196, is not: see the next test)
    D = sphere_directions(2, 64)
    floor = W.support(D)
    h = template_rpi(maps, [], [(np.eye(2), W)], D, floor, "S")
    S = template_polytope(D, h)
    for M in maps:
        assert inclusion_margin(S, [(M, S), (np.eye(2), W)]) >= 2 * CERTIFICATE_MARGIN
    # the floor lies strictly inside
    assert inclusion_margin(S, [(np.eye(2), Polytope(D, floor))]) > 0.0


def test_a_non_contractive_map_or_a_too_coarse_template_is_refused():
    D = template_directions(2)
    W = Polytope.box([-1, -1], [1, 1])
    with pytest.raises(tm.errors.NotConvergedError):
        template_rpi([1.01 * np.eye(2)], [], [(np.eye(2), W)], D, np.zeros(len(D)), "S")
    th = 0.3
    Rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    with pytest.raises(tm.errors.NotConvergedError):
        template_rpi([0.995 * Rot], [], [(np.eye(2), W)], D, np.zeros(len(D)), "S")


def test_lyapunov_directions_adapt_the_template_to_the_dynamics():
    # a non-normal contraction whose 2-norm exceeds 1: axis-and-diagonal templates fail,
    # the directions of its Lyapunov ellipsoid do not
    M = np.array([[0.9, 2.0], [0.0, 0.9]])
    W = Polytope.box([-0.01, -0.01], [0.01, 0.01])
    from tubempc.synthesis import is_robustly_stable

    cert = is_robustly_stable([M])
    D = lyapunov_directions(cert.P, 48)
    h = template_rpi([M], [], [(np.eye(2), W)], D, np.zeros(len(D)), "S")
    S = template_polytope(D, h)
    assert inclusion_margin(S, [(M, S), (np.eye(2), W)]) >= 2 * CERTIFICATE_MARGIN


def test_kalman_gain_matches_the_scalar_riccati_solution():
    s = _scalar_system(0.3)
    L = kalman_observer_gain(s)
    q, r = 0.3 ** 2 / 3.0, 0.01 ** 2 / 3.0
    # scalar DARE of the predictor: P = P - P^2 / (P + r) + q  =>  P^2 - q P - q r = 0
    P = 0.5 * (q + np.sqrt(q * q + 4 * q * r))
    assert L.shape == (1, 1) and L[0, 0] == pytest.approx(P / (P + r), rel=1e-9)


# ----------------------------------------------------------------------------- domain measure
def test_inner_domain_volume_is_a_lower_bound_of_the_exact_domain(case11):
    seq = designs.case_1_1_tubes()
    inner = inner_domain_volume(seq, seq.system, 10)
    _, exact = case11.proposed.domain_of_attraction(1)
    assert 0.6 * exact < inner <= exact * (1.0 + 1e-9)
    # every extreme point is a feasible start, a little further out is not
    D = np.array([[0.0, -1.0], [-1.0, 0.0]])
    t = domain_extents(seq, seq.system, 10, D)
    for d, tk in zip(D, t, strict=True):
        assert feasible_start(seq, seq.system, (tk - 1e-6) * d, 10)
        assert not feasible_start(seq, seq.system, (tk + 1e-3) * d, 10)


# ----------------------------------------------------------------------------- the search
@pytest.mark.slow
def test_case_1_1_synthesis_beats_the_hand_design_and_reaches_the_asked_start(case11):
    s = designs.case_1_1_system()
    lines: list[str] = []
    d = tm.OfflineTubeMPC.design(s, np.eye(2), 0.01, 10, 5, designs._box(0.5),
                                 starts=[[-3.0, -8.0]], synthesis_progress=lines.append)
    assert _in_domain(d, [-3.0, -8.0])
    assert d.min_margin >= CERTIFICATE_MARGIN
    _, hand = case11.proposed.domain_of_attraction(1)
    _, auto = d.domain_of_attraction(1)
    assert auto >= hand
    assert any("certified" in line for line in lines)
    q = d.info["quality"]
    assert q["domain_volume"] == pytest.approx(auto)
    assert 0.0 < q["ratio_to_bound"] <= 1.0 + 1e-9 and 0.0 < q["ratio_to_X"] < 1.0


def test_the_synthesis_is_deterministic_and_certified():
    s = _scalar_system(0.2)
    kw = dict(horizon=5)
    a = design_tubes(s, np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]), **kw)
    b = design_tubes(s, np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]), **kw)
    assert a.parameters == b.parameters
    assert all(c.margin >= CERTIFICATE_MARGIN for c in a.certify())


def test_starts_that_cannot_be_reached_are_reported_not_hidden():
    s = _scalar_system(0.2)
    seq = design_tubes(s, np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]), horizon=5,
                       starts=[[0.5], [-9.99]])
    # -9.99 sits on the boundary of X: no tube fits around it
    assert seq.parameters["start_feasible"] is False
    assert all(c.margin >= CERTIFICATE_MARGIN for c in seq.certify())


def test_infeasible_system_names_condition_and_a_feasible_noise_scale():
    s = _scalar_system(1.5)  # |w| = 1.5 > |u| = 1: no design can reject it
    with pytest.raises(InfeasibleDesignError) as info:
        design_tubes(s, np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]), horizon=5)
    e = info.value
    assert e.condition == "T1" and e.stage == 2 and e.margin < 0
    assert e.feasible_scale is not None and 0.2 < e.feasible_scale < 1.0 / 1.5
    assert "scaled by" in str(e) and "T1 fails at stage 2" in str(e)
    # the scale it names (on W and V both) does certify
    from tubempc.tubes.noise_scale import noise_scaled

    scaled = noise_scaled(s, e.feasible_scale)
    assert scaled.W.support(np.ones(1)) == pytest.approx(1.5 * e.feasible_scale)
    seq = design_tubes(scaled, np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]), horizon=5)
    assert all(c.margin >= CERTIFICATE_MARGIN for c in seq.certify())


def test_a_design_that_no_noise_scale_saves_says_so():
    # the initial estimation error alone (not scaled with W and V) is wider than X
    s = _scalar_system(0.2)
    with pytest.raises(InfeasibleDesignError) as info:
        design_tubes(s, np.eye(1), 0.1, 2, Polytope.box([-11.0], [11.0]), horizon=5)
    e = info.value
    assert e.feasible_scale is None and e.condition == "T1"
    assert "even with W and V scaled by" in str(e) and "smaller initial error" in str(e)


@pytest.mark.slow
def test_three_state_triple_integrator_certifies():
    from tubempc.systems.library import triple_integrator_gain

    s = triple_integrator_gain()
    seq = design_tubes(s, np.eye(3), 0.01 * np.eye(1), 3,
                       Polytope.box(-0.05 * np.ones(3), 0.05 * np.ones(3)), horizon=10)
    assert all(c.margin >= CERTIFICATE_MARGIN for c in seq.certify())
    assert inner_domain_volume(seq, s, 10) > 0.0


# ----------------------------------------------------------------------------- the CLI path
def _spec(tmp_path, w: float, extra: str = "") -> str:
    text = f"""
[system]
A = [[[1.0]], [[1.0]]]
B = [[[0.9]], [[1.1]]]
C = [[1.0]]
X = {{ lower = [-10], upper = [10] }}
U = {{ lower = [-1], upper = [1] }}
W = {{ lower = [-{w}], upper = [{w}] }}
V = {{ lower = [-0.01], upper = [0.01] }}

[design]
method = "offline-tube"
Q = [[1.0]]
R = [[0.1]]
horizon = 5
stages = 2
initial_error = {{ lower = [-0.05], upper = [0.05] }}
{extra}
"""
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return str(p)


def test_cli_design_reports_quality_and_reaches_starts(tmp_path, capsys):
    from tubempc.cli import main

    spec = _spec(tmp_path, 0.2, "[tubes]\nstarts = [[3.0], [-3.0]]\n")
    assert main(["design", spec, "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "quality: domain of attraction" in out and "% of the maximal robust" in out
    meta = json.loads((tmp_path / "d" / "design.json").read_text())
    q = meta["info"]["quality"]
    assert 0.0 < q["ratio_to_bound"] <= 1.0 + 1e-9
    d = tm.control.Design.load(tmp_path / "d" / "design.json")
    for x in (3.0, -3.0):
        assert _in_domain(d, [x])
    assert main(["info", str(tmp_path / "d" / "design.json")]) == 0
    assert "quality: domain of attraction" in capsys.readouterr().out


def test_cli_design_infeasible_exits_3_with_the_diagnosis(tmp_path, capsys):
    from tubempc.cli import main
    from tubempc.exitcodes import EXIT_INFEASIBLE

    spec = _spec(tmp_path, 1.5)
    assert main(["design", spec, "--out", str(tmp_path / "d")]) == EXIT_INFEASIBLE
    err = capsys.readouterr().err
    assert "T1 fails at stage 2" in err and "a design exists with W and V scaled by" in err
    assert not (tmp_path / "d" / "design.json").exists()


def test_the_screening_spread_over_processes_gives_the_serial_result():
    # what `tubempc design --scheduler` does with a Dask client, here with a process pool:
    # the screening jobs are pickled to other processes and their answers merged
    from concurrent.futures import ProcessPoolExecutor

    s = _scalar_system(0.2)
    X0 = Polytope.box([-0.05], [0.05])
    serial = design_tubes(s, np.eye(1), 0.1, 2, X0, horizon=5)
    with ProcessPoolExecutor(max_workers=2) as pool:
        spread = design_tubes(s, np.eye(1), 0.1, 2, X0, horizon=5,
                              search_options={"mapper": pool.map})
    p, q = dict(serial.parameters), dict(spread.parameters)
    # the builds done in the workers are not counted in the parent's cache
    p.pop("evaluations"), q.pop("evaluations")
    assert p == q


@pytest.mark.parametrize("starts, needle", [([[1.0, 2.0], [3.0]], "starts"),
                                            ([[1.0, 2.0]], "shape (*, 1)"),
                                            ([[float("nan")]], "finite"),
                                            ("ab", "numeric")])
def test_bad_starts_are_named(starts, needle):
    with pytest.raises(tm.errors.DimensionError, match=r"starts") as info:
        design_tubes(_scalar_system(0.2), np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]),
                     horizon=5, starts=starts)
    assert needle.replace("(", "").split()[0] in str(info.value).replace("(", "")


@pytest.mark.parametrize("options, needle", [({"sweeps": -1}, "sweeps"),
                                             ({"sweeps": "2"}, "sweeps"),
                                             ({"mapper": 3}, "mapper")])
def test_bad_search_options_are_named(options, needle):
    with pytest.raises(tm.errors.DimensionError, match=needle):
        design_tubes(_scalar_system(0.2), np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]),
                     horizon=5, search_options=options)


def test_bad_progress_is_named():
    with pytest.raises(tm.errors.DimensionError, match="progress"):
        design_tubes(_scalar_system(0.2), np.eye(1), 0.1, 2, Polytope.box([-0.05], [0.05]),
                     horizon=5, progress="yes")
