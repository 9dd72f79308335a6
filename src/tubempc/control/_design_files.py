"""The mechanics every design file shares, whatever its family (:mod:`tubempc.control.storage`,
:mod:`tubempc.scheduled.storage`, :mod:`tubempc.tracking.storage`).

A design file is ``<name>.json`` (format :data:`FORMAT_NAME`, a version, the kind, scalars, the
certificate and the SHA-256 of the arrays file) plus ``<name>.npz`` (the arrays, compressed,
read with ``allow_pickle=False``). From format version 2 the JSON also carries the SHA-256 of
its own canonical content under :data:`SHA_KEY` (:func:`content_sha256`). Both files are written
to temporary names and renamed into place (:func:`tubempc._files.atomic_write_bytes`), the
arrays first, so a design file never names arrays that are not yet on disk.

Each family keeps its own layout of arrays and meta keys (and so the exact bytes it wrote
before this module existed); what is here is only the part that is the same for all of them.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._files import atomic_write_bytes
from tubempc._json import dumps, jsonable
from tubempc.errors import DesignFileError
from tubempc.sets import Polytope

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "MIN_FORMAT_VERSION", "SHA_KEY", "PackedArrays",
           "content_sha256", "json_design_path", "put_polytope", "get_polytope", "put_system",
           "get_system", "certificate_records", "pack_arrays", "write_design_files",
           "parse_design_json", "check_design_meta", "read_design_arrays", "read_family_design",
           "stage_law_arrays"]

FORMAT_NAME = "tubempc-design"
FORMAT_VERSION = 2
#: The oldest format version any loader reads (version 1: no content checksum).
MIN_FORMAT_VERSION = 1
#: The meta key holding the checksum of the meta's own content (format version 2).
SHA_KEY = "sha256"
_SYSTEM_SETS = ("X", "U", "W", "V")


def content_sha256(meta: dict[str, Any]) -> str:
    """The SHA-256 of a design file's content without its own ``sha256`` key: canonical JSON
    (sorted keys, no spaces, strict), so a re-indented file keeps its checksum and any change
    of a value does not."""
    body = {k: v for k, v in meta.items() if k != SHA_KEY}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def json_design_path(path: str | Path) -> Path:
    """``path`` as a :class:`~pathlib.Path`, refused unless it names a ``.json`` file."""
    path = Path(path)
    if path.suffix != ".json":
        raise DesignFileError(f"a design file name ends in .json, got {path.name!r}")
    return path


def put_polytope(arrays: dict[str, np.ndarray], key: str, P: Polytope) -> None:
    """Store ``P`` as the arrays ``<key>/A`` and ``<key>/b``."""
    arrays[f"{key}/A"] = np.asarray(P.A)
    arrays[f"{key}/b"] = np.asarray(P.b)


def get_polytope(arrays: Any, key: str) -> Polytope:
    """The polytope stored by :func:`put_polytope` under ``key``."""
    return Polytope(arrays[f"{key}/A"], arrays[f"{key}/b"])


def put_system(arrays: dict[str, np.ndarray], system: Any) -> None:
    """Store an :class:`~tubempc.systems.LPVSystem` under ``system/``: its vertex matrices,
    nominal weights and the polytopes X, U, W, V."""
    arrays["system/A"], arrays["system/B"] = system.A, system.B
    arrays["system/C"], arrays["system/nominal"] = system.C, system.nominal_weights
    for name in _SYSTEM_SETS:
        put_polytope(arrays, f"system/{name}", getattr(system, name))


def get_system(arrays: Any) -> Any:
    """The :class:`~tubempc.systems.LPVSystem` stored by :func:`put_system` (built, and so
    checked, by its constructor)."""
    from tubempc.systems import LPVSystem

    return LPVSystem(A=list(arrays["system/A"]), B=list(arrays["system/B"]),
                     C=list(arrays["system/C"]),
                     **{name: get_polytope(arrays, f"system/{name}") for name in _SYSTEM_SETS},
                     nominal=arrays["system/nominal"])


def certificate_records(certificate: Any) -> list[dict[str, Any]]:
    """The meta records of a certificate (a sequence of
    :class:`~tubempc.sets.certificates.InclusionCertificate`)."""
    return [{"name": c.name, "margin": float(c.margin), "stage": c.stage, "vertex": c.vertex,
             "detail": c.detail} for c in certificate]


@dataclass(frozen=True)
class PackedArrays:
    """The compressed ``.npz`` bytes of a design's arrays, where they go, and their SHA-256
    (the ``arrays`` and ``arrays_sha256`` meta entries)."""

    path: Path
    blob: bytes
    sha256: str

    @property
    def name(self) -> str:
        """The file name the meta records under ``arrays`` (relative to the JSON file)."""
        return self.path.name


def pack_arrays(path: Path, arrays: dict[str, np.ndarray]) -> PackedArrays:
    """Compress ``arrays`` for the design file ``path`` (``.json``); the ``.npz`` goes beside
    it."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    blob = buf.getvalue()
    return PackedArrays(path=path.with_suffix(".npz"), blob=blob,
                        sha256=hashlib.sha256(blob).hexdigest())


