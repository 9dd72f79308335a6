"""Case 3, grade transition (issue 17): the certified tracking design of the bed over
70 -> 76 -> 64 -> 70 C on the nonlinear twin (tubempc.cases.case_3_transition)."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.cases import case_3_transition as ct
from tubempc.cases import designs_transition as dt
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants.bed_feedforward import feedforward_residual
from tubempc.sets import Polytope
from tubempc.sim.result import SimulationResult
from tubempc.tolerances import CERTIFICATE_MARGIN


@pytest.fixture(scope="module")
def model():
    return dt.transition_model()


@pytest.fixture(scope="module")
def design(model):
    return dt.transition_design(model=model)


@pytest.fixture(scope="module")
def corner_runs(design, model):
    """The joint corners (the largest offsets of the table), a k_p corner and the adversary."""
    out = {}
    for label, scen, f0 in ct.scenarios(model):
        if label in ("k_p, dH x1.2", "k_p, dH x0.8", "k_p x1.2"):
            out[label] = ct.run(design, model, scen, f0)[0]
    out["adversarial"] = ct.run(design, model, "adversarial", (1.0, 1.0))[0]
    return out


def test_certificate_holds_with_positive_margins(design, model):
    names = [c.name for c in design.certificate]
    assert {"E0", "E2", "C2", "T1-X", "T1-U", "F1-inv", "TR-inv", "TR-0", "TR-X", "TR-U",
            "TR-SS"} <= set(names)
    assert names.count("TR-SS") == names.count("C2") == 4  # every corner of the k_p, dH box
    rows = ct.certificate_rows(design, dt.residual_margin(design.system, model))
    assert min(m for _, _, m in rows) >= CERTIFICATE_MARGIN, min(rows, key=lambda r: r[2])
    # every grade is an admissible steady state: theta_s(r) = r over the whole range
    lo, hi = design.theta_set.bounding_box()
    assert lo[0] < -6.0 and hi[0] > 6.0
    for r in (-6.0, 0.0, 6.0):
        assert design.closest_admissible([r])[0] == pytest.approx(r, abs=1e-7)
    # X covers the grades with the certified band around them
    band = ct.certified_tube(design)
    assert -6.0 + band[0] > -10.0 and 6.0 + band[1] < 10.0


def test_residual_proof_encloses_the_twin_on_the_enlarged_box(model):
    """The proven bound (what W holds) against sampled residuals of the twin's RK4 map over
    X x U x the parameter box: a bound that does not enclose a sample is wrong."""
    res = dt.transition_residual(model)
    p = dt.TRANSITION
    rng = np.random.default_rng(5)
    n = 3000
    xb = np.asarray(p["x_box"])
    lo, hi = p["u_range"]
    x = rng.uniform(-xb, xb, size=(n, 2))
    u = rng.uniform(lo - p["inlet_K"], hi + p["inlet_K"], size=n)
    th = rng.uniform(model.box.lower, model.box.upper, size=(n, 2))
    r = feedforward_residual(model, th, x, u)
    assert np.all(r >= res.lb) and np.all(r <= res.ub)
    # and it is larger than case 3's (T up to +0.25 K on |x_T| <= 6): the enlarged box matters
    assert r[:, 1].max() > 0.3


def test_a_W_short_of_the_proven_residual_is_refused(model):
    """W built from 90 % of the proven bound (e.g. a bound proven over a smaller box): the
    design is refused naming W-residual, before any tube is computed."""
    res = dt.transition_residual(model)
    w_in = np.max(np.abs(model.B[:, :, 0]), axis=0) * dt.TRANSITION["inlet_K"]
    short = dt.transition_system(model, W=Polytope.box(0.9 * res.lb - w_in, 0.9 * res.ub + w_in))
    with pytest.raises(InfeasibleDesignError) as err:
        dt.transition_design(model=model, system=short)
    assert err.value.condition == "W-residual" and err.value.margin < -0.01


@pytest.mark.slow
def test_a_spread_outside_the_certified_box_is_refused():
    """k_p and dH within +-30 % (not +-20 %): the residual grows, the vertex models spread,
    and the tubes no longer fit the input (T1: Ubar empty, by -0.67 K when measured): a
    refusal, never a design that certifies less than it claims. About 2 min (a new proof)."""
    with pytest.raises(InfeasibleDesignError) as err:
        dt.transition_design(spread=0.3)
    assert err.value.condition in ("T1", "C2", "TR-SS", "TR-X", "TR-U")
    assert err.value.margin is not None and err.value.margin < 0


def test_unknown_parameters_and_bad_inputs_are_refused(model):
    with pytest.raises(DimensionError, match="unknown transition parameter"):
        dt.transition_system(model, u_box=12.0)
    with pytest.raises(DimensionError, match="u_range"):
        dt.transition_system(model, u_range=(1.0, 10.0))
    with pytest.raises(DimensionError, match="segments"):
        ct.reference_signal(((70.0, 0),))


def test_twin_transition_has_no_violation_and_stays_in_the_certified_tube(design, model,
                                                                          corner_runs):
    lo, hi = ct.certified_tube(design)
    r = ct.reference_signal()[:, 0]
    for label, res in corner_runs.items():
        assert isinstance(res, SimulationResult) and res.stop_reason is None
        assert sum(res.violations().values()) == 0, (label, res.violations())
        rows = ct.segment_summaries(design, model, label, res)
        assert len(rows) == len(ct.SEGMENTS)
        assert sum(row.violations for row in rows) == 0, label
        assert min(row.physical_margin_K for row in rows) > 0.0
        # the certified tube: T_k - xbar_0,k in (Sb + St) along T at every sample
        dev = res.x[:-1, 1] - res.xbar[:, 1]
        assert np.all(dev >= lo - 1e-9) and np.all(dev <= hi + 1e-9), label
        # each grade reached: T at the end of every segment in r + the certified band
        ends = np.cumsum([n for _, n in ct.SEGMENTS]) - 1
        err = res.x[ends, 1] - r[ends]
        assert np.all(err >= lo) and np.all(err <= hi), (label, err)
        # in fact much closer (the table's offsets): within 0.6 K of every grade
        assert np.all(np.abs(err) < 0.6), (label, err)


def test_settling_and_overshoot_on_a_made_up_first_order_response():
    """The table's definitions on a system not in the repository: a first-order lag
    T+ = 0.6 T + 0.4 r with a 0.3-K bias from the 3rd sample after a jump of +6 K."""
    steps = 30
    r = np.full(steps, 6.0)
    T = np.zeros(steps)
    for k in range(1, steps):
        T[k] = 0.6 * T[k - 1] + 0.4 * r[k - 1] + (0.3 if k >= 3 else 0.0) * 0.4
    err = T - 6.0
    # within [-1, 1]: |err| = 6 * 0.6^k until the bias; first k with |err| <= 1 for good
    k_in = int(np.flatnonzero(np.abs(err) > 1.0)[-1]) + 1
    assert ct._settling(err, -1.0, 1.0, 1.0) == k_in
    assert np.isnan(ct._settling(err, -0.1, 0.1, 1.0))  # the bias (0.3 K) stays outside
    assert ct._settling(err, -10.0, 10.0, 2.0) == 0.0


def test_explicit_law_matches_the_online_qp(design, corner_runs):
    law = design.stages[0].law
    rep = law.solution.verify(400, rng=3, lp_check=False)
    assert rep.n_feasible > 100 and rep.misses == 0 and rep.false_positives == 0, rep
    assert rep.max_error_z <= 1e-6
    # at estimates of the closed loop, with every grade as the reference
    p = design.stage_problem(1)
    xhat = corner_runs["adversarial"].xhat[::25]
    for x in xhat:
        for ref in (-6.0, 0.0, 6.0):
            z, _ = p.online_qp(np.r_[x, ref])
            out = law.evaluate(np.r_[x, ref])
            assert z is not None and out is not None
            assert np.max(np.abs(z[:2] - out[:2])) < 1e-6 and abs(z[-1] - out[-1]) < 1e-6


@pytest.mark.slow
def test_a_narrower_parameter_box_not_in_the_repository_certifies_and_holds():
    """k_p, dH within +-10 % (a bed the repository does not design for): a new proof, a new
    certificate (every grade admissible), and the twin at its corners with 0 violations."""
    from tubempc.cases.case_3 import BedScenario

    m = dt.transition_model(0.1)
    d = dt.transition_design(model=m, spread=0.1)
    assert min(c.margin for c in d.certificate) >= CERTIFICATE_MARGIN
    lo, hi = d.theta_set.bounding_box()
    assert lo[0] < -6.0 and hi[0] > 6.0
    band = ct.certified_tube(d)
    for fk, fh in ((0.9, 0.9), (1.1, 1.1), (1.1, 0.9)):
        scen = BedScenario(m, fk, fh, dt.TRANSITION["inlet_K"], dt.TRANSITION["noise_K"])
        res, _ = ct.run(d, m, scen, (fk, fh))
        assert sum(res.violations().values()) == 0 and bool(res.x_in_X[-1])
        dev = res.x[:-1, 1] - res.xbar[:, 1]
        assert np.all(dev >= band[0] - 1e-9) and np.all(dev <= band[1] + 1e-9)


@pytest.mark.slow
def test_reproduce_command_writes_the_figure_table_and_design(tmp_path, capsys):
    from tubempc.cli import main

    out = tmp_path / "transition"
    assert main(["reproduce", "case-3-transition", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "claim (certified)" in text and "0 violations" in text
    for name in ("fig-case-3-transition.png", "table-case-3-transition.csv",
                 "table-case-3-transition.md", "design.json", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    import csv
    import json

    rows = list(csv.DictReader(open(out / "table-case-3-transition.csv")))
    assert len(rows) == 7 * len(ct.SEGMENTS)  # six corners and the adversary
    assert all(int(r["violations"]) == 0 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["random_violations"] == 0 and summary["random_steps"] > 0
    assert min(c["margin"] for c in summary["certificate"]) >= CERTIFICATE_MARGIN


@pytest.mark.embedded
def test_transition_firmware_fits_the_atmega328p(design, tmp_path):
    from tubempc.codegen import export_c
    from tubempc.codegen.build import missing_tools, run_loop, sizes
    from tubempc.codegen.report import default_scenario

    if missing_tools("avr"):
        pytest.skip(f"avr toolchain missing ({', '.join(missing_tools('avr'))}): run "
                    "`make toolchains`")
    res = export_c(design, tmp_path / "fw", target="avr", precision="float32",
                   scenario=default_scenario(design, steps=60))
    t = res.tables
    loop = run_loop(res.outdir, "avr", (t.nx, t.nu, t.ny, t.nv))
    sz = sizes(res.outdir, "avr")
    print(f"transition firmware: {t.n_regions} regions, flash {sz.flash} B (tables "
          f"{sz.tables}, step {sz.code}), RAM {sz.ram} + stack {sz.stack} B, cycles per step "
          f"median {np.median(loop.per_step):.0f}, max {loop.per_step.max():.0f}")
    assert np.all(loop.status == 0)
    assert 0 < sz.tables < sz.flash < 32 * 1024  # ATmega328P: 32 KB of flash
    assert sz.ram + sz.stack < 2 * 1024
    # cycle counts from simavr are exact: the worst step within 1 % of the 60-s sample at 16 MHz
    assert 0 < loop.per_step.max() < 0.01 * 60.0 * 16e6
