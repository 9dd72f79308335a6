"""Issue 13: the scheduled family through the command line.

Case 1.2's scheduled design (tests/data/specs/case_1_2_scheduled.toml, the gains of
CASE_1_2_SCHEDULED) goes spec -> ``design`` -> ``info`` -> ``simulate`` -> ``report`` with the
expected exit codes and contents; bad ``[scheduled]`` keys give exit 2 with one line naming
the key; a scheduled spec for a system that is not in the repository (a 2-state, one-output
LPV model with one (n, p) observer gain) designs, simulates and reports the same way.
"""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
from tests.specs import SPECS, spec_text

from tubempc import load_design
from tubempc.cli import EXIT_INFEASIBLE, EXIT_OK, EXIT_USAGE, main
from tubempc.tolerances import CERTIFICATE_MARGIN

CASE_SPEC = SPECS / "case_1_2_scheduled.toml"
START = ["--x0=-0.3,-1.0"]          # the report's start of case 1.2 (CASE_1_2_SCHEDULED)
CONDITIONS = {"E0", "E1", "E2", "T1-X", "S1", "K-X", "K-U", "F0"}

#: Not in the repository: x+ = A(lam) x + B u + w, y = x1 + v, A_2 unstable, one common
#: observer gain given as an (n, p) matrix, three transient tubes.
OWN_SPEC = """
[system]
A = [[[0.8, 0.3], [0.0, 0.9]], [[0.8, 0.3], [-0.2, 1.1]]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]
X = { lower = [-4, -3], upper = [4, 3] }
U = { lower = [-1], upper = [1] }
W = { lower = [-0.01, -0.01], upper = [0.01, 0.01] }
V = { lower = [-0.01], upper = [0.01] }

[design]
family = "scheduled"
Q = [[1, 0], [0, 1]]
R = [[0.1]]
initial_error = { lower = [-0.05, -0.05], upper = [0.05, 0.05] }

[scheduled]
observer_gains = [[0.8], [0.5]]
transient = 3
"""


