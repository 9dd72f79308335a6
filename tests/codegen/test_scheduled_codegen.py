"""C firmware of the scheduled family (issue 13) against tubempc.scheduled.ScheduledController.

Two designs: the reference case-1.2 CSTR design (2 states, 2 outputs, 4 vertices, 9 stages),
saved and read back through :func:`tubempc.load_design` as the command line does, and a design
that is not in the repository: a discretised oscillator with uncertain stiffness (3 vertices,
one measured output, per-vertex observer gains by pole placement, 6 stages). The host build is
called through ctypes; the embedded runs skip, naming `make toolchains`, where a toolchain is
missing. Comparison rule: |du| and |dxhat| <= CODEGEN_SCHEDULED_TOL[precision] * max(1, |x|),
statuses equal (float32: except where a vertex point lies within SCHEDULED_NEAR of its law's
domain boundary, where float32 rounding may decide either way; such points are counted).
"""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.codegen import export_c, firmware_tables
from tubempc.codegen.build import run_loop, sizes
from tubempc.codegen.report import default_scenario
from tubempc.tolerances import CODEGEN_SCHEDULED_FLOAT32_TOL, CODEGEN_SCHEDULED_FLOAT64_TOL

from ._codegen_helpers import (
    as_sent,
    assert_fuzz_matches,
    dims_of,
    fuzz_records,
    host_firmware_cache,
    needs,
    oscillator_design,
    run_fuzz,
    sanitized_loop_raw,
)

TOL = {"float32": CODEGEN_SCHEDULED_FLOAT32_TOL, "float64": CODEGEN_SCHEDULED_FLOAT64_TOL}
#: float32 status decisions closer than this (times the law's scale) to the boundary of the law
#: domain P_i are not compared: the region tolerance of the float32 build is 2e-6 times it.
SCHEDULED_NEAR = 1e-5


@pytest.fixture(scope="module")
def cstr(tmp_path_factory):
    from tubempc import load_design
    from tubempc.cases.designs import case_1_2_scheduled_design

    path = case_1_2_scheduled_design().save(tmp_path_factory.mktemp("cstr") / "cstr.json")
    return load_design(path)


@pytest.fixture(scope="module")
def oscillator():
    return oscillator_design()


@pytest.fixture(scope="module")
def designs(cstr, oscillator):
    return {"cstr": cstr, "oscillator": oscillator}


@pytest.fixture(scope="module")
def host_fw(designs, tmp_path_factory):
    """(name, precision) -> (HostFirmware, ExportResult), one folder each."""
    return host_firmware_cache(designs, tmp_path_factory, "sched")


def _convex(rng, V):
    mu = rng.dirichlet(np.ones(V.shape[0]))
    return mu @ V


def _weights(rng, k, J):
    if k % 3 == 2:  # a vertex of the simplex
        return np.eye(J)[rng.integers(J)]
    return rng.dirichlet(np.ones(J))


def _bad_inputs(ny, J):
    lam = np.full(J, 1.0 / J)
    y = np.zeros(ny)
    nan_y, inf_y = y.copy(), y.copy()
    nan_y[0], inf_y[-1] = np.nan, -np.inf
    off = lam * 1.01  # sums to 1.01
    neg = np.eye(J)[0] * (1 + 1e-3)
    neg[-1] = -1e-3  # sums to 1, one weight below -tol
    inf_lam = lam.copy()
    inf_lam[0] = np.inf
    return [(nan_y, lam), (inf_y, lam), (y, off), (y, neg), (y, inf_lam),
            (y, np.zeros(J))]


