"""Issue 17: ``tubempc report`` on a tracking design (tubempc.report.tracking).

The system is not in the repository: the damped oscillator of
tests/campaign/test_tracking_campaign.py (stiffness k in [0.9, 1.1] uncertain, reference on x1
over [-4, 4], admissible set-points |theta| <= 2.18), built here with a shorter horizon.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from tubempc.cli import EXIT_OK, main
from tubempc.sets import Polytope
from tubempc.systems import LPVSystem


@pytest.fixture(scope="module")
def osc():
    from tubempc.synthesis import dlqr
    from tubempc.tracking import TrackingTubeMPC
    from tubempc.tubes import design_tubes

    A = [np.array([[1.0, 0.1], [-0.1 * k, 0.9]]) for k in (0.9, 1.1)]
    s = LPVSystem(A, np.array([[0.0], [0.1]]), np.eye(2),
                  X=Polytope.box([-5.0, -5.0], [5.0, 5.0]), U=Polytope.box([-6.0], [6.0]),
                  W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                  V=Polytope.box([-0.005, -0.005], [0.005, 0.005]))
    K = -np.asarray(dlqr(s.A_nominal, s.B_nominal, np.eye(2), np.array([[0.1]]))[0])
    tubes = design_tubes(s, np.eye(2), [[0.1]], 2, Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                         observer_gains=[b * s.A_nominal for b in (0.5, 0.7)],
                         feedback_gains=K.reshape(1, 2), region_sizes=[1.0] * 2, horizon=4)
    return TrackingTubeMPC.design(s, np.eye(2), [[0.1]],
                                  reference_range=Polytope.box([-4.0], [4.0]),
                                  offset_weight=[[5.0]], tracked=[[1.0, 0.0]], tubes=tubes,
                                  horizon=4)


def test_the_stage_1_domain_is_the_same_at_every_reference(osc):
    """r enters only the cost, so every slice of the stage-1 law's domain has one area."""
    from tubempc.report.tracking import sliced_solution, tracking_domain

    _, area = tracking_domain(osc)
    assert area > 1.0
    sol = osc.stages[0].law.solution
    for r in (-4.0, -1.0, 2.5, 4.0):
        pieces = sliced_solution(sol, 2, np.array([r])).regions
        other = sum(p.polytope.volume for p in pieces)
        assert abs(other - area) <= 1e-6 * area, (r, other, area)
    # and a slice is a partition: sampled points of the domain lie in exactly one piece
    rng = np.random.default_rng(0)
    pieces = sliced_solution(sol, 2, np.array([2.5])).regions
    P = rng.uniform([-5, -5], [5, 5], size=(3000, 2))
    feas = sol.locate_many(np.hstack([P, np.full((3000, 1), 2.5)])) >= 0
    inside = sum((np.max(P @ p.H.T - p.h, axis=1) <= 1e-9).astype(int) for p in pieces)
    assert np.all(inside[feas] >= 1) and np.all(inside[~feas] == 0)


def test_the_report_of_a_tracking_design(osc, tmp_path, capsys):
    path = osc.save(tmp_path / "d" / "design.json")
    out = tmp_path / "report"
    code = main(["report", str(path), "--out", str(out), "--steps", "50", "--format", "png"])
    assert code == EXIT_OK, capsys.readouterr().err
    html = (out / "report.html").read_text()
    for name in ("loop", "sets", "tubes", "partition"):
        assert (out / f"fig-{name}.png").stat().st_size > 10_000
    for cond in ("TR-inv", "TR-0", "TR-X", "TR-U", "TR-SS"):
        assert cond in html
    assert "every condition of Theorem 1 held" in html
    # the levels table: 4 levels of 50 steps; the top of the range (4) is unreachable and its
    # closest admissible output is the edge of G Theta_s
    rows = re.findall(r"<tr><td>(\d)</td><td class=l>\[([-\d.]+)\]</td><td class=l>\[(\d+), "
                      r"(\d+)\]</td><td class=l>\[([-\d.]+)\]</td><td>([\d.e+-]+)</td>", html)
    assert [int(r[0]) for r in rows] == [1, 2, 3, 4]
    assert [(int(r[2]), int(r[3])) for r in rows] == [(0, 50), (50, 100), (100, 150),
                                                      (150, 200)]
    top = rows[1]
    assert float(top[1]) == 4.0 and 2.0 < float(top[4]) < 2.2 and float(top[5]) > 1.5
    theta_max = float(np.asarray(osc.theta_set.vertices).max())
    assert abs(float(top[4]) - round(theta_max, 4)) < 1e-4