def _strict(text: str):
    def bad(token: str):
        raise ValueError(f"non-strict JSON constant {token}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    out = tmp_path_factory.mktemp("scheduled") / "design"
    capture = tmp_path_factory.mktemp("stdout") / "design.txt"
    import contextlib

    with capture.open("w") as fh, contextlib.redirect_stdout(fh):
        assert main(["design", str(CASE_SPEC), "--out", str(out)]) == EXIT_OK
    printed = capture.read_text()
    assert "min certificate margin 2.000e-06" in printed
    assert "scheduled: 9 stages (8 transient, horizon 0), regions [7, 6, 6, 6, 6, 6, 5, 5, 5]" \
        ", D_1 volume 2.757" in printed
    return out / "design.json"


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    root = tmp_path_factory.mktemp("own")
    spec = root / "own.toml"
    spec.write_text(OWN_SPEC)
    assert main(["design", str(spec), "--out", str(root / "design")]) == EXIT_OK
    return root / "design" / "design.json"


def test_the_spec_builds_the_case_design(designed, capsys):
    from tubempc.cases.designs import case_1_2_scheduled_design

    d = load_design(designed)
    ref = case_1_2_scheduled_design()
    assert d.kind == "scheduled-tube" and d.n_stages == ref.n_stages == 9
    assert [s.law.n_regions for s in d.stages] == [s.law.n_regions for s in ref.stages]
    for a, b in zip(d.stages, ref.stages, strict=True):
        assert abs(a.domain.volume - b.domain.volume) <= 1e-9 * b.domain.volume
    np.testing.assert_array_equal(d.observer_gains, ref.observer_gains)
    assert d.min_margin >= CERTIFICATE_MARGIN


def test_info_prints_family_stages_domain_and_certificate(designed, capsys):
    capsys.readouterr()
    assert main(["info", str(designed)]) == EXIT_OK
    text = capsys.readouterr().out
    d = load_design(designed)
    assert "family scheduled" in text and "9 stages = 8 transient + horizon 0" in text
    assert len(re.findall(r"^  stage \d+: law explicit, \d+ regions$", text, re.M)) == 9
    vol = float(re.search(r"D_1 \(the feasible starts xhat0\): volume ([0-9.]+)", text)[1])
    assert vol == pytest.approx(d.stages[0].domain.volume, rel=1e-3)
    assert "ratio to X n/a (X is unbounded)" in text   # the CSTR's X is a half-plane pair
    assert "observer gains: given" in text
    assert "(margin > 0: holds, < 0: violated)" in text
    for name in CONDITIONS:
        assert re.search(rf"^  {re.escape(name)}\s+min margin \d\.\d+e-0\d$", text, re.M), name

    assert main(["info", "--json", str(designed)]) == EXIT_OK
    info = _strict(capsys.readouterr().out)
    assert info["family"] == "scheduled" and info["n_stages"] == 9
    doa = info["domain_of_attraction"]
    assert doa["volume"] == pytest.approx(d.stages[0].domain.volume)
    assert doa["ratio_to_X"] is None and doa["X_bounded"] is False
    assert doa["ratio_to_tightened"] == pytest.approx(
        d.stages[0].domain.volume / d.state_region.volume)
    cert = info["certificate"]
    assert set(cert["min_margin_by_condition"]) == CONDITIONS
    assert cert["min_margin"] == pytest.approx(d.min_margin)
    assert cert["min_margin"] >= CERTIFICATE_MARGIN
    assert cert["margin_convention"].startswith("margin > 0: the condition holds")


@pytest.mark.parametrize("scenario", ["random", "vertex", "adversarial"])
def test_simulate_writes_the_three_outputs_and_every_condition_holds(designed, tmp_path,
                                                                     scenario, capsys):
    out = tmp_path / scenario
    code = main(["simulate", str(designed), *START, "--steps", "40", "--scenario", scenario,
                 "--seed", "3", "--out", str(out)])
    assert code == EXIT_OK, capsys.readouterr().err
    s = _strict((out / "summary.json").read_text())
    assert s["kind"] == "scheduled-tube" and s["family"] == "scheduled"
    assert s["steps"] == 40 and s["all_hold"] is True
    assert all(v == 0 for v in s["violations"].values())
    assert s["start_margin"] > 0 and s["nominal_cost"] is None
    assert s["conditions"]["control_error_in_tube"].startswith("xhat_k in D_i")
    assert all(m > 0 for m in s["worst_margin"].values())
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert len(rows) == 1 + 41 and rows[0][:3] == ["k", "x1", "x2"]
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_from_outside_d1_is_an_infeasible_start(designed, tmp_path, capsys):
    # (0.07, 0.9) is inside X but outside D_1 (D_1's box reaches x1 = 0.0585 only)
    code = main(["simulate", str(designed), "--x0=0.07,0.9", "--steps", "5", "--out",
                 str(tmp_path / "s")])
    assert code == EXIT_INFEASIBLE
    err = capsys.readouterr().err
    assert "outside the stage-1 set D_1 by" in err
    s = _strict((tmp_path / "s" / "summary.json").read_text())
    assert s["start_margin"] < 0


def test_an_edited_scheduled_design_is_refused(designed, tmp_path, capsys):
    (tmp_path / "design.npz").write_bytes(designed.with_suffix(".npz").read_bytes())
    meta = json.loads(designed.read_text())
    meta["horizon"] = 3
    (tmp_path / "design.json").write_text(json.dumps(meta))
    assert main(["info", str(tmp_path / "design.json")]) == EXIT_USAGE
    assert "edited or is corrupt" in capsys.readouterr().err


def test_report_draws_the_scheduled_design(designed, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", str(designed), "--out", str(out), *START, "--xhat0=-0.3,-1.0",
                 "--steps", "25", "--scenario", "adversarial"]) == EXIT_OK
    page = (out / "report.html").read_text()
    figures = ("domains", "tubes", "partition", "input", "loop")
    assert page.count("<svg") == len(figures)
    for name in figures:
        assert f"id=fig-{name}>" in page and (out / f"fig-{name}.svg").stat().st_size > 0
    assert "<h2>Stages: observer gains, sets D_i, tubes, regions</h2>" in page
    for name in CONDITIONS:
        assert f"<td class=l>{name}</td>" in page
    assert "X is unbounded (no ratio to X)" in page
    assert "25 of 25 steps run" in page and "every condition of Theorem 1 held" in page
    assert "nominal cost\nundefined" in page
    d = load_design(designed)
    # the stage table: one row a stage with its region count and the area of D_i
    for st in d.stages:
        assert re.search(rf"<tr><td>{st.index}</td><td>{st.law.n_regions}</td>"
                         rf"<td>{st.domain.volume:.4g}</td>", page), st.index


