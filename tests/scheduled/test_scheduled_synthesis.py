"""Automatic observer gains and transient length of the scheduled family
(tubempc.scheduled.search; docs/theory.md, "Scheduled tubes", "How the gains are chosen").

Every design here is made with ``observer_gains=None``: the synthesis chooses L_j and M, and
the certificate decides. The closed loops check Theorem 1 of the family at every step, as in
tests/scheduled/test_scheduled.py, on designs nobody tuned by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.cases import designs
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.scheduled import ScheduledTubeMPC
from tubempc.scheduled.search import gain_candidates, invariant_ellipsoid_gains
from tubempc.sets import Polytope
from tubempc.sim import LPVPlant, RandomUniform, VertexSwitching, simulate
from tubempc.systems import LPVSystem
from tubempc.systems.library import LIBRARY
from tubempc.tolerances import CERTIFICATE_MARGIN

STEPS = 30
P12 = designs.CASE_1_2_SCHEDULED
START = np.array(P12["start"])
NAMES = {"E0", "E1", "E2", "T1-X", "S1", "K-X", "K-U", "F0"}


def damped_oscillator(noise: float = 0.01) -> LPVSystem:
    """Not in the repo: x+ = [[0.95, 0.2], [-0.2 t, 0.9]] x + [0.05; 0.1] u + w, t in
    [0.5, 2] (two vertices), y = x1 + 0.5 x2 + v; |x1| <= 4, |x2| <= 3, |u| <= 1,
    |w|_inf, |v| <= noise."""
    A = [np.array([[0.95, 0.2], [-0.2 * t, 0.9]]) for t in (0.5, 2.0)]
    e = float(noise)
    return LPVSystem(A, np.array([[0.05], [0.1]]), np.array([[1.0, 0.5]]),
                     X=Polytope.box([-4.0, -3.0], [4.0, 3.0]), U=Polytope.box([-1.0], [1.0]),
                     W=Polytope.box([-e, -e], [e, e]), V=Polytope.box([-e], [e]))


OSC_X0 = Polytope.box([-0.05, -0.05], [0.05, 0.05])


def _case_1_2(lo: float, hi: float, **kw):
    s = designs.case_1_2_box_system(lo, hi, P12["noise"])
    return ScheduledTubeMPC.design(s, P12["Q"], P12["R"],
                                   Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                                   state_bounds=Polytope.box(*P12["state_bounds"]), **kw)


@pytest.fixture(scope="module")
def cstr_full():
    """Automatic gains on the report's box alpha, beta in [1, 5]."""
    return _case_1_2(1.0, 5.0)


@pytest.fixture(scope="module")
def oscillator():
    lines: list[str] = []
    d = ScheduledTubeMPC.design(damped_oscillator(), np.eye(2), 0.1, OSC_X0,
                                progress=lines.append)
    return d, lines


def _certified(d) -> None:
    assert {c.name for c in d.certificate} == NAMES
    assert d.min_margin >= CERTIFICATE_MARGIN
    assert d.terminal_set.contains(np.zeros(d.system.nx))


def test_case_1_2_report_box_certifies_with_automatic_gains(cstr_full):
    _certified(cstr_full)
    assert cstr_full.system.W.bounding_box()[1].tolist() == [0.01, 0.01]  # the report's W
    info = cstr_full.info
    assert info["observer"] in {label for label, _ in gain_candidates(
        cstr_full.system, cstr_full.system.X & Polytope.box(*P12["state_bounds"]))}
    assert info["transient"] == cstr_full.n_stages - 1 and info["transient"] > 0
    assert info["D1_volume"] == pytest.approx(cstr_full.stages[0].domain.volume)


def test_case_1_2_narrower_box_makes_the_report_start_feasible():
    """On [1.2, 4.8] the synthesis, asked for the report's start, reaches it."""
    d = _case_1_2(1.2, 4.8, starts=START)
    _certified(d)
    assert d.info["start_feasible"] is True and d.start_margin(START) > 0


def test_library_system_certifies_within_the_maximal_rci_bound():
    """The mass-spring-damper of the library: certified, and D_1 inside the maximal RCI
    outer bound (no design can beat it: a check of both sides)."""
    from tubempc.tubes import maximal_rci_outer

    s = LIBRARY["mass-spring-damper"]()
    d = ScheduledTubeMPC.design(s, np.eye(2), 0.01, Polytope.box([-0.05] * 2, [0.05] * 2))
    _certified(d)
    bound = maximal_rci_outer(s)
    assert 0 < d.stages[0].domain.volume <= bound.volume * (1 + 1e-9)


