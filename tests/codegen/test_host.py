"""The host build (strict C99, ctypes) against the Python controller, and under ASan/UBSan."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.codegen.build import build, run_loop

from ._codegen_helpers import (
    DU_TOL,
    assert_fuzz_matches,
    near_boundary,
    needs,
    python_u,
    run_fuzz,
    sanitized_loop_raw,
)

PRECISIONS = ["float32", "float64"]
LAYOUTS = ["regions", "domain"]


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("precision", PRECISIONS)
def test_law_matches_python_on_1e5_random_states(design, firmware, precision, layout):
    fw = firmware(precision, layout)
    rng = np.random.default_rng(7)
    for stage, st in enumerate(design.stages, start=1):
        sol = st.law.solution
        V = np.vstack([r.vertices for r in sol.regions])
        lo, hi = V.min(0), V.max(0)
        pad = 0.1 * (hi - lo)
        n = 100_000 if stage == 1 else 40_000
        X = rng.uniform(lo - pad, hi + pad, size=(n, V.shape[1]))
        U_py, feas = python_u(sol, st.K, X)
        U_c, status, _ = fw.law_many(stage, X)
        ok_c = status == 0
        assert set(np.unique(status)) <= {0, 1}
        both = feas & ok_c
        assert both.sum() > 0.2 * n  # the sample covers the domain and its outside
        assert np.max(np.abs(U_c[both] - U_py[both])) <= DU_TOL[precision]
        mism = np.flatnonzero(feas != ok_c)
        if mism.size:
            near = near_boundary(sol, X[mism], feas[mism])
            assert np.all(near), f"stage {stage}: {np.sum(~near)} status mismatches away " \
                                 f"from the domain boundary, e.g. {X[mism[~near]][:3]}"
        if precision == "float64":
            assert mism.size == 0


def _closed_loop(design, fw, xhat0, x0, steps, rng, vertex_every=3):
    """Python controller and C firmware side by side on the same y, lam (plant driven by
    Python's u), the C state set to the Python one before every step (see docs/codegen.md:
    the controller's own dynamics are not stable, so free-running copies drift apart from
    rounding); returns (status_py, status_c, du, dxhat_next, same stage) per step."""
    sysm = design.system
    ctrl = design.controller(xhat0)
    fw.reset(xhat0)
    x = np.array(x0, float)
    out = []
    for k in range(steps):
        if k % vertex_every == 0:
            lam = np.eye(sysm.n_vertices)[rng.integers(sysm.n_vertices)]
        else:
            lam = rng.dirichlet(np.ones(sysm.n_vertices))
        w = rng.uniform(-0.1, 0.1, sysm.nx)
        v = rng.uniform(-0.01, 0.01, sysm.ny)
        A, B, C = sysm.matrices(lam)
        y = C @ x + v
        fw.set_state(ctrl.xhat, ctrl.stage)
        u_py = ctrl.step(y, lam)
        u_c, status_c = fw.step(y, lam)
        out.append((ctrl.last.status, status_c, np.max(np.abs(u_c - u_py)),
                    np.max(np.abs(fw.xhat - ctrl.xhat)), fw.stage == ctrl.stage))
        x = A @ x + B @ u_py + w
    return out


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("precision", PRECISIONS)
def test_closed_loops_match_the_python_controller_step_by_step(design, firmware, precision,
                                                                layout):
    fw = firmware(precision, layout)
    rng = np.random.default_rng(3)
    sol = design.stages[0].law.solution
    V = np.vstack([r.vertices for r in sol.regions])
    starts = [V.mean(0), 0.7 * V.mean(0) + 0.3 * V[np.argmin(V[:, 1])], np.array([2.9, 2.9])]
    n_ok = n_infeasible = 0
    for xhat0 in starts:
        for res in _closed_loop(design, fw, xhat0, xhat0 + rng.uniform(-0.4, 0.4, 2), 60, rng):
            s_py, s_c, du, dx, same_stage = res
            assert s_py == s_c
            assert same_stage
            if s_py == "ok":
                n_ok += 1
                assert du <= DU_TOL[precision]
            else:
                n_infeasible += 1
                assert du == 0.0  # both give the safe input
            assert dx <= 10 * DU_TOL[precision]
    assert n_ok > 100 and n_infeasible > 0  # both statuses exercised (the last start is outside)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_bad_inputs_give_the_safe_input_and_leave_the_state(design, firmware, precision):
    fw = firmware(precision)
    xhat0 = np.vstack([r.vertices for r in design.stages[0].law.solution.regions]).mean(0)
    ctrl = design.controller(xhat0)
    fw.reset(xhat0)
    nan, inf = np.nan, np.inf
    y0, lam0 = np.array([0.1, -0.2]), np.array([0.5, 0.5])
    cases = [([nan, 0.0], lam0), ([0.0, inf], lam0), ([-inf, 0.0], lam0), (y0, [nan, 1.0]),
             (y0, [inf, 0.0]), (y0, [1.5, -0.5]), (y0, [0.6, 0.6]), (y0, [-1e-3, 1.001]),
             (y0, [0.0, 0.0]), (y0, [1e30, -1e30])]
    if precision == "float64":
        cases.append(([1e300, 0.0], lam0))  # finite in float64: a valid (huge) measurement
    for y, lam in cases:
        before = fw.xhat, fw.stage
        u_py = ctrl.step(np.array(y, float), np.array(lam, float))
        u_c, status = fw.step(y, lam)
        assert status == ctrl.last.status, (y, lam)
        if status == "bad_input":
            np.testing.assert_array_equal(u_c, design.safe_input)
            np.testing.assert_array_equal(fw.xhat, before[0])
            assert fw.stage == before[1]
        else:
            assert np.max(np.abs(u_c - u_py)) <= DU_TOL[precision] * max(1.0, np.abs(u_py).max())


def _records(rng, n, dt):
    """Fuzz records: random bytes, NaN/Inf/huge values and valid inputs, mixed."""
    width = 4  # ny + nv of the test design
    recs = rng.integers(0, 256, size=(n, width * np.dtype(dt).itemsize), dtype=np.uint8)
    recs = recs.view(dt).copy()
    specials = np.array([np.nan, np.inf, -np.inf, 1e30, -1e30, 0.0, 1.0, 3e38], dtype=dt)
    mask = rng.random(recs.shape) < 0.3
    recs[mask] = rng.choice(specials, size=int(mask.sum()))
    valid = rng.random(n) < 0.4
    lam = rng.dirichlet(np.ones(2), size=int(valid.sum()))
    recs[valid] = np.hstack([rng.uniform(-3, 3, (int(valid.sum()), 2)), lam]).astype(dt)
    return recs


@pytest.mark.parametrize(("precision", "layout"), [("float32", "regions"),
                                                  ("float64", "regions"),
                                                  ("float32", "domain")])
def test_sanitizer_fuzz_build_agrees_with_the_ctypes_build(exported, firmware, precision,
                                                           layout):
    needs("sanitize")
    res = exported(precision, layout)
    fw = firmware(precision, layout)
    bdir = build(res.outdir, "sanitize")
    dt = fw.dtype
    recs = _records(np.random.default_rng(11), 3000, dt)
    lines = run_fuzz(bdir, recs)
    fw.reset(np.zeros(2))
    assert assert_fuzz_matches(fw, recs, lines, fw.step, 2, dt) == {0, 1, 2}


def test_sanitized_closed_loop_matches_the_optimised_build(exported, dims):
    needs("sanitize")
    res = exported("float32")
    host = run_loop(res.outdir, "host", dims)
    bdir = build(res.outdir, "sanitize")
    assert sanitized_loop_raw(bdir) == host.raw