def write_design_files(path: Path, packed: PackedArrays, meta: dict[str, Any]) -> Path:
    """Write the arrays and then ``meta`` (made strict JSON, sealed with its content checksum)
    atomically; returns ``path``."""
    meta = jsonable(meta)
    meta[SHA_KEY] = content_sha256(meta)
    atomic_write_bytes(packed.path, packed.blob)
    atomic_write_bytes(path, (dumps(meta) + "\n").encode())
    return path


def parse_design_json(path: Path) -> dict[str, Any]:
    """The meta of the design file ``path``: a JSON object whose ``format`` is
    :data:`FORMAT_NAME` (nothing else is checked here; see :func:`check_design_meta`).

    Raises
    ------
    DesignFileError
        No file, an unreadable one, not JSON, or not a tubempc design file.
    """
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
    return meta


def check_design_meta(path: Path, meta: dict[str, Any], *,
                      min_version: int = MIN_FORMAT_VERSION) -> None:
    """Check the format version of ``meta`` (``min_version`` .. :data:`FORMAT_VERSION`; a
    family that never wrote version 1 passes 2) and, from version 2, its content checksum.

    Raises
    ------
    DesignFileError
        An invalid, too old or too new version, or content that does not match its checksum.
    """
    version = meta.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < min_version:
        raise DesignFileError(f"{path}: invalid format version {version!r}")
    if version > FORMAT_VERSION:
        raise DesignFileError(f"{path} has format version {version}, newer than this tubempc "
                              f"reads ({FORMAT_VERSION}): upgrade tubempc")
    if version >= 2:
        try:
            ok = meta.get(SHA_KEY) == content_sha256(meta)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise DesignFileError(f"{path} was edited or is corrupt: the checksum of its "
                                  f"content ('{SHA_KEY}') differs; save the design again "
                                  "from Python or re-run `tubempc design`")


def read_design_arrays(path: Path, meta: dict[str, Any]) -> dict[str, np.ndarray]:
    """The arrays of the design file ``path``, read from the ``.npz`` its meta names after
    checking that file against the recorded SHA-256 (``allow_pickle=False``).

    Raises
    ------
    DesignFileError
        The arrays file is missing or unreadable, does not match the checksum, or is not an
        ``.npz``.
    """
    npz_path = path.parent / str(meta.get("arrays", ""))
    try:
        blob = npz_path.read_bytes()
    except OSError as exc:
        raise DesignFileError(f"the arrays of {path.name} ({npz_path}) cannot be read: "
                              f"{exc}") from exc
    if hashlib.sha256(blob).hexdigest() != meta.get("arrays_sha256"):
        raise DesignFileError(f"{npz_path.name} does not match {path.name} (checksum differs): "
                              "the files are corrupt or from different designs")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:  # matches its checksum, yet not an npz
        raise DesignFileError(f"{npz_path.name} is corrupt: {exc}") from exc


def read_family_design(path: Path, kind: str, family: str, *, min_version: int
                       ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The checked meta and arrays of a design file of one family (``kind``, named ``family``
    in the error): format, kind, version from ``min_version``, content and arrays checksums.

    Raises
    ------
    DesignFileError
        As :func:`parse_design_json`, :func:`check_design_meta` and
        :func:`read_design_arrays`, or when the file records another kind.
    """
    meta = parse_design_json(path)
    if meta.get("kind") != kind:
        raise DesignFileError(f"{path} is not a tubempc {family} design (kind "
                              f"{meta.get('kind')!r})")
    check_design_meta(path, meta, min_version=min_version)
    return meta, read_design_arrays(path, meta)


def stage_law_arrays(arrays: dict[str, np.ndarray], stage: int) -> dict[str, np.ndarray]:
    """The arrays a stage's law was saved as (``stage<i>/law/<key>``), by ``<key>``."""
    prefix = f"stage{stage}/law/"
    return {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
