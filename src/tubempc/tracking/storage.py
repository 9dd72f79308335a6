"""Tracking design files: the format of :mod:`tubempc.control.storage` (versioned JSON with a
content checksum, arrays in a checksummed ``.npz``, no pickle, atomic writes), kind
``"tracking-tube"``, written after :mod:`tubempc.scheduled.storage`. :func:`load_tracking`
re-certifies what it reads (the tube conditions and TR-*): a loaded design never carries a
failing certificate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tubempc.control._design_files import (
    FORMAT_NAME,
    FORMAT_VERSION,
    certificate_records,
    get_polytope,
    get_system,
    json_design_path,
    pack_arrays,
    put_polytope,
    put_system,
    read_family_design,
    stage_law_arrays,
    write_design_files,
)
from tubempc.control.laws import ExplicitLaw
from tubempc.errors import DesignFileError, TubeMPCError
from tubempc.tolerances import CERTIFICATE_MARGIN

__all__ = ["save_tracking", "load_tracking"]

#: Tracking designs were first saved in format version 2: every file carries its content
#: checksum.
_FIRST_VERSION = 2

_STAGE_SETS = ("estimation_tube", "control_tube", "state_region", "input_region",
               "outer_region")


def save_tracking(design: Any, path: str | Path) -> Path:
    """Write ``design`` to ``path`` (``.json``) and its arrays beside it (``.npz``)."""
    path = json_design_path(path)
    arrays: dict[str, np.ndarray] = {}
    put_system(arrays, design.system)
    arrays.update({
        "Q": design.Q, "R": design.R, "T": design.offset_weight, "P_f": design.P_f,
        "K_f": design.K_f, "safe_input": design.safe_input, "template": design.template,
        "steady/Mx": design.steady.Mx, "steady/Mu": design.steady.Mu,
        "steady/tracked": design.steady.tracked, "steady/G": design.steady.G})
    for key, P in (("initial_error", design.initial_error), ("terminal_set",
                   design.terminal_set), ("delta", design.delta),
                   ("theta_set", design.theta_set), ("reference_range", design.reference_range)):
        put_polytope(arrays, key, P)
    for st in design.stages:
        arrays[f"stage{st.index}/L"], arrays[f"stage{st.index}/K"] = st.L, st.K
        for name in _STAGE_SETS:
            put_polytope(arrays, f"stage{st.index}/{name}", getattr(st, name))
        for k, v in st.law.to_arrays().items():
            arrays[f"stage{st.index}/law/{k}"] = np.asarray(v)
    packed = pack_arrays(path, arrays)
    return write_design_files(path, packed, {
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": design.kind,
        "horizon": design.horizon, "stages": design.n_stages,
        "terminal_fraction": design.terminal_fraction, "arrays": packed.name,
        "arrays_sha256": packed.sha256,
        "certificate": certificate_records(design.certificate), "info": dict(design.info)})


def load_tracking(path: str | Path) -> Any:
    """Read a design written by :func:`save_tracking` and re-certify it.

    Raises
    ------
    DesignFileError
        Unreadable, foreign, edited or corrupt files, another design kind, or a certificate
        that no longer holds.
    """
    from tubempc.tubes.sequence import certify_sequence

    from .design import KIND_TRACKING, TrackingDesign, TrackingStage, certify_tracking
    from .steady import SteadyStateMap

    path = Path(path)
    meta, a = read_family_design(path, KIND_TRACKING, "tracking", min_version=_FIRST_VERSION)
    try:
        system = get_system(a)
        stages = []
        for i in range(1, int(meta["stages"]) + 1):
            law = ExplicitLaw.from_arrays(stage_law_arrays(a, i))
            stages.append(TrackingStage(index=i, L=a[f"stage{i}/L"], K=a[f"stage{i}/K"],
                                        law=law, **{name: get_polytope(a, f"stage{i}/{name}")
                                                    for name in _STAGE_SETS}))
        steady = SteadyStateMap(Mx=a["steady/Mx"], Mu=a["steady/Mu"],
                                tracked=a["steady/tracked"], G=a["steady/G"])
        design = TrackingDesign(
            kind=KIND_TRACKING, system=system, Q=a["Q"], R=a["R"], offset_weight=a["T"],
            horizon=int(meta["horizon"]), initial_error=get_polytope(a, "initial_error"),
            steady=steady, reference_range=get_polytope(a, "reference_range"), stages=tuple(stages),
            terminal_set=get_polytope(a, "terminal_set"), P_f=a["P_f"], K_f=a["K_f"],
            terminal_fraction=float(meta["terminal_fraction"]), delta=get_polytope(a, "delta"),
            theta_set=get_polytope(a, "theta_set"), template=a["template"], certificate=(),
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
