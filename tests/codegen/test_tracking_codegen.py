"""C firmware of the tracking family (issue 17) against tubempc.tracking.TrackingController.

Two designs: case 1.1 tracking (reference on x1 over [-30, 3], 5 stages, ~1450 regions in
(xhat, r)), saved and read back through :func:`tubempc.load_design` as the command line does,
and a design that is not in the repository: a damped oscillator with an uncertain coupling
entry and ONE measured output (the tracked output is y), 3 stages. Case 1.1 fits the
ATmega328P only in layout "lattice" (its size, simavr run and Python replay are tested; layout
"domain" needs ~53 KB); the other simavr runs use a third, smaller design not in the
repository (:func:`small_tracking`). The host build is called through
ctypes; the embedded runs skip, naming `make toolchains`, where a toolchain is missing.

Comparison rule: one step from the same state (the C state is set to the Python controller's
before every step: the controller's own dynamics with y given are not stable, so free-running
copies drift apart from rounding alone), |du| and |dxhat+| <= CODEGEN_TRACKING_TOL[precision]
* max(1, |(xhat, r)|), statuses equal (float32: except where (xhat, r) lies within NEAR of the
law's domain boundary, counted).
"""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.codegen import export_c, firmware_tables
from tubempc.codegen.build import run_loop, sizes
from tubempc.codegen.emit import LoopScenario
from tubempc.codegen.report import default_scenario
from tubempc.errors import CodegenError
from tubempc.tolerances import (
    CODEGEN_TRACKING_FLOAT32_TOL,
    CODEGEN_TRACKING_FLOAT64_TOL,
    CODEGEN_TRACKING_QP_TOL,
)

from ._codegen_helpers import (
    as_sent,
    assert_fuzz_matches,
    dims_of,
    fuzz_records,
    host_firmware_cache,
    needs,
    run_fuzz,
    sanitized_loop_raw,
    small_tracking,
)

TOL = {"float32": CODEGEN_TRACKING_FLOAT32_TOL, "float64": CODEGEN_TRACKING_FLOAT64_TOL}
#: float32 status decisions closer than this (times the law's scale) to the law domain's
#: boundary are not compared: the float32 region tolerance is 2e-6 times the scale.
NEAR = 1e-5


@pytest.fixture(scope="module")
def case11(tmp_path_factory):
    from tubempc import load_design
    from tubempc.cases.case_1_1_tracking import build

    path = build().save(tmp_path_factory.mktemp("track11") / "tracking.json")
    return load_design(path)


def oscillator_tracking():
    """Not in the repository: x+ = [[0.75, 0.2], [-0.05 + d, 0.85]] x + [0.1; 1] u + w,
    d in {-0.03, 0.03}, y = x1 + v (one output, tracked), references in [-6, 6] (the admissible
    steady states end near +-2: most of the range is unreachable)."""
    from scipy.signal import place_poles

    from tubempc.sets import Polytope
    from tubempc.synthesis import dlqr
    from tubempc.systems import LPVSystem
    from tubempc.tracking import TrackingTubeMPC
    from tubempc.tubes import design_tubes

    A = [np.array([[0.75, 0.2], [-0.05 + d, 0.85]]) for d in (-0.03, 0.03)]
    s = LPVSystem(A, np.array([[0.1], [1.0]]), [np.array([[1.0, 0.0]])] * 2,
                  X=Polytope.box([-8.0, -8.0], [8.0, 8.0]), U=Polytope.box([-3.0], [3.0]),
                  W=Polytope.box([-0.02, -0.02], [0.02, 0.02]), V=Polytope.box([-0.01], [0.01]))
    K = -np.asarray(dlqr(s.A_nominal, s.B_nominal, np.eye(2), np.array([[0.1]]))[0])
    L = place_poles(s.A_nominal.T, s.C_nominal.T, [0.3, 0.4]).gain_matrix.T
    tubes = design_tubes(s, np.eye(2), [[0.1]], 3, Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                         observer_gains=[b * L for b in (0.6, 0.8, 1.0)],
                         feedback_gains=K.reshape(1, 2), region_sizes=[0.5] * 3, horizon=4)
    return TrackingTubeMPC.design(s, np.eye(2), [[0.1]],
                                  reference_range=Polytope.box([-6.0], [6.0]),
                                  offset_weight=[[5.0]], tubes=tubes, horizon=4)


