"""Scheduled design files: the format of :mod:`tubempc.control.storage` (versioned JSON with a
content checksum, arrays in a checksummed ``.npz``, no pickle, atomic writes), kind
``"scheduled-tube"``. :func:`tubempc.control.storage.load_design` rejects this kind by name
(a :class:`~tubempc.errors.DesignFileError`), and :func:`load_scheduled` re-certifies what it
reads: a loaded design never carries a failing certificate.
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

__all__ = ["save_scheduled", "load_scheduled"]

#: Scheduled designs were first saved in format version 2: every file carries its content
#: checksum.
_FIRST_VERSION = 2


def save_scheduled(design: Any, path: str | Path) -> Path:
    """Write ``design`` to ``path`` (``.json``) and its arrays beside it (``.npz``)."""
    path = json_design_path(path)
    arrays: dict[str, np.ndarray] = {}
    put_system(arrays, design.system)
    arrays.update({
        "Q": design.Q, "R": design.R, "cost_P": design.cost_P, "safe_input": design.safe_input,
        "observer_gains": design.observer_gains})
    put_polytope(arrays, "initial_error", design.initial_error)
    put_polytope(arrays, "estimation_tube", design.estimation_tube)
    put_polytope(arrays, "state_region", design.state_region)
    for i, st in enumerate(design.stages, start=1):
        put_polytope(arrays, f"stage{i}/domain", st.domain)
        put_polytope(arrays, f"stage{i}/law_domain", st.law_domain)
        put_polytope(arrays, f"stage{i}/estimation_tube", st.estimation_tube)
        for k, v in st.law.to_arrays().items():
            arrays[f"stage{i}/law/{k}"] = np.asarray(v)
    packed = pack_arrays(path, arrays)
    return write_design_files(path, packed, {
        "format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": design.kind,
        "horizon": design.horizon, "arrays": packed.name,
        "arrays_sha256": packed.sha256,
        "stages": [{"law": st.law.kind} for st in design.stages],
        "certificate": certificate_records(design.certificate), "info": dict(design.info)})


def load_scheduled(path: str | Path) -> Any:
    """Read a design written by :func:`save_scheduled` and re-certify it.

    Raises
    ------
    DesignFileError
        Unreadable, foreign, edited or corrupt files, another design kind, or a certificate
        that no longer holds.
    """
    from tubempc.scheduled.certificate import certify_scheduled
    from tubempc.scheduled.design import KIND_SCHEDULED, ScheduledDesign, ScheduledStage

    path = Path(path)
    meta, a = read_family_design(path, KIND_SCHEDULED, "scheduled", min_version=_FIRST_VERSION)
    try:
        system = get_system(a)
        St, L = get_polytope(a, "estimation_tube"), np.array(a["observer_gains"])
        L.setflags(write=False)
        stages = []
        for i in range(1, len(meta["stages"]) + 1):
            law = ExplicitLaw.from_arrays(stage_law_arrays(a, i))
            stages.append(ScheduledStage(
                index=i, domain=get_polytope(a, f"stage{i}/domain"),
                law_domain=get_polytope(a, f"stage{i}/law_domain"), law=law,
                estimation_tube=get_polytope(a, f"stage{i}/estimation_tube"), L=L))
        initial_error = get_polytope(a, "initial_error")
        certificate = certify_scheduled(system, list(L), initial_error, stages)
        design = ScheduledDesign(
            kind=KIND_SCHEDULED, system=system, Q=a["Q"], R=a["R"],
            horizon=int(meta["horizon"]), initial_error=initial_error, observer_gains=L,
            estimation_tube=St, state_region=get_polytope(a, "state_region"), stages=tuple(stages),
            cost_P=a["cost_P"], certificate=certificate, safe_input=a["safe_input"],
            info=dict(meta.get("info", {})))
    except (KeyError, ValueError, IndexError, TypeError, TubeMPCError) as exc:
        if isinstance(exc, DesignFileError):
            raise
        raise DesignFileError(f"{path}: corrupt scheduled design ({exc})") from exc
    worst = min(certificate, key=lambda c: c.margin)
    if worst.margin < CERTIFICATE_MARGIN:
        raise DesignFileError(f"{path}: the loaded design fails its certificate ({worst.name}, "
                              f"stage {worst.stage}: margin {worst.margin:.3e})")
    return design
