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

from pathlib import Path
from typing import Any

import numpy as np

from tubempc.control._design_files import (
    FORMAT_NAME,
    FORMAT_VERSION,
    MIN_FORMAT_VERSION,
    certificate_records,
    check_design_meta,
    content_sha256,
    get_polytope,
    get_system,
    json_design_path,
    pack_arrays,
    parse_design_json,
    put_polytope,
    put_system,
    read_design_arrays,
    stage_law_arrays,
    write_design_files,
)
from tubempc.errors import DesignFileError, TubeMPCError
from tubempc.sets.certificates import InclusionCertificate
from tubempc.tolerances import MAX_HORIZON

__all__ = ["save_design", "load_design", "load_any_design", "design_kind", "content_sha256",
           "FORMAT_NAME", "FORMAT_VERSION", "MIN_FORMAT_VERSION", "DESIGN_KINDS"]

#: Every design kind a design file may record (one family each).
DESIGN_KINDS = ("offline-tube", "mayne2006", "scheduled-tube", "tracking-tube")
_SETS = ("estimation_tube", "control_tube", "state_region", "input_region")


def _jsonable(value: Any) -> Any:
    # The ``info`` of these designs was always written this way (sets and other objects as
    # their repr); kept so that saving a design gives the same file as before.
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
    path = json_design_path(path)
    arrays: dict[str, np.ndarray] = {}
    put_system(arrays, design.system)
    arrays.update({"Q": design.Q, "R": design.R, "P_f": design.P_f, "K_f": design.K_f,
                   "safe_input": design.safe_input})
    put_polytope(arrays, "initial_error", design.initial_error)
    put_polytope(arrays, "terminal_set", design.terminal_set)
    stages_meta = []
    for i, st in enumerate(design.stages, start=1):
        arrays[f"stage{i}/L"], arrays[f"stage{i}/K"] = st.L, st.K
        for name in _SETS:
            put_polytope(arrays, f"stage{i}/{name}", getattr(st, name))
        for k, v in st.law.to_arrays().items():
            arrays[f"stage{i}/law/{k}"] = np.asarray(v)
        stages_meta.append({"law": st.law.kind})
    packed = pack_arrays(path, arrays)
    return write_design_files(path, packed, {
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": design.kind,
        "horizon": design.horizon, "arrays": packed.name, "arrays_sha256": packed.sha256,
        "stages": stages_meta, "certificate": certificate_records(design.certificate),
        "info": _jsonable(dict(design.info))})


def _read_meta(path: Path) -> dict[str, Any]:
    meta = parse_design_json(path)
    check_design_meta(path, meta)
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
    kind = parse_design_json(path).get("kind")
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
    path = Path(path)
    meta = _read_meta(path)
    arrays = read_design_arrays(path, meta)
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
        system = get_system(arrays)
        stages = []
        for i, st_meta in enumerate(meta["stages"], start=1):
            law_arrays = stage_law_arrays(arrays, i)
            law_cls = laws[st_meta["law"]]
            stages.append(DesignStage(
                L=arrays[f"stage{i}/L"], K=arrays[f"stage{i}/K"],
                **{name: get_polytope(arrays, f"stage{i}/{name}") for name in _SETS},
                law=law_cls.from_arrays(law_arrays)))
        certificate = tuple(InclusionCertificate(name=c["name"], margin=c["margin"],
                                                 stage=c["stage"], vertex=c["vertex"],
                                                 detail=c.get("detail", ""))
                            for c in meta["certificate"])
        return Design(kind=meta["kind"], system=system, Q=arrays["Q"], R=arrays["R"],
                      horizon=int(meta["horizon"]),
                      initial_error=get_polytope(arrays, "initial_error"),
                      stages=tuple(stages), terminal_set=get_polytope(arrays, "terminal_set"),
                      P_f=arrays["P_f"], K_f=arrays["K_f"], certificate=certificate,
                      safe_input=arrays["safe_input"], info=meta.get("info", {}))
    except DesignFileError:
        raise
    except (KeyError, TypeError, ValueError, TubeMPCError) as exc:
        raise DesignFileError(f"{path} is corrupt: {type(exc).__name__}: {exc}") from exc