@pytest.fixture(scope="module")
def oscillator():
    return oscillator_tracking()


@pytest.fixture(scope="module")
def small():
    return small_tracking()


@pytest.fixture(scope="module")
def designs(case11, oscillator):
    return {"case11": case11, "oscillator": oscillator}


@pytest.fixture(scope="module")
def host_fw(designs, tmp_path_factory):
    """(name, precision) -> (HostFirmware, ExportResult), one folder each."""
    return host_firmware_cache(designs, tmp_path_factory, "track")


def _levels(d):
    """Reference levels: the range's middle, its ends (unreachable in both designs), the
    closest admissible steady state's output and a point between."""
    V = np.asarray(d.reference_range.vertices, dtype=float)
    lo, hi = V.min(0), V.max(0)
    top = d.steady.G @ d.closest_admissible(hi)
    return [(lo + hi) / 2, hi, lo, top, 0.3 * lo + 0.7 * hi, (lo + hi) / 2]


def _bad(d):
    """(y, lam, r) triples the controller must refuse: NaN/Inf y, lam off the simplex, NaN r,
    r just outside the range at either end."""
    s = d.system
    J, ny = s.n_vertices, s.ny
    lam, y = np.full(J, 1.0 / J), np.zeros(ny)
    V = np.asarray(d.reference_range.vertices, dtype=float)
    lo, hi = V.min(0), V.max(0)
    r = (lo + hi) / 2
    nan_y, inf_y = y.copy(), y.copy()
    nan_y[0], inf_y[-1] = np.nan, -np.inf
    off = lam * 1.01
    neg = np.eye(J)[0] * (1 + 1e-3)
    neg[-1] = -1e-3
    width = float(np.max(hi - lo))
    return [(nan_y, lam, r), (inf_y, lam, r), (y, off, r), (y, neg, r),
            (y, lam, np.full_like(r, np.nan)), (y, lam, np.full_like(r, np.inf)),
            (y, lam, hi + 1e-3 * width), (y, lam, lo - 0.5 * width)]


