"""Issue 17 (part 2): the tracking family through the command line.

Case 1.1 with a reference on x1 (tests/data/specs/case_1_1_tracking.toml: the case-1.1 system,
the tubes of case_1_1_tubes.toml, references in [-30, 3] as in tubempc.cases.case_1_1_tracking)
goes spec -> ``design`` -> ``info`` -> ``simulate --reference`` with reference jumps (one of
them unreachable) and no theorem violation; bad ``[tracking]`` keys give exit 2 with one line
naming the key and its line; a tracking spec for a system that is not in the repository (an
LPV model whose steady states feel the parameter, reference range given as { A, b }) designs
and simulates the same way.
"""

from __future__ import annotations

import contextlib
import csv
import json
import re

import numpy as np
import pytest
from tests.specs import SPECS, spec_text

from tubempc import load_design
from tubempc.cli import EXIT_OK, EXIT_USAGE, main
from tubempc.tolerances import CERTIFICATE_MARGIN

CASE_SPEC = SPECS / "case_1_1_tracking.toml"
START = ["--x0=-3,-8"]                      # tubempc.cases.case_1_1_tracking.START
LEVELS = "--reference=-10,3,-25,0"          # its LEVELS: 3 is above the admissible x1
TUBE_CONDITIONS = {"E0", "E1", "E2", "C1", "C2", "T1-X", "T1-U", "F1-X", "F1-U", "F1-inv"}
TRACKING_CONDITIONS = {"TR-inv", "TR-0", "TR-X", "TR-U", "TR-SS"}

#: Not in the repository: x+ = A(lam) x + B u + w, y = x + v, the second state's pole in
#: [0.8, 0.95], so a nominal trajectory at rest sees a mismatch (TR-SS is not trivial); x1 is
#: tracked, the reference range is given as { A, b } and reaches beyond the admissible x1; the
#: tubes are designed by design_tubes (no [tubes] section).
OWN_SPEC = """
[system]
A = [[[0.9, 0.2], [0.0, 0.8]], [[0.9, 0.2], [0.0, 0.95]]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
X = { lower = [-5, -5], upper = [5, 5] }
U = { lower = [-1], upper = [1] }
W = { lower = [-0.01, -0.01], upper = [0.01, 0.01] }
V = { lower = [-0.01, -0.01], upper = [0.01, 0.01] }

[design]
family = "tracking"
Q = [[1, 0], [0, 1]]
R = [[0.1]]
initial_error = { lower = [-0.05, -0.05], upper = [0.05, 0.05] }

[tracking]
reference_range = { A = [[1], [-1]], b = [4, 4] }
offset_weight = [[5]]
tracked = [[1, 0]]
stages = 2
horizon = 5
"""


