"""Tracking designs: save/load round trip (re-certified, tamper-evident) and bad input to the
design and to the controller (typed errors naming the argument; safe input in firmware mode)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tubempc.errors import (
    ControllerInputError,
    DesignFileError,
    DimensionError,
    EmptySetError,
)
from tubempc.sets import Polytope
from tubempc.tracking import TrackingDesign, TrackingTubeMPC, as_reference_signal

from .conftest import coupled_system, coupled_tubes


def test_save_load_round_trip(case11_tracking, tmp_path):
    d = case11_tracking
    path = d.save(tmp_path / "tracking.json")
    back = TrackingDesign.load(path)
    assert back.kind == "tracking-tube" and back.horizon == d.horizon
    import tubempc as tm

    assert isinstance(tm.load_design(path), TrackingDesign)  # the loader of every family
    assert [c.name for c in back.certificate] == [c.name for c in d.certificate]
    np.testing.assert_allclose([c.margin for c in back.certificate],
                               [c.margin for c in d.certificate], rtol=1e-9, atol=1e-12)
    rng = np.random.default_rng(5)
    for i in range(d.n_stages):
        for p in np.c_[rng.uniform([-50, -10, -30], [3, 3, 3], size=(200, 3))]:
            a, b = d.stages[i].law.evaluate(p), back.stages[i].law.evaluate(p)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
    c0, c1 = d.controller([-3.0, -8.0]), back.controller([-3.0, -8.0])
    for k in range(10):
        y, lam, r = np.array([-3.0, -8.0]) + 0.01 * k, np.array([0.3, 0.7]), np.array([-5.0])
        np.testing.assert_array_equal(c0.step(y, lam, r), c1.step(y, lam, r))


def test_edited_or_foreign_files_are_rejected(case11_tracking, tmp_path):
    path = case11_tracking.save(tmp_path / "t.json")
    meta = json.loads(path.read_text())
    meta["horizon"] = 3
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(meta))
    (tmp_path / "edited.npz").write_bytes((tmp_path / "t.npz").read_bytes())
    with pytest.raises(DesignFileError, match="edited or is corrupt"):
        TrackingDesign.load(edited)
    (tmp_path / "t.npz").write_bytes(b"not an npz")
    with pytest.raises(DesignFileError, match="checksum"):
        TrackingDesign.load(path)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "tubempc-design", "kind": "offline-tube"}))
    with pytest.raises(DesignFileError, match="not a tubempc tracking design"):
        TrackingDesign.load(other)
    with pytest.raises(DesignFileError, match="ends in .json"):
        case11_tracking.save(tmp_path / "t.txt")


def test_bad_controller_input_is_typed_or_safe(case11_tracking):
    d = case11_tracking
    y, lam = np.array([-3.0, -8.0]), np.array([0.5, 0.5])
    strict = d.controller([-3.0, -8.0], strict=True)
    for r, argument, text in ((np.array([1.0, 2.0]), "r", r"shape \(1,\)"),
                              (np.array([np.nan]), "r", "finite"),
                              (np.array([5.0]), "r", "outside the design's reference range"),
                              ("abc", "r", "shape")):
        with pytest.raises(ControllerInputError, match=text) as info:
            strict.step(y, lam, r)
        assert info.value.argument == argument
    with pytest.raises(ControllerInputError, match="simplex"):
        strict.step(y, np.array([0.8, 0.8]), np.array([0.0]))
    with pytest.raises(ControllerInputError, match=r"shape \(2,\)"):
        strict.step(np.array([1.0]), lam, np.array([0.0]))
    assert strict.k == 0 and np.array_equal(strict.xhat, [-3.0, -8.0])
    loose = d.controller([-3.0, -8.0])
    u = loose.step(y, lam, np.array([-31.0]))
    assert np.array_equal(u, d.safe_input) and loose.last.status == "bad_input"
    assert loose.k == 0 and np.array_equal(loose.xhat, [-3.0, -8.0])
    u = loose.step(y, lam, np.array([-10.0]))
    assert loose.last.status == "ok" and loose.k == 1 and abs(float(u[0])) <= 3.0


def test_infeasible_estimate_gives_the_safe_input(case11_tracking):
    c = case11_tracking.controller([-49.9, -20.0])
    u = c.step(np.array([-49.9, -20.0]), np.array([0.5, 0.5]), np.array([0.0]))
    assert c.last.status == "infeasible" and np.array_equal(u, case11_tracking.safe_input)
    assert np.all(np.isnan(c.last.theta))


def test_bad_design_arguments_name_the_argument():
    s = coupled_system()
    tubes = coupled_tubes()
    ok = dict(reference_range=Polytope.box([-5.0], [5.0]), offset_weight=[[1.0]],
              tracked=[[1.0, 0.0]], tubes=tubes, horizon=5)
    cases = [
        (dict(ok, tracked=[[1.0, 0.0, 0.0]]), DimensionError, "tracked"),
        (dict(ok, tracked=[[0.0, 0.0]]), DimensionError, "determine the steady state"),
        (dict(ok, offset_weight=[[-1.0]]), DimensionError, "offset_weight"),
        (dict(ok, offset_weight=np.eye(2)), DimensionError, "offset_weight"),
        (dict(ok, reference_range=Polytope.box([-1.0, -1.0], [1.0, 1.0])), DimensionError,
         "reference_range must have dimension 1"),
        (dict(ok, reference_range="[-1, 1]"), DimensionError, "reference_range must be a"),
        (dict(ok, terminal_fraction=1.5), DimensionError, "terminal_fraction"),
        (dict(ok, terminal_fraction=0.0), DimensionError, "terminal_fraction"),
        (dict(ok, horizon=1), DimensionError, "horizon 1 is shorter"),
        (dict(ok, horizon=2.5), DimensionError, "horizon"),
        (dict(ok, safe_input=[5.0]), DimensionError, "safe_input"),
        (dict(ok, tubes=None), DimensionError, "stages and initial_error"),
    ]
    for kwargs, exc, text in cases:
        with pytest.raises(exc, match=text):
            TrackingTubeMPC.design(s, np.eye(2), [[0.1]], **kwargs)
    with pytest.raises(DimensionError, match="Q must be positive definite"):
        TrackingTubeMPC.design(s, np.diag([1.0, 0.0]), [[0.1]], **ok)
    with pytest.raises(DimensionError, match="R differs"):
        TrackingTubeMPC.design(s, np.eye(2), [[0.2]], **ok)


def test_no_admissible_steady_state_is_an_empty_set_error():
    """A terminal set for tracking as large as Xf leaves no room for x1 = theta + Delta."""
    from tubempc.tracking import admissible_steady_states, steady_state_map

    s = coupled_system()
    tubes = coupled_tubes()
    ss = steady_state_map(s.A_nominal, s.B_nominal, [[1.0, 0.0]])
    big = Polytope.box([-30.0, -30.0], [30.0, 30.0])
    with pytest.raises(EmptySetError, match="terminal_fraction"):
        admissible_steady_states(ss, tubes.stages[-1].state_region,
                                 tubes.stages[-1].input_region, big, tubes.K_f, 1e-6)


def test_reference_signal_forms():
    f = as_reference_signal(lambda k: [float(k)], 1)
    assert f(3).tolist() == [3.0]
    g = as_reference_signal([2.0], 1)
    assert g(100).tolist() == [2.0]
    h = as_reference_signal(np.array([[1.0], [2.0]]), 1)
    assert h(0).tolist() == [1.0] and h(5).tolist() == [2.0]
    with pytest.raises(DimensionError, match="reference"):
        as_reference_signal(np.zeros((3, 2)), 1)


def test_load_recertifies_a_consistently_rewritten_file(case11_tracking, tmp_path):
    """Arrays changed *with* fresh checksums (a file written by other tools): Theta_s widened
    past Xbar_N must fail the re-certification on load (TR-X), not load silently."""
    import hashlib
    import io

    from tubempc.control.storage import content_sha256

    path = case11_tracking.save(tmp_path / "t.json")
    with np.load(tmp_path / "t.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["theta_set/b"] = arrays["theta_set/b"] + 1.0
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    (tmp_path / "t.npz").write_bytes(buf.getvalue())
    meta = json.loads(path.read_text())
    meta["arrays_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    meta["sha256"] = content_sha256(meta)
    path.write_text(json.dumps(meta))
    with pytest.raises(DesignFileError, match="fails its certificate"):
        TrackingDesign.load(path)