def test_tables_of_the_tracking_family(case11):
    from tubempc.codegen.compact import compact_tables

    t = firmware_tables(case11)
    s = case11.system
    assert t.family == "tracking-tube" and t.nr == 1 and t.np_ == s.nx + 1 == 3
    assert t.regions_per_stage == tuple(st.law.n_regions for st in case11.stages)
    assert t.node_normals.shape[1] == 3 and t.row_H.shape[1] == 3
    A, b = case11.reference_range.normalised
    np.testing.assert_array_equal(t.ref_A, A)
    np.testing.assert_array_equal(t.ref_b, b)
    assert case11.reference_range.contains(t.ref_default)
    # u = ubar_0 + K_i (xhat - xbar_0) composed: F = G_u + K_i ([I 0] - G_x) on p = (xhat, r)
    c = compact_tables(t, "float64")
    rng = np.random.default_rng(0)
    regions = [(st, r) for st in case11.stages for r in st.law.solution.regions]
    for n in rng.choice(len(regions), 50, replace=False):
        st, reg = regions[n]
        p = np.asarray(reg.vertices).mean(axis=0)
        z = reg.gain @ p + reg.offset
        u = z[s.nx:s.nx + s.nu] + st.K @ (p[:s.nx] - z[:s.nx])
        law = c.region_law[n]
        np.testing.assert_allclose(c.law_F[law] @ p + c.law_f[law], u, rtol=0, atol=1e-12)


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", ["case11", "oscillator"])
def test_closed_loop_with_reference_jumps_matches_the_python_controller(designs, host_fw, name,
                                                                        precision):
    """The LPV model in closed loop with the Python controller under reference jumps (the
    range's ends are unreachable); the C takes each step from the Python state with the same
    (y, lam, r); lam random with a vertex of the simplex every third step; before every
    fifth step a bad input (including references outside the range) goes to both."""
    d = designs[name]
    fw, _ = host_fw(name, precision)
    s = d.system
    rng = np.random.default_rng(17)
    W, V = (np.asarray(P.vertices) for P in (s.W, s.V))
    E0 = np.asarray(d.initial_error.vertices)
    bad, levels = _bad(d), _levels(d)
    tol = TOL[precision]
    worst = {"u": 0.0, "xhat": 0.0}
    n_bad = n_vertex = n_jump = 0
    X1 = np.vstack([np.asarray(r.vertices) for r in d.stages[0].law.solution.regions])
    for run in range(3):
        xhat0 = as_sent(X1[rng.integers(len(X1)), :s.nx] * 0.9
                         + 0.1 * X1[:, :s.nx].mean(0), precision)
        x = xhat0 + rng.dirichlet(np.ones(len(E0))) @ E0
        ctrl = d.controller(xhat0)
        fw.reset(xhat0)
        for k in range(60):
            r = as_sent(levels[(k // 10 + run) % len(levels)], precision)
            n_jump += int(k % 10 == 0)
            lam = rng.dirichlet(np.ones(s.n_vertices)) if k % 3 else \
                np.eye(s.n_vertices)[rng.integers(s.n_vertices)]
            lam = as_sent(lam, precision)
            lam = lam / lam.sum()
            n_vertex += int(lam.max() == 1.0)
            y = as_sent(np.tensordot(lam, s.C, axes=1) @ x
                         + rng.dirichlet(np.ones(len(V))) @ V, precision)
            fw.set_state(ctrl.xhat, ctrl.stage)
            if k % 5 == 4:
                yb, lb, rb = bad[(k // 5 + run) % len(bad)]
                before = fw.xhat
                u_py = ctrl.step(yb, lb, rb)
                u_c, st_c = fw.step_ref(yb, lb, rb)
                assert st_c == ctrl.last.status == "bad_input", (name, run, k, yb, lb, rb)
                np.testing.assert_array_equal(u_c, d.safe_input)
                np.testing.assert_array_equal(u_py, d.safe_input)
                np.testing.assert_array_equal(fw.xhat, before)
                assert fw.stage == ctrl.stage
                n_bad += 1
            p = np.concatenate([ctrl.xhat, r])
            u_py = ctrl.step(y, lam, r)
            u_c, st_c = fw.step_ref(y, lam, r)
            assert st_c == ctrl.last.status == "ok", (name, run, k, st_c, ctrl.last.status)
            assert fw.stage == ctrl.stage == min(k + 2, d.n_stages)
            scale = max(1.0, float(np.abs(p).max()))
            worst["u"] = max(worst["u"], float(np.abs(u_c - u_py).max()) / scale)
            worst["xhat"] = max(worst["xhat"], float(np.abs(fw.xhat - ctrl.xhat).max()) / scale)
            assert worst["u"] <= tol and worst["xhat"] <= tol, (name, run, k, worst)
            x = (np.tensordot(lam, s.A, axes=1) @ x + np.tensordot(lam, s.B, axes=1) @ u_py
                 + rng.dirichlet(np.ones(len(W))) @ W)
    print(f"{name} {precision}: max |du| {worst['u']:.2e}, max |dxhat| {worst['xhat']:.2e} "
          f"(tolerance {tol:.0e}), {n_bad} bad inputs, {n_vertex} vertex weights, "
          f"{n_jump} reference segments")
    assert n_bad == 3 * 12 and n_vertex >= 3 * 20
    if precision == "float32":  # the C is float32, not a copy of the float64 Python
        assert worst["u"] > 0.0


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", ["case11", "oscillator"])
def test_single_steps_inside_and_outside_the_domain(designs, host_fw, name, precision):
    """Random stages, estimates in a box 1.5 times the stage-1 law's (many infeasible) and
    references over the range: statuses, u and xhat+ as in Python; an infeasible step gives
    the safe input and still runs the observer."""
    from tubempc.tracking import TrackingController

    d = designs[name]
    fw, _ = host_fw(name, precision)
    s = d.system
    rng = np.random.default_rng(5)
    X1 = np.vstack([np.asarray(r.vertices) for r in d.stages[0].law.solution.regions])
    lo, hi = X1.min(0), X1.max(0)
    mid, half = (lo + hi) / 2, 0.75 * (hi - lo)
    count = {"ok": 0, "infeasible": 0, "near": 0}
    tol = TOL[precision]
    for n in range(1200):
        stage = int(rng.integers(1, d.n_stages + 1))
        p = as_sent(mid + rng.uniform(-half, half), precision)
        p[s.nx:] = np.clip(p[s.nx:], lo[s.nx:], hi[s.nx:])
        xhat, r = p[:s.nx], p[s.nx:]
        lam = as_sent(rng.dirichlet(np.ones(s.n_vertices)), precision)
        lam = lam / lam.sum()
        y = as_sent(np.tensordot(lam, s.C, axes=1) @ xhat + rng.normal(0, 0.02, s.ny),
                     precision)
        ctrl = TrackingController(d, xhat, stage)
        fw.set_state(xhat, stage)
        u_py = ctrl.step(y, lam, r)
        u_c, st_c = fw.step_ref(y, lam, r)
        if st_c != ctrl.last.status:
            assert precision == "float32", (name, n, stage, p, st_c, ctrl.last.status)
            law = d.stages[stage - 1].law.solution
            An = np.vstack([np.asarray(reg.H) for reg in law.regions])
            scale = max(1.0, max(float(np.abs(reg.h).max()) for reg in law.regions))
            gaps = np.concatenate([np.asarray(reg.H) @ p - reg.h for reg in law.regions])
            assert np.min(np.abs(gaps)) <= NEAR * scale, (name, n, An.shape)
            count["near"] += 1
            continue
        count[st_c] += 1
        scale = max(1.0, float(np.abs(p).max()))
        assert np.abs(u_c - u_py).max() <= tol * scale, (name, n, u_c, u_py)
        assert np.abs(fw.xhat - ctrl.xhat).max() <= tol * scale, (name, n)
        if st_c == "infeasible":
            np.testing.assert_array_equal(u_c, d.safe_input)
    print(f"{name} {precision}: {count}")
    assert count["ok"] > 150 and count["infeasible"] > 150 and count["near"] <= 5


@pytest.mark.parametrize("name", ["oscillator", "case11"])
def test_c_law_matches_the_online_qp(designs, host_fw, name):
    """The C law (tmpc_law, float64) at random points (xhat, r) of every stage's domain
    against daqp's answer of the stage QP (on the system not in the repo and case 1.1)."""
    d = designs[name]
    fw, _ = host_fw(name, "float64")
    rng = np.random.default_rng(2)
    s = d.system
    n, worst = 0, 0.0
    for st in d.stages:
        problem = d.stage_problem(st.index)
        V = np.vstack([np.asarray(r.vertices) for r in st.law.solution.regions])
        pts = V[rng.integers(len(V), size=(150, 3))].mean(axis=1)  # inside the convex domain
        U, status, _ = fw.law_many(st.index, pts)
        for p, u, code in zip(pts, U, status, strict=True):
            z, _ = problem.online_qp(p)
            assert z is not None and code == 0, (st.index, p)
            u_qp = z[s.nx:s.nx + s.nu] + st.K @ (p[:s.nx] - z[:s.nx])
            gap = float(np.abs(u - u_qp).max()) / max(1.0, float(np.abs(p).max()))
            assert gap <= CODEGEN_TRACKING_QP_TOL, (st.index, p, u, u_qp)
            worst = max(worst, gap)
            n += 1
    print(f"{name}: C law vs on-line QP at {n} points (xhat, r): max relative gap {worst:.1e}")
    assert n == 150 * d.n_stages


def test_export_names_the_family_and_the_reference_input(case11, tmp_path):
    res = export_c(case11, tmp_path / "fw", precision="float32")
    head = (tmp_path / "fw" / "tubempc.h").read_text()
    assert "family tracking-tube" in head and "#define TMPC_FAMILY_TRACKING 1" in head
    assert "#define TMPC_NR 1" in head and "#define TMPC_NP 3" in head
    assert "int tmpc_step_ref(" in head and "tmpc_real ref[TMPC_NR];" in head
    assert res.tables.family == "tracking-tube"
    assert res.scenario.reference and res.scenario.reference_period >= 1
    assert "tracking-tube" in (tmp_path / "fw" / "README.md").read_text()
    with pytest.raises(CodegenError, match="scenario.reference"):
        export_c(case11, tmp_path / "fw2", scenario=LoopScenario(xhat0=(0.0, 0.0),
                                                                  x0=(0.0, 0.0)))
    with pytest.raises(CodegenError, match="tracking family.s step"):
        from tubempc.codegen.host import HostFirmware

        needs("host")
        s = case11.system
        HostFirmware(res.outdir, (s.nx, s.nu, s.ny, s.n_vertices), "float32").step_ref(
            np.zeros(s.ny), np.full(2, 0.5), np.zeros(1))


# -------------------------------------------------------------------- embedded targets

def _python_replay(d, run, scenario):
    """Each of the target's steps from the target's own previous state in Python (the
    scenario's reference, the target's y and lam); returns the largest relative gaps."""
    from tubempc.tracking import TrackingController

    xhat = np.asarray(scenario.xhat0, float)
    du = dx = 0.0
    for k in range(len(run.raw)):
        r = scenario.reference_at(k).astype(np.float32).astype(float)
        ctrl = TrackingController(d, xhat, int(run.stage[k]))
        u = ctrl.step(run.y[k], run.lam[k] / run.lam[k].sum(), r)  # float32 sums to 1 +- 1e-7
        assert ctrl.last.status == {0: "ok", 1: "infeasible", 2: "bad_input"}[run.status[k]]
        scale = max(1.0, float(np.abs(np.concatenate([xhat, r])).max()))
        du = max(du, float(np.abs(u - run.u[k]).max()) / scale)
        dx = max(dx, float(np.abs(ctrl.xhat - run.xhat_next[k]).max()) / scale)
        xhat = np.asarray(run.xhat_next[k], float)
    return du, dx


@pytest.fixture(scope="module")
def avr_export(small, tmp_path_factory):
    return export_c(small, tmp_path_factory.mktemp("track_avr"), target="avr",
                    precision="float32", scenario=default_scenario(small, steps=100))


def _avr_object_sizes(outdir):
    """text bytes of the step (tubempc.o) and of the tables (tubempc_data.o), compiled with
    the generated Makefile's AVR flags: measurable even where the program does not link."""
    import subprocess

    from tubempc.codegen.build import _berkeley

    objs = ["build/avr/tubempc.o", "build/avr/tubempc_data.o"]
    proc = subprocess.run(["make", "--no-print-directory", *objs], cwd=outdir,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return tuple(_berkeley("avr-size", outdir / o)[0] for o in objs)


@pytest.mark.embedded
def test_case_1_1_tracking_fits_the_atmega328p_in_layout_lattice(case11, tmp_path):
    """Case 1.1 tracking (1,450 regions in (xhat, r), 5 stages) in layout "lattice"
    (tubempc.codegen.lattice): under the ATmega328P's 32 KB; the layout "domain" does not fit
    (53.0 KB, 69.6 KB with the old law tree; measured and printed beside it). The simavr
    loop is bit-identical to the host build and replayed through the Python controller."""
    needs("avr")
    needs("host")
    sc = default_scenario(case11, steps=60)
    dom = export_c(case11, tmp_path / "dom", target="avr", precision="float32", scenario=sc)
    dom_code, dom_tables = _avr_object_sizes(dom.outdir)
    res = export_c(case11, tmp_path / "fw", target="avr", precision="float32", scenario=sc,
                   layout="lattice")
    dims = dims_of(res)
    host = run_loop(res.outdir, "host", dims)
    run = run_loop(res.outdir, "avr", dims)
    sz = sizes(res.outdir, "avr")
    c = res.compact
    print(f"tracking case 1.1 on the ATmega328P: layout lattice ({res.tables.n_regions} "
          f"regions, {len(c.law_f)} laws, {int(c.lat_term_start[-1])} terms, "
          f"{c.lat_bits.size} B of bit sets, {c.n_hyperplanes} domain hyperplanes): flash "
          f"{sz.flash} B (tables {sz.tables} B, step {sz.code} B), RAM {sz.ram} B, stack <= "
          f"{sz.stack} B, {np.median(run.per_step):.0f} / {run.per_step.max():.0f} cycles per "
          f"step (median / max; {run.per_step.max() / 16e3:.1f} ms at 16 MHz); layout domain: "
          f"tables {dom_tables} B + step {dom_code} B = {dom_tables + dom_code} B")
    assert dom_tables + dom_code > 32 * 1024  # what the lattice is for
    assert 0 < sz.tables < sz.flash < 32 * 1024  # ATmega328P flash: 32 KB
    assert sz.ram + sz.stack < 2 * 1024 and sz.ram < 256
    assert run.raw == host.raw and len(run.raw) == 60  # every bit of every step
    du, dx = _python_replay(case11, run, res.scenario)
    assert du <= CODEGEN_TRACKING_FLOAT32_TOL and dx <= CODEGEN_TRACKING_FLOAT32_TOL


@pytest.mark.embedded
def test_avr_build_of_a_small_tracking_design_fits_the_atmega328p(avr_export):
    needs("avr")
    run_loop(avr_export.outdir, "avr", dims_of(avr_export))  # builds it
    sz = sizes(avr_export.outdir, "avr")
    c = avr_export.compact
    print(f"small tracking design on the ATmega328P (layout {c.layout}, "
          f"{avr_export.tables.n_regions} regions, {len(c.law_f)} laws, {c.n_nodes} nodes): "
          f"flash {sz.flash} B (tables {sz.tables} B, step {sz.code} B), static RAM {sz.ram} B, "
          f"stack <= {sz.stack} B")
    assert 0 < sz.tables < sz.flash < 32 * 1024  # ATmega328P flash: 32 KB
    assert sz.ram + sz.stack < 2 * 1024  # and 2 KB of RAM
    assert sz.ram < 256  # PROGMEM: the law tables are not copied to RAM


@pytest.mark.embedded
def test_simavr_loop_with_reference_jumps_matches_host_and_python(small, avr_export):
    needs("avr")
    needs("host")
    dims = dims_of(avr_export)
    host = run_loop(avr_export.outdir, "host", dims)
    run = run_loop(avr_export.outdir, "avr", dims)
    assert run.raw == host.raw  # every bit of every step
    assert len(run.raw) == 100 and np.all(run.status == 0)
    du, dx = _python_replay(small, run, avr_export.scenario)
    print(f"simavr: {np.median(run.per_step):.0f} cycles per step (median), max "
          f"{run.per_step.max():.0f} ({run.per_step.max() / 16e3:.1f} ms at 16 MHz); vs Python "
          f"|du| {du:.1e}, |dxhat| {dx:.1e}")
    assert du <= CODEGEN_TRACKING_FLOAT32_TOL and dx <= CODEGEN_TRACKING_FLOAT32_TOL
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
    du, dx = _python_replay(oscillator, run, res.scenario)
    print(f"QEMU mps2-an386: {np.median(run.per_step):.0f} instructions per step (median); "
          f"vs Python |du| {du:.1e}, |dxhat| {dx:.1e}")
    assert du <= CODEGEN_TRACKING_FLOAT32_TOL and dx <= CODEGEN_TRACKING_FLOAT32_TOL
    assert np.all(run.per_step > 100)


def test_codegen_command_reads_a_tracking_design_and_reports_family_and_regions(
        case11, tmp_path, capsys):
    """`tubempc codegen DESIGN --report --json` on a tracking design file."""
    import json

    from tubempc.cli import main

    needs("host")
    path = case11.save(tmp_path / "d" / "design.json")
    from tubempc.codegen.build import missing_tools

    # case 1.1 tracking does not fit the ATmega328P (see above): the Cortex-M4 build instead
    target = "host" if missing_tools("cortex-m4") else "cortex-m4"
    assert main(["codegen", str(path), "--out", str(tmp_path / "fw"), "--target", target,
                 "--steps", "40", "--report", "--json"]) == 0
    first, rest = capsys.readouterr().out.split("\n", 1)
    n_regions = sum(st.law.n_regions for st in case11.stages)
    assert "tracking-tube" in first and f"{n_regions} regions" in first
    reports = json.loads(rest)
    for r in reports:
        assert r["family"] == "tracking-tube"
        assert r["regions_per_stage"] == [st.law.n_regions for st in case11.stages]
        assert r["statuses"] == {"ok": 40}
    if target != "host":
        m4 = reports[1]
        print(f"case 1.1 tracking on the Cortex-M4: flash {m4['flash_bytes']} B, RAM "
              f"{m4['ram_bytes']} B, {m4['per_step_median']:.0f} instructions per step")
        assert m4["matches_host"] and 0 < m4["flash_bytes"] < 256 * 1024


@pytest.mark.parametrize("name", ["case11", "oscillator"])
def test_sanitized_builds_agree_with_the_ctypes_build(designs, host_fw, name):
    """ASan + UBSan: the fuzz driver (random bytes, NaN/Inf/huge values and valid inputs,
    with the state's reference) and the closed loop with reference jumps, bit for bit
    against the optimised builds."""
    from tubempc.codegen.build import build

    needs("sanitize")
    d = designs[name]
    s = d.system
    fw, res = host_fw(name, "float32")
    bdir = build(res.outdir, "sanitize")
    recs = fuzz_records(np.random.default_rng(23), 2000, s.ny, s.n_vertices,
                        lambda rng, n: rng.normal(0, 0.5, (n, s.ny)))
    lines = run_fuzz(bdir, recs)
    fw.reset(np.zeros(s.nx))
    r0 = np.asarray(res.tables.ref_default, float)  # what tmpc_init holds in the state
    seen = assert_fuzz_matches(fw, recs, lines, lambda y, lam: fw.step_ref(y, lam, r0), s.ny,
                               np.float32)
    assert seen >= {0, 2}
    host = run_loop(res.outdir, "host", dims_of(res))
    assert sanitized_loop_raw(bdir) == host.raw


def test_codegen_command_warns_before_an_avr_image_that_cannot_fit(case11, small, tmp_path,
                                                                    capsys):
    """No toolchain needed: the estimate of the tables is checked at export."""
    from tubempc.cli import main

    path = case11.save(tmp_path / "big" / "design.json")
    assert main(["codegen", str(path), "--out", str(tmp_path / "fw"), "--target", "avr"]) == 0
    err = capsys.readouterr().err
    assert "over the ATmega328P's 32768 B of flash" in err and "1450 regions" in err
    path = small.save(tmp_path / "small" / "design.json")
    assert main(["codegen", str(path), "--out", str(tmp_path / "fw2"), "--target", "avr"]) == 0
    assert "warning" not in capsys.readouterr().err
