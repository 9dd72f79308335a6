"""The shared design-file mechanics (tubempc.control._design_files) that the three families'
storage modules use: round trips, the checks on read, and the version floor of the families
that never wrote format 1."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from tubempc.control import _design_files as df
from tubempc.errors import DesignFileError
from tubempc.sets import Polytope
from tubempc.systems import LPVSystem


def _third_order_system() -> LPVSystem:
    """Not in the repository: three states, two inputs, an uncertain coupling a in [0.05, 0.15]
    and an output of two states."""
    A = [np.array([[0.9, a, 0.0], [0.0, 0.8, 0.1], [0.0, 0.0, 0.7]]) for a in (0.05, 0.15)]
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return LPVSystem(A, B, C, X=Polytope.box([-5.0] * 3, [5.0] * 3),
                     U=Polytope.box([-1.0, -2.0], [1.0, 2.0]),
                     W=Polytope.box([-0.01] * 3, [0.01] * 3),
                     V=Polytope.box([-0.02] * 2, [0.02] * 2))


def _write(tmp_path, meta_extra=None):
    s = _third_order_system()
    path = df.json_design_path(tmp_path / "sys.json")
    arrays: dict[str, np.ndarray] = {}
    df.put_system(arrays, s)
    packed = df.pack_arrays(path, arrays)
    meta = {"format": df.FORMAT_NAME, "version": df.FORMAT_VERSION, "kind": "test",
            "arrays": packed.name, "arrays_sha256": packed.sha256, **(meta_extra or {})}
    return s, df.write_design_files(path, packed, meta)


def test_system_round_trip_through_the_files(tmp_path):
    s, path = _write(tmp_path, {"note": np.float64(np.inf)})
    meta = df.parse_design_json(path)
    assert meta["note"] is None                       # strict JSON: non-finite becomes null
    df.check_design_meta(path, meta, min_version=2)
    back = df.get_system(df.read_design_arrays(path, meta))
    for name in ("A", "B", "C"):
        assert np.array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(s, name)))
    for name in ("X", "U", "W", "V"):
        P, Q = getattr(back, name), getattr(s, name)
        assert np.array_equal(P.A, Q.A) and np.array_equal(P.b, Q.b)
    assert np.array_equal(back.nominal_weights, s.nominal_weights)


def test_reading_refuses_what_it_must(tmp_path):
    _, path = _write(tmp_path)
    meta = json.loads(path.read_text())
    one = dict(meta, version=1)
    with pytest.raises(DesignFileError, match="invalid format version 1"):
        df.check_design_meta(path, one, min_version=2)  # families first saved in format 2
    df.check_design_meta(path, one)                   # format 1: no content checksum to check
    with pytest.raises(DesignFileError, match="newer than this tubempc reads"):
        df.check_design_meta(path, dict(meta, version=3))
    with pytest.raises(DesignFileError, match="was edited or is corrupt"):
        df.check_design_meta(path, dict(meta, kind="other"))
    with pytest.raises(DesignFileError, match="ends in .json"):
        df.json_design_path(tmp_path / "sys.npz")
    path.with_suffix(".npz").write_bytes(b"not an npz")
    with pytest.raises(DesignFileError, match="checksum differs"):
        df.read_design_arrays(path, meta)
    (tmp_path / "x.json").write_text('{"format": "other"}')
    with pytest.raises(DesignFileError, match="not a tubempc design file"):
        df.parse_design_json(tmp_path / "x.json")


def test_an_npz_matching_its_checksum_but_not_an_npz_is_a_design_file_error(tmp_path):
    _, path = _write(tmp_path)
    meta = json.loads(path.read_text())
    bad = b"garbage, not a zip"
    path.with_suffix(".npz").write_bytes(bad)
    meta["arrays_sha256"] = hashlib.sha256(bad).hexdigest()
    with pytest.raises(DesignFileError, match="is corrupt"):
        df.read_design_arrays(path, meta)


@pytest.mark.parametrize("family", ["scheduled", "tracking"])
def test_scheduled_and_tracking_loaders_refuse_a_newer_version(tmp_path, family):
    from tubempc.scheduled.storage import load_scheduled
    from tubempc.tracking.storage import load_tracking

    kind = {"scheduled": "scheduled-tube", "tracking": "tracking-tube"}[family]
    loader = {"scheduled": load_scheduled, "tracking": load_tracking}[family]
    _, path = _write(tmp_path)
    meta = json.loads(path.read_text())
    meta.update(kind=kind, version=df.FORMAT_VERSION + 1)
    path.write_text(json.dumps(meta))
    with pytest.raises(DesignFileError, match="newer than this tubempc reads"):
        loader(path)
    meta.update(version=1)
    path.write_text(json.dumps(meta))
    with pytest.raises(DesignFileError, match="invalid format version 1"):
        loader(path)