def _strict(text: str):
    def bad(token: str):
        raise ValueError(f"non-strict JSON constant {token}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    out = tmp_path_factory.mktemp("tracking") / "design"
    capture = tmp_path_factory.mktemp("stdout") / "design.txt"
    with capture.open("w") as fh, contextlib.redirect_stdout(fh):
        assert main(["design", str(CASE_SPEC), "--out", str(out)]) == EXIT_OK
    printed = capture.read_text()
    assert "min certificate margin 2.000e-06" in printed
    assert re.search(r"tracking: 5 stages \(horizon 10\), regions \[\d+(, \d+){4}\]; reference "
                     r"range box \[\[-30\.0\], \[3\.0\]\]", printed), printed
    return out / "design.json"


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    root = tmp_path_factory.mktemp("own")
    spec = root / "own.toml"
    spec.write_text(OWN_SPEC)
    assert main(["design", str(spec), "--out", str(root / "design")]) == EXIT_OK
    return root / "design" / "design.json"


def test_the_spec_builds_the_api_design(designed):
    """The spec's design is TrackingTubeMPC.design's on the same data, region for region."""
    from tubempc.spec import read_spec
    from tubempc.tracking import TrackingTubeMPC

    d = load_design(designed)
    spec = read_spec(CASE_SPEC)
    t = spec.tracking_options
    ref = TrackingTubeMPC.design(spec.system, np.eye(2), [[0.01]], spec.design["initial_error"],
                                 reference_range=t["reference_range"], offset_weight=[[10.0]],
                                 tracked=[[1.0, 0.0]], stages=5, horizon=10,
                                 **spec.tube_options)
    assert d.kind == "tracking-tube" and d.n_stages == 5 and d.horizon == 10
    assert [s.law.n_regions for s in d.stages] == [s.law.n_regions for s in ref.stages]
    np.testing.assert_allclose(d.theta_set.vertices, ref.theta_set.vertices, atol=1e-9)
    assert d.terminal_fraction == 0.5 and d.min_margin >= CERTIFICATE_MARGIN
    lo, hi = d.reference_range.bounding_box()
    assert lo.tolist() == [-30.0] and hi.tolist() == [3.0]


def test_info_prints_family_stages_ranges_and_margins(designed, capsys):
    capsys.readouterr()
    assert main(["info", str(designed)]) == EXIT_OK
    text = capsys.readouterr().out
    d = load_design(designed)
    assert "family tracking" in text and "5 stages" in text
    regions = [int(n) for n in re.findall(
        r"^  stage \d+: .* law explicit in \(xhat, r\), (\d+) regions$", text, re.M)]
    assert regions == [s.law.n_regions for s in d.stages]
    assert "reference range: 2 constraints, box [-30.0] .. [3.0]" in text
    top = float(np.max(d.theta_set.vertices @ d.steady.G.T))
    m = re.search(r"tracked output G theta in \[(-?[0-9.]+)\] \.\. \[(-?[0-9.]+)\]", text)
    assert m and float(m[2]) == pytest.approx(top, abs=1e-6) and top < 3.0
    for name in TUBE_CONDITIONS | TRACKING_CONDITIONS:
        assert re.search(rf"^  {re.escape(name)}\s+min margin \d\.\d+e[-+]0\d$", text,
                         re.M), name

    assert main(["info", "--json", str(designed)]) == EXIT_OK
    info = _strict(capsys.readouterr().out)
    assert info["family"] == "tracking" and info["n_stages"] == 5
    ss = info["admissible_steady_states"]
    assert ss["tracked_output"][1][0] == pytest.approx(top, abs=1e-6)
    assert ss["input"] == [[0.0], [0.0]]          # case 1.1 rests with u = 0
    cert = info["certificate"]
    assert set(cert["min_margin_by_condition"]) == TUBE_CONDITIONS | TRACKING_CONDITIONS
    assert cert["min_margin"] == pytest.approx(d.min_margin)
    assert cert["min_margin"] >= CERTIFICATE_MARGIN


@pytest.mark.parametrize("scenario", ["random", "vertex", "adversarial"])
def test_simulate_reference_jumps_without_violation(designed, tmp_path, scenario, capsys):
    out = tmp_path / scenario
    code = main(["simulate", str(designed), *START, LEVELS, "--reference-period", "40",
                 "--steps", "160", "--scenario", scenario, "--seed", "2", "--out", str(out)])
    assert code == EXIT_OK, capsys.readouterr().err
    d = load_design(designed)
    s = _strict((out / "summary.json").read_text())
    assert s["kind"] == "tracking-tube" and s["family"] == "tracking"
    assert s["steps"] == 160 and s["all_hold"] is True
    assert all(v == 0 for v in s["violations"].values())
    assert s["status_counts"] == {"ok": 160}
    levels = s["reference_levels"]
    assert [lv["reference"] for lv in levels] == [[-10.0], [3.0], [-25.0], [0.0]]
    assert [lv["steps"] for lv in levels] == [[0, 40], [40, 80], [80, 120], [120, 160]]
    top = float(np.max(d.theta_set.vertices @ d.steady.G.T))
    # 3 is unreachable: the loop aims at the closest admissible steady state, the top of
    # Theta_s; the others are admissible and are their own closest steady state
    assert levels[1]["closest_admissible_output"][0] == pytest.approx(top, abs=1e-6)
    assert levels[1]["offset_to_reference"] == pytest.approx(3.0 - top, abs=1e-6)
    for lv in (levels[0], levels[2], levels[3]):
        assert lv["offset_to_reference"] < 1e-6
    theta = np.array(s["theta"], dtype=float)[:, 0]
    assert np.all(theta[40:80] <= top + 1e-6)     # theta stays in Theta_s
    # per-step references as asked
    r = np.array(s["reference"], dtype=float)[:, 0]
    assert r[0] == -10.0 and r[40] == 3.0 and r[80] == -25.0 and r[159] == 0.0
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 161 and "r1" in rows[0] and "theta1" in rows[0]
    assert [float(rows[k]["r1"]) for k in (0, 40, 80, 120)] == [-10.0, 3.0, -25.0, 0.0]
    assert rows[160]["r1"] == ""                  # the final state's row has no step
    assert (out / "trajectory.png").stat().st_size > 10_000


def test_the_default_period_spreads_the_steps_over_the_levels(designed, tmp_path):
    out = tmp_path / "default"
    assert main(["simulate", str(designed), *START, LEVELS, "--steps", "50", "--out",
                 str(out)]) == EXIT_OK
    s = _strict((out / "summary.json").read_text())
    assert s["reference_period"] == 13
    assert [lv["steps"] for lv in s["reference_levels"]] == [[0, 13], [13, 26], [26, 39],
                                                            [39, 50]]


@pytest.mark.parametrize(("args", "says"), [
    ([], "--reference is required"),
    (["--reference=-10,-31"], "level 2 = [-31.0] is outside the design's reference range"),
    (["--reference=-10", "--reference-period", "0"], "--reference-period must be in"),
])
def test_bad_reference_options_exit_2(designed, tmp_path, capsys, args, says):
    capsys.readouterr()
    code = main(["simulate", str(designed), *START, *args, "--out", str(tmp_path / "o")])
    assert code == EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and says in err
    assert not (tmp_path / "o").exists()


def test_reference_options_are_refused_for_other_families(tmp_path, capsys):
    spec = tmp_path / "tube.toml"
    spec.write_text(spec_text("case_1_1").replace("stages = 5", "stages = 1")
                    .replace("horizon = 10", "horizon = 3") + spec_text("case_1_1_tubes")
                    .replace("[[[1, 1], [0, 1]], [[1, 1], [0, 1]], [[1, 1], [0, 1]],\n"
                             "                  [[0.5, 0.5], [0, 0.5]], ", "[")
                    .split("feedback_gains")[0])
    assert main(["design", str(spec), "--out", str(tmp_path / "d")]) == EXIT_OK
    capsys.readouterr()
    code = main(["simulate", str(tmp_path / "d" / "design.json"), *START, "--reference=1",
                 "--out", str(tmp_path / "o")])
    assert code == EXIT_USAGE
    assert "--reference and --reference-period are for tracking designs" in \
        capsys.readouterr().err


@pytest.mark.parametrize("command", [["report", "--steps", "10", "--format", "png"],
                                     ["campaign", "--runs", "6", "--steps", "5", "--threads",
                                      "--workers", "1", "--no-plots"]])
def test_report_and_campaign_take_tracking_designs(designed, tmp_path, capsys, command):
    # issue 17: campaigns with random reference steps (tests/campaign/test_tracking_campaign.py)
    # and the report with reference jumps (tests/report/test_tracking_report.py)
    capsys.readouterr()
    where = ["--design", str(designed)] if command[0] == "campaign" else [str(designed)]
    code = main([command[0], *where, *command[1:], "--out", str(tmp_path / "o")])
    assert code == EXIT_OK, capsys.readouterr().err
    written = "summary.json" if command[0] == "campaign" else "report.html"
    assert (tmp_path / "o" / written).exists()


BAD = [
    ("offset_weight = [[10]]", "offset_weight = [[-1]]", "tracking.offset_weight",
     "offset_weight"),
    ("offset_weight = [[10]]", "offset_weight = [[1, 0], [0, 1]]", "tracking.offset_weight",
     "offset_weight"),
    ("tracked = [[1, 0]]", "tracked = [[1, 0, 0]]", "tracking.tracked", "(nr, 2)"),
    ("tracked = [[1, 0]]", 'tracked = "x1"', "tracking.tracked", "not a numeric matrix"),
    ("reference_range = { lower = [-30], upper = [3] }",
     "reference_range = { lower = [-30, 0], upper = [3, 1] }", "tracking.reference_range",
     "R^1"),
    ("reference_range = { lower = [-30], upper = [3] }",
     "reference_range = { lower = [3], upper = [-30] }", "tracking.reference_range", "empty"),
    ("reference_range = { lower = [-30], upper = [3] }",
     "reference_range = { A = [[1]], b = [3] }", "tracking.reference_range", "bounded"),
    ("stages = 5", "stages = 0", "tracking.stages", "1..1000"),
    ("horizon = 10", "horizon = 2.5", "tracking.horizon", "2.5"),
    ("terminal_fraction = 0.5", "terminal_fraction = 1.5", "tracking.terminal_fraction",
     "(0, 1]"),
    ("terminal_fraction = 0.5", "terminal_fractions = 0.5", "tracking.terminal_fractions",
     "unknown key"),
    ('family = "tracking"', 'family = "tracking"\nhorizon = 10', "design.horizon",
     "[tracking]"),
    ('family = "tracking"', 'family = "tracking"\nmethod = "offline-tube"', "design.method",
     "no method"),
    ("Q = [[1, 0], [0, 1]]", "Q = [[1, 0], [0, 0]]", "design.Q", "Q"),
    ("region_sizes = [", "regions_sizes = [", "tubes.regions_sizes", "unknown tube option"),
]


@pytest.mark.parametrize(("old", "new", "key", "says"), BAD,
                         ids=[b[2] + ":" + b[1].split("\n")[-1] for b in BAD])
def test_bad_keys_exit_2_with_one_line_naming_key_and_line(tmp_path, capsys, old, new, key,
                                                           says):
    text = spec_text("case_1_1_tracking")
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


@pytest.mark.parametrize(("edit", "says"), [
    (lambda t: t.split("[tracking]")[0], "missing section [tracking]"),
    (lambda t: t.replace("offset_weight = [[10]]\n", ""), "missing key 'offset_weight'"),
    (lambda t: t.replace('family = "tracking"', 'family = "tube"'), "key 'tracking'"),
    (lambda t: t + "\n[scheduled]\ntransient = 1\n", "key 'scheduled'"),
])
def test_misplaced_sections_exit_2(tmp_path, capsys, edit, says):
    path = tmp_path / "bad.toml"
    path.write_text(edit(spec_text("case_1_1_tracking")))
    assert main(["design", str(path), "--out", str(tmp_path / "d")]) == EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and says in err


def test_a_system_not_in_the_repo_designs_and_tracks(own, tmp_path, capsys):
    d = load_design(own)
    assert d.kind == "tracking-tube" and d.n_stages == 2 and d.min_margin >= CERTIFICATE_MARGIN
    # the steady states feel the parameter: the design bounded that mismatch (TR-SS)
    assert max(d.info["steady_state_mismatch"]) > 0
    top = float(np.max(d.theta_set.vertices @ d.steady.G.T))
    assert top < 4.0                              # the range's top is unreachable
    # the laws read back from the file against the on-line QP of each stage at sampled (xhat, r)
    for i, st in enumerate(d.stages, start=1):
        rep = st.law.solution.verify(300, rng=i, lp_check=False)
        assert rep.n_feasible > 30, f"stage {i}: too few feasible samples ({rep.n_feasible})"
        assert rep.misses == 0 and rep.false_positives == 0, f"stage {i}: {rep}"
        assert rep.max_error_z <= 1e-6, f"stage {i}: {rep.max_error_z:.3e}"
    capsys.readouterr()
    assert main(["info", str(own)]) == EXIT_OK
    assert "family tracking" in capsys.readouterr().out
    out = tmp_path / "sim"
    code = main(["simulate", str(own), "--x0=0,0", "--reference=2,4,-1", "--reference-period",
                 "30", "--steps", "90", "--scenario", "vertex", "--out", str(out)])
    assert code == EXIT_OK, capsys.readouterr().err
    s = _strict((out / "summary.json").read_text())
    assert s["all_hold"] is True and all(v == 0 for v in s["violations"].values())
    levels = s["reference_levels"]
    assert levels[1]["closest_admissible_output"][0] == pytest.approx(top, abs=1e-6)
    assert levels[0]["offset_to_reference"] < 1e-6 and levels[2]["offset_to_reference"] < 1e-6