def test_tables_of_the_scheduled_family(cstr):
    t = firmware_tables(cstr)
    s = cstr.system
    assert t.family == "scheduled-tube" and t.n_stages == cstr.n_stages == 9
    assert t.regions_per_stage == tuple(st.law.n_regions for st in cstr.stages)
    np.testing.assert_array_equal(t.L, cstr.observer_gains)  # per vertex, not per stage
    assert t.L.shape == (s.n_vertices, s.nx, s.ny)
    assert not np.any(t.K)
    # z = (0, u): the composed law F = G_u + K (I - G_x) is the stage law's gain exactly
    from tubempc.codegen.compact import compact_tables

    c = compact_tables(t, "float64")
    regions = [r for st in cstr.stages for r in st.law.solution.regions]
    for r, law in zip(regions, c.region_law, strict=True):
        np.testing.assert_array_equal(c.law_F[law], r.gain)
        np.testing.assert_array_equal(c.law_f[law], r.offset)


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", ["cstr", "oscillator"])
def test_closed_loop_matches_the_python_controller_step_by_step(designs, host_fw, name,
                                                                 precision):
    """The LPV model in closed loop with the Python controller; the C runs beside it on the
    same (y, lam), free running; before every fifth step a bad input is sent to both (the
    sample is then repeated), which must give the safe input and leave the state."""
    d = designs[name]
    fw, _ = host_fw(name, precision)
    s = d.system
    rng = np.random.default_rng(11)
    W, V, E0 = (np.asarray(P.vertices) for P in (s.W, s.V, d.initial_error))
    bad = _bad_inputs(s.ny, s.n_vertices)
    tol = TOL[precision]
    worst = {"u": 0.0, "xhat": 0.0}
    n_bad = n_vertex = 0
    for run in range(3):
        xhat0 = as_sent(_convex(rng, np.asarray(d.stages[0].domain.vertices)), precision)
        x = xhat0 + _convex(rng, E0)
        ctrl = d.controller(xhat0)
        fw.reset(xhat0)
        for k in range(60):
            lam = as_sent(_weights(rng, k, s.n_vertices), precision)
            lam = lam / lam.sum()
            n_vertex += int(lam.max() == 1.0)
            y = as_sent(np.tensordot(lam, s.C, axes=1) @ x + _convex(rng, V), precision)
            if k % 5 == 4:
                yb, lb = bad[(k // 5 + run) % len(bad)]
                before = (fw.xhat, fw.stage)
                u_py = ctrl.step(yb, lb)
                u_c, st_c = fw.step(yb, lb)
                assert st_c == ctrl.last.status == "bad_input", (name, run, k, yb, lb)
                np.testing.assert_array_equal(u_c, d.safe_input)
                np.testing.assert_array_equal(u_py, d.safe_input)
                np.testing.assert_array_equal(fw.xhat, before[0])
                assert fw.stage == before[1] == ctrl.stage
                n_bad += 1
            u_py = ctrl.step(y, lam)
            u_c, st_c = fw.step(y, lam)
            scale = max(1.0, float(np.abs(ctrl.xhat).max()))
            assert st_c == ctrl.last.status == "ok", (name, run, k, st_c, ctrl.last.status)
            assert fw.stage == ctrl.stage == min(k + 2, d.n_stages)
            worst["u"] = max(worst["u"], float(np.abs(u_c - u_py).max()) / scale)
            worst["xhat"] = max(worst["xhat"], float(np.abs(fw.xhat - ctrl.xhat).max()) / scale)
            assert worst["u"] <= tol and worst["xhat"] <= tol, (name, run, k, worst)
            x = np.tensordot(lam, s.A, axes=1) @ x + s.B[0] @ u_py + _convex(rng, W)
    print(f"{name} {precision}: max |du| {worst['u']:.2e}, max |dxhat| {worst['xhat']:.2e} "
          f"(tolerance {tol:.0e}), {n_bad} bad inputs, {n_vertex} vertex weights")
    assert n_bad == 3 * 12 and n_vertex >= 3 * 20
    if precision == "float32":  # the C is float32, not a copy of the float64 Python
        assert worst["u"] > 0.0


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", ["cstr", "oscillator"])
def test_stage_map_matches_peek_inside_and_outside_the_sets(designs, host_fw, name, precision):
    """tmpc_act against ScheduledController.peek at random stages, estimates (a box 1.5 times
    D_1's, so many are infeasible), outputs and weights."""
    from tubempc.scheduled import ScheduledController

    d = designs[name]
    fw, _ = host_fw(name, precision)
    s = d.system
    rng = np.random.default_rng(5)
    V1 = np.asarray(d.stages[0].domain.vertices)
    lo, hi = V1.min(0), V1.max(0)
    mid, half = (lo + hi) / 2, 0.75 * (hi - lo)
    count = {"ok": 0, "infeasible": 0, "near": 0}
    tol = TOL[precision]
    for n in range(1500):
        stage = int(rng.integers(1, d.n_stages + 1))
        xhat = as_sent(mid + rng.uniform(-half, half), precision)
        y = as_sent(np.tensordot(np.full(s.n_vertices, 1 / s.n_vertices), s.C, axes=1) @ xhat
                     + rng.normal(0, 0.02, s.ny), precision)
        lam = as_sent(_weights(rng, n, s.n_vertices), precision)
        lam = lam / lam.sum()
        ctrl = ScheduledController(d, xhat, stage)
        u_py, xn_py, st_py = ctrl.peek(y, lam)
        u_c, xn_c, st_c = fw.act(stage, xhat, y, lam)
        if st_c != st_py:
            # only float32 and only where a vertex point is at the boundary of the law domain
            assert precision == "float32", (name, n, stage, xhat, st_c, st_py)
            nu = y - np.tensordot(lam, s.C, axes=1) @ xhat
            pts = np.asarray(s.A) @ xhat + d.observer_gains @ nu
            An, bn = d.stages[stage - 1].law_domain.normalised
            scale = max(1.0, float(np.abs(bn).max()))
            margin = np.min(bn[None, :] - pts @ An.T, axis=1)
            assert np.min(np.abs(margin)) <= SCHEDULED_NEAR * scale, (name, n, margin)
            count["near"] += 1
            continue
        count[st_py] += 1
        scale = max(1.0, float(np.abs(xhat).max()))
        assert np.abs(u_c - u_py).max() <= tol * scale, (name, n, u_c, u_py)
        assert np.abs(xn_c - xn_py).max() <= tol * scale, (name, n, xn_c, xn_py)
    print(f"{name} {precision}: {count}")
    assert count["ok"] > 200 and count["infeasible"] > 200 and count["near"] <= 5
    # bad stage numbers and bad values: the safe input, the estimate unchanged
    xhat = mid
    for stage, (y, lam) in [(0, (np.zeros(s.ny), np.full(s.n_vertices, 1 / s.n_vertices))),
                            (d.n_stages + 1, (np.zeros(s.ny),
                                              np.full(s.n_vertices, 1 / s.n_vertices))),
                            *[(1, b) for b in _bad_inputs(s.ny, s.n_vertices)]]:
        u_c, xn_c, st_c = fw.act(stage, xhat, y, lam)
        assert st_c == "bad_input", (stage, y, lam)
        np.testing.assert_array_equal(u_c, d.safe_input)
        np.testing.assert_allclose(xn_c, xhat, rtol=0, atol=1e-7 * scale)


def test_c_law_matches_the_online_qp(oscillator, host_fw):
    """kappa_i of the C build (tmpc_law, float64) at random points of every P_i against daqp's
    answer of the stage QP (the design's own mpQP data), on the system not in the repo."""
    fw, _ = host_fw("oscillator", "float64")
    rng = np.random.default_rng(2)
    n = 0
    for st in oscillator.stages:
        P = st.law_domain
        pts = P.sample(200, rng)
        U, status, _ = fw.law_many(st.index, pts)
        problem = st.law.solution.problem
        for p, u, code in zip(pts, U, status, strict=True):
            z, _ = problem.online_qp(p)
            assert z is not None and code == 0, (st.index, p)
            assert np.abs(u - z[:u.size]).max() <= 1e-6, (st.index, p, u, z)
            n += 1
    assert n == 200 * oscillator.n_stages


def test_export_names_the_family_in_the_header_and_readme(cstr, tmp_path):
    res = export_c(cstr, tmp_path / "fw", precision="float32")
    head = (tmp_path / "fw" / "tubempc.h").read_text()
    assert "family scheduled-tube" in head and "#define TMPC_FAMILY_SCHEDULED 1" in head
    assert "int tmpc_act(" in head and "#define TMPC_NV 4" in head
    assert res.tables.family == "scheduled-tube"
    assert "scheduled-tube" in (tmp_path / "fw" / "README.md").read_text()


# -------------------------------------------------------------------- embedded targets

def _python_replay(d, run, xhat0):
    """Feed the target's (y, lam) to the Python controller, free running from xhat0."""
    ctrl = d.controller(np.asarray(xhat0, float))
    du = dx = 0.0
    for k in range(len(run.raw)):
        u = ctrl.step(run.y[k], run.lam[k] / run.lam[k].sum())
        assert ctrl.last.status == {0: "ok", 1: "infeasible", 2: "bad_input"}[run.status[k]]
        assert ctrl.stage == min(int(run.stage[k]) + 1, d.n_stages)
        scale = max(1.0, float(np.abs(ctrl.xhat).max()))
        du = max(du, float(np.abs(u - run.u[k]).max()) / scale)
        dx = max(dx, float(np.abs(ctrl.xhat - run.xhat_next[k]).max()) / scale)
    return du, dx


@pytest.fixture(scope="module")
def avr_export(cstr, tmp_path_factory):
    return export_c(cstr, tmp_path_factory.mktemp("sched_avr"), target="avr",
                    precision="float32", scenario=default_scenario(cstr, steps=100))


@pytest.mark.embedded
def test_avr_build_fits_the_atmega328p(avr_export):
    needs("avr")
    run_loop(avr_export.outdir, "avr", dims_of(avr_export))  # builds it
    sz = sizes(avr_export.outdir, "avr")
    print(f"scheduled case 1.2 on the ATmega328P (layout {avr_export.compact.layout}): flash "
          f"{sz.flash} B (tables {sz.tables} B, step {sz.code} B), static RAM {sz.ram} B, "
          f"stack <= {sz.stack} B")
    assert 0 < sz.tables < sz.flash < 32 * 1024  # ATmega328P flash: 32 KB
    assert sz.ram + sz.stack < 2 * 1024  # and 2 KB of RAM
    assert sz.ram < 256  # PROGMEM: A_j, C_j, L_j and the law tables are not copied to RAM


@pytest.mark.embedded
def test_simavr_loop_matches_host_and_python(cstr, avr_export):
    needs("avr")
    needs("host")
    dims = dims_of(avr_export)
    host = run_loop(avr_export.outdir, "host", dims)
    run = run_loop(avr_export.outdir, "avr", dims)
    assert run.raw == host.raw  # every bit of every step
    assert len(run.raw) == 100 and np.all(run.status == 0)
    assert list(run.stage[:9]) == list(range(1, 10)) and np.all(run.stage[8:] == 9)
    du, dx = _python_replay(cstr, run, avr_export.scenario.xhat0)
    print(f"simavr: {np.median(run.per_step):.0f} cycles per step (median), max "
          f"{run.per_step.max():.0f}; vs Python |du| {du:.1e}, |dxhat| {dx:.1e}")
    assert du <= CODEGEN_SCHEDULED_FLOAT32_TOL and dx <= CODEGEN_SCHEDULED_FLOAT32_TOL
    assert np.all(run.per_step > 1000)


@pytest.mark.embedded
def test_qemu_cortex_m4_loop_matches_host_and_python(oscillator, tmp_path):
    needs("cortex-m4")
    needs("host")
    res = export_c(oscillator, tmp_path / "fw", target="cortex-m4", precision="float32",
                   scenario=default_scenario(oscillator, steps=80))
    dims = dims_of(res)
    host = run_loop(res.outdir, "host", dims)
    run = run_loop(res.outdir, "cortex-m4", dims)
    assert run.raw == host.raw and len(run.raw) == 80 and np.all(run.status == 0)
    du, dx = _python_replay(oscillator, run, res.scenario.xhat0)
    print(f"QEMU mps2-an386: {np.median(run.per_step):.0f} instructions per step (median); "
          f"vs Python |du| {du:.1e}, |dxhat| {dx:.1e}")
    assert du <= CODEGEN_SCHEDULED_FLOAT32_TOL and dx <= CODEGEN_SCHEDULED_FLOAT32_TOL
    assert np.all(run.per_step > 100)


def test_codegen_command_reads_a_scheduled_design_and_reports_family_and_regions(
        cstr, tmp_path, capsys):
    """`tubempc codegen DESIGN --report --json` on a scheduled design file (the top-level
    command, dispatched on the recorded kind)."""
    import json

    from tubempc.cli import main

    needs("host")
    path = cstr.save(tmp_path / "d" / "design.json")
    target = "host" if missing_avr() else "avr"
    assert main(["codegen", str(path), "--out", str(tmp_path / "fw"), "--target", target,
                 "--steps", "30", "--report", "--json"]) == 0
    first, rest = capsys.readouterr().out.split("\n", 1)
    n_regions = sum(st.law.n_regions for st in cstr.stages)
    assert "scheduled-tube" in first and f"{n_regions} regions" in first
    reports = json.loads(rest)
    for r in reports:
        assert r["family"] == "scheduled-tube"
        assert r["regions_per_stage"] == [st.law.n_regions for st in cstr.stages]
        assert r["statuses"] == {"ok": 30}
    if target == "avr":
        avr = reports[1]
        assert avr["matches_host"] and 0 < avr["flash_bytes"] < 32 * 1024
        assert 0 < avr["ram_bytes"] < 2048


def missing_avr() -> bool:
    from tubempc.codegen.build import missing_tools

    return bool(missing_tools("avr"))


@pytest.mark.parametrize("name", ["cstr", "oscillator"])
def test_sanitized_builds_agree_with_the_ctypes_build(designs, host_fw, name):
    """ASan + UBSan: the fuzz driver (random bytes, NaN/Inf/huge values and valid inputs) and
    the closed loop of the scheduled step, bit for bit against the optimised builds."""
    from tubempc.codegen.build import build

    needs("sanitize")
    d = designs[name]
    s = d.system
    fw, res = host_fw(name, "float32")
    bdir = build(res.outdir, "sanitize")
    mid = np.asarray(d.stages[0].domain.vertices).mean(0)
    y_ok = np.tensordot(np.full(s.n_vertices, 1 / s.n_vertices), s.C, axes=1) @ mid
    recs = fuzz_records(np.random.default_rng(23), 2000, s.ny, s.n_vertices,
                        lambda rng, n: y_ok + rng.normal(0, 0.01, (n, s.ny)))
    lines = run_fuzz(bdir, recs)
    fw.reset(np.zeros(s.nx))
    assert assert_fuzz_matches(fw, recs, lines, fw.step, s.ny, np.float32) >= {0, 2}
    host = run_loop(res.outdir, "host", (s.nx, s.nu, s.ny, s.n_vertices))
    assert sanitized_loop_raw(bdir) == host.raw


def test_the_report_states_family_flash_ram_and_regions_per_stage():
    from tubempc.codegen.report import TargetReport, format_report

    per = (7, 6, 5)
    reports = [TargetReport("host", True, unit="ns", per_step_median=250.0,
                            family="scheduled-tube", regions_per_stage=per),
               TargetReport("avr", True, flash_bytes=6832, ram_bytes=38, stack_bytes=180,
                            unit="cycles", per_step_median=88000.0, per_step_max=95000.0,
                            us_at_16mhz_max=5937.5, matches_host=True,
                            family="scheduled-tube", regions_per_stage=per)]
    text = format_report(reports)
    assert "family scheduled-tube: 3 stages, 18 regions, regions per stage [7, 6, 5]" in text
    avr = text.splitlines()[-1].split()
    assert avr[:4] == ["avr", "6832", "38", "180"] and avr[-1] == "yes"