def test_a_system_not_in_the_repo_certifies(oscillator):
    d, lines = oscillator
    _certified(d)
    assert d.stages[0].domain.volume > d.estimation_tube.volume
    # one progress line per candidate, then the result
    assert sum(line.startswith("scheduled synthesis: candidate ") for line in lines) \
        == d.info["candidates"]
    assert lines[-1].startswith("scheduled synthesis: certified")


def _assert_theorem(result, d) -> None:
    v = result.violations()
    assert sum(v.values()) == 0, v
    assert result.stop_reason is None and result.initial_error_in_tube
    assert np.all(result.admissible)
    for k, xh in enumerate(result.xhat[:-1]):
        assert d.stages[int(result.stage[k]) - 1].domain.contains(xh)
    assert d.system.X.contains_points(np.asarray(result.x)).all()


def _closed_loops(d, count: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    V = d.stages[0].domain.vertices
    E = d.initial_error.vertices
    plant = LPVPlant(d.system)
    for j in range(count):
        xhat0 = rng.dirichlet(np.ones(len(V))) @ V
        err = E[j % len(E)] if j < len(E) else d.initial_error.sample(1, rng)[0]
        ctrl = d.controller(xhat0)
        scen = (RandomUniform(d.system) if j % 2 == 0
                else VertexSwitching(d.system, period=1 + (j // 2) % 3))
        _assert_theorem(simulate(plant, ctrl, xhat0 + err, xhat0, STEPS, scen,
                                 rng=int(rng.integers(2**31))), d)


def test_theorem_in_closed_loop_case_1_2(cstr_full):
    _closed_loops(cstr_full, 40, 11)


def test_theorem_in_closed_loop_new_system(oscillator):
    _closed_loops(oscillator[0], 40, 12)


def test_too_much_noise_names_a_scale_that_really_certifies():
    """W and V 20 times larger: no design; the feasible_scale the error names is one at which
    the same synthesis certifies."""
    loud = damped_oscillator(0.2)
    with pytest.raises(InfeasibleDesignError) as info:
        ScheduledTubeMPC.design(loud, np.eye(2), 0.1, OSC_X0)
    err = info.value
    assert err.condition is not None and "no certified scheduled design" in str(err)
    c = err.feasible_scale
    assert c is not None and 0 < c < 1
    assert f"{c:.3g}" in str(err)
    from tubempc.tubes.noise_scale import noise_scaled

    d = ScheduledTubeMPC.design(noise_scaled(loud, c), np.eye(2), 0.1, OSC_X0)
    _certified(d)


def test_explicit_gains_still_work_and_transient_is_chosen():
    """Given gains and transient: the one-pass design; given gains only: M is chosen, and
    D_1 is at least as large as with the report's M = 8 (M = 8 is among the candidates)."""
    s = designs.case_1_2_box_system(1.0, 5.0)
    L = designs.scheduled_observer_gains(s, P12["observer_scales"])
    fixed = designs.case_1_2_scheduled_design()
    assert np.array_equal(fixed.observer_gains, L) and fixed.info["observer"] == "given"
    chosen = _case_1_2(1.0, 5.0, observer_gains=L)
    _certified(chosen)
    assert np.array_equal(chosen.observer_gains, L)
    assert chosen.stages[0].domain.volume >= fixed.stages[0].domain.volume * (1 - 0.011)


def test_invariant_ellipsoid_gains_contract_at_every_vertex():
    """The LMI's gains make every vertex error map Schur (its ellipsoid is invariant); the
    certificate does not rely on it, the candidates' usefulness does."""
    s = damped_oscillator()
    L = invariant_ellipsoid_gains(s, s.X, 0.1, common=False)
    for A, C, Lj in zip(s.A, s.C, L, strict=True):
        assert np.max(np.abs(np.linalg.eigvals(np.asarray(A) - Lj @ np.asarray(C)))) < 1


def test_bad_synthesis_arguments_are_dimension_errors():
    s = damped_oscillator()
    with pytest.raises(DimensionError, match="progress"):
        ScheduledTubeMPC.design(s, np.eye(2), 0.1, OSC_X0, progress="yes")
    with pytest.raises(DimensionError, match="transient"):
        ScheduledTubeMPC.design(s, np.eye(2), 0.1, OSC_X0, transient=-1)
    with pytest.raises(DimensionError, match="starts"):
        ScheduledTubeMPC.design(s, np.eye(2), 0.1, OSC_X0, starts=[1.0, 2.0, 3.0])
