"""Design files: versioned JSON plus an ``.npz`` of its arrays; no pickle anywhere.

``design.json`` holds the scalars, the structure and the SHA-256 of ``design.npz``; the arrays
live in the ``.npz`` (loaded with ``allow_pickle=False``). Both files are written to temporary
names and renamed into place, so a failed save never leaves a half-written design behind.

Format version 2 (this one) also covers ``design.json`` itself: its ``sha256`` key is the
SHA-256 of the file's canonical content without that key (:func:`content_sha256`), so an edit
of either file (a horizon changed by hand, a certificate margin touched up) is detected on
load. Version-1 files, which carry only the ``.npz`` checksum, are still read.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._files import atomic_write_bytes
from tubempc._json import dumps, jsonable
from tubempc.errors import DesignFileError, TubeMPCError
from tubempc.sets import Polytope
from tubempc.sets.certificates import InclusionCertificate
from tubempc.tolerances import MAX_HORIZON

__all__ = ["save_design", "load_design", "load_any_design", "design_kind", "content_sha256",
           "FORMAT_NAME", "FORMAT_VERSION", "MIN_FORMAT_VERSION", "DESIGN_KINDS"]

FORMAT_NAME = "tubempc-design"
FORMAT_VERSION = 2
#: The oldest format version :func:`load_design` reads.
MIN_FORMAT_VERSION = 1
#: Every design kind a design file may record (one family each).
DESIGN_KINDS = ("offline-tube", "mayne2006", "scheduled-tube", "tracking-tube")
_SHA_KEY = "sha256"
_SETS = ("estimation_tube", "control_tube", "state_region", "input_region")


def _put_polytope(arrays: dict[str, np.ndarray], key: str, P: Polytope) -> None:
    arrays[f"{key}/A"] = np.asarray(P.A)
    arrays[f"{key}/b"] = np.asarray(P.b)


def _get_polytope(arrays: Any, key: str) -> Polytope:
    return Polytope(arrays[f"{key}/A"], arrays[f"{key}/b"])


def content_sha256(meta: dict[str, Any]) -> str:
    """The SHA-256 of a design file's content without its own ``sha256`` key: canonical JSON
    (sorted keys, no spaces, strict), so a re-indented file keeps its checksum and any change
    of a value does not."""
    body = {k: v for k, v in meta.items() if k != _SHA_KEY}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)


def save_design(design: Any, path: Path) -> Path:
    """Write ``design`` to ``path`` (JSON) and ``path.with_suffix('.npz')``."""
    path = Path(path)
    if path.suffix != ".json":
        raise DesignFileError(f"a design file name ends in .json, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    sysm = design.system
    arrays: dict[str, np.ndarray] = {
        "system/A": sysm.A, "system/B": sysm.B, "system/C": sysm.C,
        "system/nominal": sysm.nominal_weights,
        "Q": design.Q, "R": design.R, "P_f": design.P_f, "K_f": design.K_f,
        "safe_input": design.safe_input,
    }
    for name in ("X", "U", "W", "V"):
        _put_polytope(arrays, f"system/{name}", getattr(sysm, name))
    _put_polytope(arrays, "initial_error", design.initial_error)
    _put_polytope(arrays, "terminal_set", design.terminal_set)
    stages_meta = []
    for i, st in enumerate(design.stages, start=1):
        arrays[f"stage{i}/L"], arrays[f"stage{i}/K"] = st.L, st.K
        for name in _SETS:
            _put_polytope(arrays, f"stage{i}/{name}", getattr(st, name))
        for k, v in st.law.to_arrays().items():
            arrays[f"stage{i}/law/{k}"] = np.asarray(v)
        stages_meta.append({"law": st.law.kind})
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    blob = buf.getvalue()
    npz_path = path.with_suffix(".npz")
    meta = {
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": design.kind,
        "horizon": design.horizon, "arrays": npz_path.name,
        "arrays_sha256": hashlib.sha256(blob).hexdigest(),
        "stages": stages_meta,
        "certificate": [{"name": c.name, "margin": float(c.margin), "stage": c.stage,
                         "vertex": c.vertex, "detail": c.detail} for c in design.certificate],
        "info": _jsonable(dict(design.info)),
    }
    meta = jsonable(meta)
    meta[_SHA_KEY] = content_sha256(meta)
    atomic_write_bytes(npz_path, blob)
    atomic_write_bytes(path, (dumps(meta) + "\n").encode())
    return path


def _read_meta(path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise DesignFileError(f"no design file at {path}") from exc
    except OSError as exc:  # a folder, no permission, ...
        raise DesignFileError(f"cannot read the design file {path}: {exc}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DesignFileError(f"{path} is not a tubempc design (not JSON: {exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise DesignFileError(f"{path} is not a tubempc design file (format "
                              f"{meta.get('format') if isinstance(meta, dict) else None!r})")
    version = meta.get("version")
    if not isinstance(version, int) or isinstance(version, bool) \
            or version < MIN_FORMAT_VERSION:
        raise DesignFileError(f"{path}: invalid format version {version!r}")
    if version > FORMAT_VERSION:
        raise DesignFileError(f"{path} has format version {version}, newer than this tubempc "
                              f"reads ({FORMAT_VERSION}): upgrade tubempc")
    if version >= 2:
        try:
            ok = meta.get(_SHA_KEY) == content_sha256(meta)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise DesignFileError(f"{path} was edited or is corrupt: the checksum of its "
                                  f"content ('{_SHA_KEY}') differs; save the design again "
                                  "from Python or re-run `tubempc design`")
    return meta


def design_kind(path: Path) -> str:
    """The ``kind`` recorded in the design file ``path`` (one of :data:`DESIGN_KINDS`), read
    without loading the arrays.

    Raises
    ------
    DesignFileError
        When ``path`` is not a readable tubempc design file.
    """
    path = Path(path)
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise DesignFileError(f"no design file at {path}") from exc
    except OSError as exc:
        raise DesignFileError(f"cannot read the design file {path}: {exc}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DesignFileError(f"{path} is not a tubempc design (not JSON: {exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise DesignFileError(f"{path} is not a tubempc design file")
    kind = meta.get("kind")
    if kind not in DESIGN_KINDS:
        raise DesignFileError(f"{path}: unknown design kind {kind!r}; this tubempc reads "
                              f"{', '.join(DESIGN_KINDS)}")
    return str(kind)


def load_any_design(path: Path) -> Any:
    """Read any design file, whatever its family: a :class:`tubempc.control.Design`
    (``offline-tube``, ``mayne2006``), a :class:`tubempc.scheduled.ScheduledDesign`
    (``scheduled-tube``) or a :class:`tubempc.tracking.TrackingDesign` (``tracking-tube``),
    dispatched on the recorded kind and re-checked as its own loader
    does. This is what the command line, code generation, HIL and campaigns read."""
    kind = design_kind(path)
    if kind == "scheduled-tube":
        from tubempc.scheduled.storage import load_scheduled

        return load_scheduled(Path(path))
    if kind == "tracking-tube":
        from tubempc.tracking.storage import load_tracking

        return load_tracking(Path(path))
    return load_design(Path(path))


def load_design(path: Path) -> Any:
    """Read a design written by :func:`save_design`."""
    from tubempc.control.design import Design, DesignStage
    from tubempc.control.laws import ExplicitLaw, OnlineQPLaw
    from tubempc.systems import LPVSystem

    path = Path(path)
    meta = _read_meta(path)
    npz_path = path.parent / str(meta.get("arrays", ""))
    try:
        blob = npz_path.read_bytes()
    except OSError as exc:
        raise DesignFileError(f"the arrays of {path.name} ({npz_path}) cannot be read") from exc
    if hashlib.sha256(blob).hexdigest() != meta.get("arrays_sha256"):
        raise DesignFileError(f"{npz_path.name} does not match {path.name} (checksum differs): "
                              "the files are corrupt or from different designs")
    laws = {"explicit": ExplicitLaw, "online-qp": OnlineQPLaw}
    horizon, stages_meta = meta.get("horizon"), meta.get("stages")
    if not isinstance(horizon, int) or isinstance(horizon, bool) \
            or not 1 <= horizon <= MAX_HORIZON:
        raise DesignFileError(f"{path}: horizon must be an integer in 1..{MAX_HORIZON}, got "
                              f"{horizon!r}")
    if not isinstance(stages_meta, list) or not stages_meta:
        raise DesignFileError(f"{path}: a design has at least one stage; 'stages' is "
                              f"{stages_meta!r}")
    if meta.get("kind") not in ("offline-tube", "mayne2006"):
        raise DesignFileError(f"{path}: unknown design kind {meta.get('kind')!r}")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        system = LPVSystem(A=list(arrays["system/A"]), B=list(arrays["system/B"]),
                           C=list(arrays["system/C"]), X=_get_polytope(arrays, "system/X"),
                           U=_get_polytope(arrays, "system/U"),
                           W=_get_polytope(arrays, "system/W"),
                           V=_get_polytope(arrays, "system/V"),
                           nominal=arrays["system/nominal"])
        stages = []
        for i, st_meta in enumerate(meta["stages"], start=1):
            prefix = f"stage{i}/law/"
            law_arrays = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
            law_cls = laws[st_meta["law"]]
            stages.append(DesignStage(
                L=arrays[f"stage{i}/L"], K=arrays[f"stage{i}/K"],
                **{name: _get_polytope(arrays, f"stage{i}/{name}") for name in _SETS},
                law=law_cls.from_arrays(law_arrays)))
        certificate = tuple(InclusionCertificate(name=c["name"], margin=c["margin"],
                                                 stage=c["stage"], vertex=c["vertex"],
                                                 detail=c.get("detail", ""))
                            for c in meta["certificate"])
        return Design(kind=meta["kind"], system=system, Q=arrays["Q"], R=arrays["R"],
                      horizon=int(meta["horizon"]),
                      initial_error=_get_polytope(arrays, "initial_error"),
                      stages=tuple(stages), terminal_set=_get_polytope(arrays, "terminal_set"),
                      P_f=arrays["P_f"], K_f=arrays["K_f"], certificate=certificate,
                      safe_input=arrays["safe_input"], info=meta.get("info", {}))
    except DesignFileError:
        raise
    except (KeyError, TypeError, ValueError, TubeMPCError) as exc:
        raise DesignFileError(f"{path} is corrupt: {type(exc).__name__}: {exc}") from exc