def test_campaign_of_the_designed_file(designed, tmp_path, capsys):
    """The last step of the chain: a small campaign of the file `design` wrote."""
    out = tmp_path / "campaign"
    capsys.readouterr()
    assert main(["campaign", "--design", str(designed), "--runs", "60", "--steps", "20",
                 "--out", str(out), "--threads", "--workers", "1", "--no-plots"]) == EXIT_OK
    printed = _strict(capsys.readouterr().out.split("\nsummary written")[0])
    assert printed["runs"] == 60 and printed["violations"] == 0
    assert printed["worst_margin"] > 0
    s = _strict((out / "summary.json").read_text())
    assert s["design"]["design_file"] == str(designed)
    assert sum(f["runs"] for f in s["by_family"].values()) == 60


BAD = [
    ("transient = 8", "transient = -1", "scheduled.transient", "0..1000"),
    ("transient = 8", "transient = 2.5", "scheduled.transient", "2.5"),
    ("horizon = 0", "horizon = true", "scheduled.horizon", "True"),
    ("horizon = 0", "horizons = 0", "scheduled.horizons", "unknown key"),
    ("state_bounds = { lower = [-1.0, -60.0], upper = [1.0, 2.0] }",
     "state_bounds = { lower = [-1.0], upper = [1.0] }", "scheduled.state_bounds", "R^2"),
    ("state_bounds = { lower = [-1.0, -60.0], upper = [1.0, 2.0] }",
     "state_bounds = { lower = [1.0, -60.0], upper = [-1.0, 2.0] }", "scheduled.state_bounds",
     "empty"),
    ("horizon = 0", 'terminal_region = "small"', "scheduled.terminal_region", "table"),
    ('family = "scheduled"', 'family = "schedule"', "design.family", "'schedule'"),
    ('family = "scheduled"', 'family = "scheduled"\nhorizon = 4', "design.horizon",
     "[scheduled]"),
    ('family = "scheduled"', 'family = "scheduled"\nmethod = "mayne2006"', "design.method",
     "no method"),
]


@pytest.mark.parametrize(("old", "new", "key", "says"), BAD,
                         ids=[b[2] + ":" + b[1].split("\n")[-1] for b in BAD])
def test_bad_keys_exit_2_with_one_line_naming_key_and_line(tmp_path, capsys, old, new, key,
                                                           says):
    text = spec_text("case_1_2_scheduled")
    assert old in text
    bad = text.replace(old, new, 1)
    path = tmp_path / "bad.toml"
    path.write_text(bad)
    assert main(["design", str(path), "--out", str(tmp_path / "d")]) == EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("tubempc design: error: ")
    assert f"key '{key}'" in err and says in err
    name = key.split(".")[1]
    line = next(n for n, t in enumerate(bad.splitlines(), 1) if re.match(rf"\s*{name}\s*=", t))
    assert f"bad.toml:{line}:" in err
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize(("gains", "says"), [
    ("[[0.1, 0.0], [0.0, 0.0]]", None),                       # (n, p): accepted
    ("[[[0.1, 0.0], [0.0, 0.0]]]", "(4, 2, 2); got shape (1, 2, 2)"),
    ("[[0.1, 0.0, 0.3], [0.0, 0.0, 0.0]]", "got shape (2, 3)"),
    ('[["a", 0.0], [0.0, 0.0]]', "not a numeric array"),
])
def test_observer_gain_shapes(gains, says):
    from tubempc.errors import SpecError
    from tubempc.spec import parse_spec

    text = re.sub(r"observer_gains = \[\[\[.*?\]\]\]\n", f"observer_gains = {gains}\n",
                  spec_text("case_1_2_scheduled"), flags=re.S)
    assert f"observer_gains = {gains}" in text
    if says is None:
        spec = parse_spec(text, "g.toml")
        assert spec.scheduled_options["observer_gains"].shape == (2, 2)
        return
    with pytest.raises(SpecError, match=re.escape(says)) as err:
        parse_spec(text, "g.toml")
    assert "key 'scheduled.observer_gains'" in str(err.value)


def test_a_spec_without_gains_asks_the_family_to_choose(monkeypatch):
    """No observer_gains: the design is asked for with observer_gains=None."""
    from tubempc.spec import parse_spec

    seen = {}

    def fake(system, Q, R, initial_error, **kw):
        seen.update(kw)
        return "designed"

    text = re.sub(r"observer_gains = \[\[\[.*?\]\]\]\n", "", spec_text("case_1_2_scheduled"),
                  flags=re.S)
    spec = parse_spec(text)
    assert "observer_gains" not in spec.scheduled_options
    monkeypatch.setattr("tubempc.scheduled.ScheduledTubeMPC.design", fake)
    assert spec.build() == "designed"
    assert seen["observer_gains"] is None and seen["transient"] == 8


