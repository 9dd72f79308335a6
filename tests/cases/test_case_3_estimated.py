"""Figs. 4.10-4.13 of the `estimated` bed design (theta seen through T only): runs and remarks."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.cases import case_3
from tubempc.cases.case_3_estimated import (
    estimated_figures,
    estimated_run,
    estimated_series,
    estimated_start,
)
from tubempc.errors import DimensionError
from tubempc.plants.bed_offset_free_loop import simulate_offset_free


@pytest.fixture(scope="module")
def estimated():
    return case_3.estimated_designs()


def test_larger_k_p_lower_M_and_the_offset_shows_then_goes(estimated):
    """The report's remarks, checked on the twin with the 3.1 design from 67 C: larger k_p
    gives lower [M] (at the end of the run, ordered); a loop that does not know k_p first
    carries its offset (T overshoots 70 C for k_p x1.2, stays below for x0.8), then the
    estimate of d removes it (|T - 70 C| after 30 min far below the overshoot)."""
    m, st, tc = estimated["3.1"]
    rng = np.random.default_rng(3)
    runs = {f: estimated_run(m, st, tc, (f, 1.0), 0.0, 0.0, rng) for f in (0.8, 1.0, 1.2)}
    M_end = [estimated_series(m, runs[f])[-1, 0] for f in (0.8, 1.0, 1.2)]
    assert M_end[0] > M_end[1] + 0.2 and M_end[1] > M_end[2] + 0.2, M_end
    T_hot = runs[1.2].x[:, 1]
    assert T_hot.max() > 0.5, "k_p x1.2 should first overshoot 70 C (the offset)"
    assert runs[0.8].x[:, 1].max() < 0.05
    for run in runs.values():
        assert np.abs(run.x[case_3.SETTLE_STEPS:, 1]).max() < 0.1
    # the estimate converges to the true shift d (offset-free), inside the proven range
    assert abs(runs[1.2].dhat[-1] - runs[1.2].d[-1]) < 0.05
    assert st.d_range[0] <= runs[0.8].dhat[-1] <= runs[1.2].dhat[-1] <= st.d_range[1]


def test_certified_start_of_3_2_holds_every_set_on_the_twin(estimated):
    m, st, tc = estimated["3.2"]
    x0, zhat0 = estimated_start(st, tc)
    assert np.allclose(zhat0[:2], case_3.START) and np.allclose(x0 - zhat0[:2],
                                                                 case_3.INITIAL_ERROR)
    rng = np.random.default_rng(5)
    for f in (0.8, 1.2):
        run = estimated_run(m, st, tc, (1.0, f), 0.2, 0.1, rng)
        assert run.violations == 0
    # the same design at 15 times its noise is caught leaving its sets (the check can fail)
    assert estimated_run(m, st, tc, (1.0, 1.0), 0.2, 1.5, rng).violations > 0


def test_explicit_start_and_inputs_replay_exactly(estimated):
    m, st, tc = estimated["3.2"]
    rng = np.random.default_rng(9)
    a = estimated_run(m, st, tc, (1.0, 0.9), 0.2, 0.1, rng, steps=20)
    b = simulate_offset_free(m, st, (1.0, 0.9), 20, np.random.default_rng(0), transient=tc,
                             start=estimated_start(st, tc), inputs=(a.w, a.v))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u) and np.array_equal(a.held,
                                                                                    b.held)
    with pytest.raises(DimensionError, match="inputs"):
        simulate_offset_free(m, st, (1.0, 0.9), 20, rng, inputs=(a.w[:5], a.v))
    with pytest.raises(DimensionError, match="start"):
        simulate_offset_free(m, st, (1.0, 0.9), 20, rng, start=(np.zeros(3), np.zeros(3)))


def test_estimated_figures_are_written_with_their_rows(estimated, tmp_path):
    written, rows = estimated_figures(tmp_path, estimated, 1)
    assert sorted(written) == [f"fig-4-{i}-estimated" for i in range(10, 14)]
    for path in written.values():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
    assert [r.case for r in rows] == ["3.3", "3.3", "3.4", "3.4"]
    assert all(r.parameter_information == "estimated" for r in rows)
    held = [r for r in rows if r.certified]
    assert len(held) == 2 and all(r.violations == 0 for r in held)
    assert all("not certified" in r.scenario for r in rows if not r.certified)
