"""Tracking design files: the format of :mod:`tubempc.control.storage` (versioned JSON with a
content checksum, arrays in a checksummed ``.npz``, no pickle, atomic writes), kind
``"tracking-tube"``, written after :mod:`tubempc.scheduled.storage`. :func:`load_tracking`
re-certifies what it reads (the tube conditions and TR-*): a loaded design never carries a
failing certificate.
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
from tubempc.control.laws import ExplicitLaw
from tubempc.control.storage import FORMAT_NAME, FORMAT_VERSION, content_sha256
from tubempc.errors import DesignFileError, TubeMPCError
from tubempc.sets import Polytope
from tubempc.tolerances import CERTIFICATE_MARGIN

__all__ = ["save_tracking", "load_tracking"]

_SHA_KEY = "sha256"
_STAGE_SETS = ("estimation_tube", "control_tube", "state_region", "input_region",
               "outer_region")


def _put(arrays: dict[str, np.ndarray], key: str, P: Polytope) -> None:
    arrays[f"{key}/A"], arrays[f"{key}/b"] = np.asarray(P.A), np.asarray(P.b)


def _get(arrays: Any, key: str) -> Polytope:
    return Polytope(arrays[f"{key}/A"], arrays[f"{key}/b"])


def save_tracking(design: Any, path: str | Path) -> Path:
    """Write ``design`` to ``path`` (``.json``) and its arrays beside it (``.npz``)."""
    path = Path(path)
    if path.suffix != ".json":
        raise DesignFileError(f"a design file name ends in .json, got {path.name!r}")
    s = design.system
    arrays: dict[str, np.ndarray] = {
        "system/A": s.A, "system/B": s.B, "system/C": s.C, "system/nominal": s.nominal_weights,
        "Q": design.Q, "R": design.R, "T": design.offset_weight, "P_f": design.P_f,
        "K_f": design.K_f, "safe_input": design.safe_input, "template": design.template,
        "steady/Mx": design.steady.Mx, "steady/Mu": design.steady.Mu,
        "steady/tracked": design.steady.tracked, "steady/G": design.steady.G}
    for name in ("X", "U", "W", "V"):
        _put(arrays, f"system/{name}", getattr(s, name))
    for key, P in (("initial_error", design.initial_error), ("terminal_set",
                   design.terminal_set), ("delta", design.delta),
                   ("theta_set", design.theta_set), ("reference_range", design.reference_range)):
        _put(arrays, key, P)
    for st in design.stages:
        arrays[f"stage{st.index}/L"], arrays[f"stage{st.index}/K"] = st.L, st.K
        for name in _STAGE_SETS:
            _put(arrays, f"stage{st.index}/{name}", getattr(st, name))
        for k, v in st.law.to_arrays().items():
            arrays[f"stage{st.index}/law/{k}"] = np.asarray(v)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    blob = buf.getvalue()
    npz_path = path.with_suffix(".npz")
    meta = jsonable({
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": design.kind,
        "horizon": design.horizon, "stages": design.n_stages,
        "terminal_fraction": design.terminal_fraction, "arrays": npz_path.name,
        "arrays_sha256": hashlib.sha256(blob).hexdigest(),
        "certificate": [{"name": c.name, "margin": float(c.margin), "stage": c.stage,
                         "vertex": c.vertex, "detail": c.detail} for c in design.certificate],
        "info": dict(design.info)})
    meta[_SHA_KEY] = content_sha256(meta)
    atomic_write_bytes(npz_path, blob)
    atomic_write_bytes(path, (dumps(meta) + "\n").encode())
    return path


def load_tracking(path: str | Path) -> Any:
    """Read a design written by :func:`save_tracking` and re-certify it.

    Raises
    ------
    DesignFileError
        Unreadable, foreign, edited or corrupt files, another design kind, or a certificate
        that no longer holds.
    """
    from tubempc.systems import LPVSystem
    from tubempc.tubes.sequence import certify_sequence

    from .design import KIND_TRACKING, TrackingDesign, TrackingStage, certify_tracking
    from .steady import SteadyStateMap

    path = Path(path)
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DesignFileError(f"cannot read a design from {path}: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME \
            or meta.get("kind") != KIND_TRACKING:
        raise DesignFileError(f"{path} is not a tubempc tracking design (kind "
                              f"{meta.get('kind') if isinstance(meta, dict) else None!r})")
    if meta.get(_SHA_KEY) != content_sha256(meta):
        raise DesignFileError(f"{path} was edited or is corrupt (content checksum differs)")
    npz_path = path.parent / str(meta.get("arrays", ""))
    try:
        blob = npz_path.read_bytes()
    except OSError as exc:
        raise DesignFileError(f"the arrays of {path.name} cannot be read: {exc}") from exc
    if hashlib.sha256(blob).hexdigest() != meta.get("arrays_sha256"):
        raise DesignFileError(f"{npz_path.name} does not match {path.name} (checksum differs)")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        system = LPVSystem(A=list(a["system/A"]), B=list(a["system/B"]),
                           C=list(a["system/C"]), X=_get(a, "system/X"), U=_get(a, "system/U"),
                           W=_get(a, "system/W"), V=_get(a, "system/V"),
                           nominal=a["system/nominal"])
        stages = []
        for i in range(1, int(meta["stages"]) + 1):
            prefix = f"stage{i}/law/"
            law = ExplicitLaw.from_arrays({k[len(prefix):]: v for k, v in a.items()
                                           if k.startswith(prefix)})
            stages.append(TrackingStage(index=i, L=a[f"stage{i}/L"], K=a[f"stage{i}/K"],
                                        law=law, **{name: _get(a, f"stage{i}/{name}")
                                                    for name in _STAGE_SETS}))
        steady = SteadyStateMap(Mx=a["steady/Mx"], Mu=a["steady/Mu"],
                                tracked=a["steady/tracked"], G=a["steady/G"])
        design = TrackingDesign(
            kind=KIND_TRACKING, system=system, Q=a["Q"], R=a["R"], offset_weight=a["T"],
            horizon=int(meta["horizon"]), initial_error=_get(a, "initial_error"),
            steady=steady, reference_range=_get(a, "reference_range"), stages=tuple(stages),
            terminal_set=_get(a, "terminal_set"), P_f=a["P_f"], K_f=a["K_f"],
            terminal_fraction=float(meta["terminal_fraction"]), delta=_get(a, "delta"),
            theta_set=_get(a, "theta_set"), template=a["template"], certificate=(),
            safe_input=a["safe_input"], info=dict(meta.get("info", {})))
        certificate = tuple(certify_sequence(design.to_tube_sequence())) + certify_tracking(
            system, design.stages[-1], design.K_f, steady, design.delta, design.theta_set)
    except (KeyError, ValueError, IndexError, TypeError, TubeMPCError) as exc:
        if isinstance(exc, DesignFileError):
            raise
        raise DesignFileError(f"{path}: corrupt tracking design ({exc})") from exc
    worst = min(certificate, key=lambda c: c.margin)
    if worst.margin < CERTIFICATE_MARGIN:
        raise DesignFileError(f"{path}: the loaded design fails its certificate ({worst.name}, "
                              f"stage {worst.stage}, vertex {worst.vertex}: margin "
                              f"{worst.margin:.3e})")
    from dataclasses import replace

    return replace(design, certificate=certificate)