def test_a_tube_spec_with_a_scheduled_section_is_refused(tmp_path, capsys):
    path = tmp_path / "t.toml"
    path.write_text(spec_text("case_1_1") + "\n[scheduled]\ntransient = 2\n")
    assert main(["design", str(path), "--out", str(tmp_path / "d")]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "key 'scheduled'" in err and 'family = "scheduled"' in err


def test_a_system_not_in_the_repo_designs_simulates_and_reports(own, tmp_path, capsys):
    d = load_design(own)
    assert d.kind == "scheduled-tube" and d.n_stages == 4 and d.system.ny == 1
    np.testing.assert_array_equal(d.observer_gains[0], [[0.8], [0.5]])
    assert main(["info", "--json", str(own)]) == EXIT_OK
    info = _strict(capsys.readouterr().out)
    doa = info["domain_of_attraction"]
    assert doa["X_bounded"] is True
    assert doa["ratio_to_X"] == pytest.approx(d.stages[0].domain.volume / 48.0)
    assert 0 < doa["ratio_to_X"] <= 1
    for scenario in ("random", "adversarial"):
        out = tmp_path / scenario
        code = main(["simulate", str(own), "--x0=3.2,-2.1", "--xhat0=3.18,-2.08", "--steps",
                     "30", "--scenario", scenario, "--out", str(out)])
        assert code == EXIT_OK, capsys.readouterr().err
        s = _strict((out / "summary.json").read_text())
        assert s["all_hold"] and s["initial_error_in_tube"] and s["start_margin"] > 0
        # the loop moves the state towards the origin from a far start
        rows = list(csv.DictReader((out / "trajectory.csv").open()))
        first, last = rows[0], rows[-1]
        assert math.hypot(float(last["x1"]), float(last["x2"])) < 0.5 * math.hypot(
            float(first["x1"]), float(first["x2"]))
    assert main(["report", str(own), "--out", str(tmp_path / "r"), "--steps", "10"]) == EXIT_OK
    page = (tmp_path / "r" / "report.html").read_text()
    assert "ratio to X <b>" in page and page.count("<svg") == 5


def test_without_gains_the_family_synthesises_them(tmp_path, capsys):
    """No observer_gains, no transient: the family's synthesis picks both, aiming at the
    given start, and the design goes through the commands as the one with gains does."""
    text = re.sub(r"observer_gains = .*?\ntransient = 3\n", "starts = [[3.18, -2.08]]\n",
                  OWN_SPEC, flags=re.S)
    assert "observer_gains" not in text and "transient" not in text
    spec = tmp_path / "auto.toml"
    spec.write_text(text)
    assert main(["design", str(spec), "--out", str(tmp_path / "d")]) == EXIT_OK
    path = tmp_path / "d" / "design.json"
    d = load_design(path)
    assert d.info["start_feasible"] is True and d.start_margin([3.18, -2.08]) > 0
    assert d.info["transient"] == d.n_stages - d.horizon - 1
    assert d.min_margin >= CERTIFICATE_MARGIN
    capsys.readouterr()
    assert main(["info", str(path)]) == EXIT_OK
    assert re.search(rf"^synthesis: observer {d.info['observer']} .*, transient "
                     rf"{d.info['transient']}, \d+ candidates, start feasible True$",
                     capsys.readouterr().out, re.M)
    assert main(["simulate", str(path), "--x0=3.2,-2.1", "--xhat0=3.18,-2.08", "--steps",
                 "20", "--scenario", "adversarial", "--out", str(tmp_path / "s")]) == EXIT_OK


@pytest.mark.parametrize("starts", ["[1.0]", "[[1.0, 2.0, 3.0]]", '"here"', "[]"])
def test_bad_starts_are_named(starts):
    from tubempc.errors import SpecError
    from tubempc.spec import parse_spec

    text = OWN_SPEC.replace("transient = 3\n", f"transient = 3\nstarts = {starts}\n")
    with pytest.raises(SpecError, match=r"key 'scheduled.starts': must be one estimate \(2,\)"):
        parse_spec(text, "s.toml")
