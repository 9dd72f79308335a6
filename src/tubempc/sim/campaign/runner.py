"""Campaign execution: chunks of vectorised runs on a Dask cluster, streamed to Parquet.

A campaign of ``runs`` runs is cut into chunks of ``chunk_size`` consecutive runs. Run r has
the scenario family ``families[r % F]``, so the families are mixed inside every chunk (a
campaign of F runs or more runs every family, whatever the chunk size). Inside chunk c, the runs
of family f have their own generator, ``SeedSequence(seed, spawn_key=(c, f))``, so a chunk's
result depends on (config, c) only: the first chunks of a campaign of N runs are those
of a campaign of 2N runs, any cluster computes the same numbers, and an interrupted campaign
resumes by computing only the chunks missing on disk (:mod:`tubempc.sim.campaign.storage`).

The work unit sent to a worker is the design's saved files as bytes (scattered once to every
worker) and a :class:`ChunkSpec`: no live object crosses the process boundary, so a remote
``--scheduler`` cluster works as the default local one does. The driver writes each chunk's
file as soon as its future completes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.sim.campaign import storage
from tubempc.sim.campaign.families import FAMILIES, make_sampler, sample_initial
from tubempc.sim.campaign.model import BatchModel, batch_model
from tubempc.sim.campaign.scheduled import ScheduledBatchModel
from tubempc.sim.campaign.tracking import (
    DEFAULT_REFERENCE_PERIOD,
    DEFAULT_SETTLE,
    DEFAULT_UNREACHABLE,
    TRACKING_CONDITIONS,
    TrackingBatchModel,
    check_reference_options,
    sample_references,
    sample_tracking_initial,
    simulate_tracking_batch,
    tracking_columns,
)
from tubempc.sim.campaign.vectorized import CONDITIONS, MARGIN_CONDITIONS, simulate_batch
from tubempc.tolerances import SIM_FLAG_TOL

__all__ = ["CampaignConfig", "ChunkSpec", "run_campaign", "run_chunk", "design_payload",
           "worst_order",
           "MAX_RUNS", "MAX_STEPS"]

#: Bounds of a campaign's size: beyond them a typo (an extra 0) would run for days.
MAX_RUNS = 100_000_000
MAX_STEPS = 100_000


def _int(value: Any, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not lo <= value <= hi:
        raise DimensionError(f"{name} must be an integer in {lo}..{hi}; got {value!r}")
    return int(value)


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign runs (everything but the design and the cluster).

    Parameters
    ----------
    runs, steps:
        Number of closed-loop runs and steps per run.
    chunk_size:
        Runs per chunk (the unit of work, of storage and of resumption).
    families:
        Scenario families (keys of :data:`~tubempc.sim.campaign.families.FAMILIES`), cycled
        over the runs: run r has family ``families[r % len(families)]``.
    seed:
        Base seed of every chunk's generator.
    error:
        Initial estimation errors ``"uniform"`` in X0_err or at its ``"vertices"``; the
        adversarial family always starts at the vertices.
    keep_worst:
        Worst runs of each chunk stored step by step (for the plots).
    tol:
        Flag threshold on the margins (``SIM_FLAG_TOL``).
    reference_period, settle, unreachable:
        Tracking designs only (``None`` otherwise; :func:`run_campaign` fills in the defaults
        of :mod:`tubempc.sim.campaign.tracking` for a tracking design): the mean hold of a
        reference level (geometric), the hold after which a segment's end is checked for
        settling, and the share of levels drawn among the unreachable references.
    """

    runs: int
    steps: int
    chunk_size: int = 2000
    families: tuple[str, ...] = tuple(FAMILIES)
    seed: int = 0
    error: str = "uniform"
    keep_worst: int = 3
    tol: float = SIM_FLAG_TOL
    reference_period: float | None = None
    settle: int | None = None
    unreachable: float | None = None

    def __post_init__(self) -> None:
        _int(self.runs, "runs", 1, MAX_RUNS)
        _int(self.steps, "steps", 1, MAX_STEPS)
        _int(self.chunk_size, "chunk_size", 1, 1_000_000)
        _int(self.seed, "seed", 0, 2**63 - 1)
        _int(self.keep_worst, "keep_worst", 0, 1000)
        fams = tuple(self.families) if not isinstance(self.families, str) else (self.families,)
        if not fams:
            raise DimensionError("families must name at least one scenario family")
        for f in fams:
            if f not in FAMILIES:
                raise DimensionError(f"unknown scenario family {f!r}; choose from "
                                     f"{', '.join(FAMILIES)}")
        object.__setattr__(self, "families", fams)
        if self.error not in ("uniform", "vertices"):
            raise DimensionError(f"error must be 'uniform' or 'vertices'; got {self.error!r}")
        tol = float(self.tol)
        if not np.isfinite(tol) or tol < 0.0:
            raise DimensionError(f"tol must be finite and >= 0; got {self.tol!r}")
        check_reference_options(self.reference_period, self.settle, self.unreachable)

    @property
    def tracking(self) -> tuple[float, int, float] | None:
        """(reference_period, settle, unreachable), or None for a regulation campaign."""
        if self.reference_period is None and self.settle is None and self.unreachable is None:
            return None
        return (float(DEFAULT_REFERENCE_PERIOD if self.reference_period is None
                      else self.reference_period),
                int(DEFAULT_SETTLE if self.settle is None else self.settle),
                float(DEFAULT_UNREACHABLE if self.unreachable is None else self.unreachable))

    @property
    def n_chunks(self) -> int:
        return -(-self.runs // self.chunk_size)

    def chunk(self, index: int) -> ChunkSpec:
        if not 0 <= index < self.n_chunks:
            raise DimensionError(f"chunk index must be in 0..{self.n_chunks - 1}; got {index}")
        start = index * self.chunk_size
        return ChunkSpec(index=index, start=start,
                         runs=min(self.chunk_size, self.runs - start), steps=self.steps,
                         families=self.families, seed=self.seed, error=self.error,
                         keep_worst=self.keep_worst, tol=float(self.tol),
                         tracking=self.tracking)

    def identity(self) -> dict[str, Any]:
        """The fields a resumed campaign must share with the one on disk (not ``runs``; the
        tracking options only when set, so a regulation campaign's identity is unchanged)."""
        d = asdict(self)
        d.pop("runs")
        d["families"] = list(self.families)
        for key in ("reference_period", "settle", "unreachable"):
            if d[key] is None:
                d.pop(key)
        return d


@dataclass(frozen=True)
class ChunkSpec:
    """One unit of work: runs ``start .. start + runs - 1``, run r of family
    ``families[r % len(families)]`` (the adversarial family starts at the initial-error set's
    vertices, whatever ``error`` says)."""

    index: int
    start: int
    runs: int
    steps: int
    families: tuple[str, ...]
    seed: int
    error: str
    keep_worst: int
    tol: float
    tracking: tuple[float, int, float] | None = None

    def family_of(self, run: np.ndarray) -> np.ndarray:
        """Position in :attr:`families` of each (global) run index."""
        return np.asarray(run, dtype=np.int64) % len(self.families)


def design_payload(design: Any) -> tuple[bytes, bytes]:
    """The design's saved files (JSON, npz) as bytes: what workers receive."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(design.save(Path(tmp) / "design.json"))
        return path.read_bytes(), path.with_suffix(".npz").read_bytes()


_DESIGNS: dict[str, Any] = {}


def _load_payload(payload: tuple[bytes, bytes]) -> Any:
    """The design of a payload, loaded once per worker process (cached by checksum)."""
    from tubempc.control.storage import load_any_design

    key = hashlib.sha256(payload[0]).hexdigest()
    if key not in _DESIGNS:
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "design.json").write_bytes(payload[0])
            (Path(tmp) / "design.npz").write_bytes(payload[1])
            _DESIGNS[key] = batch_model(load_any_design(Path(tmp) / "design.json"))
    return _DESIGNS[key]


def worst_order(violations: np.ndarray, estimation: np.ndarray, state: np.ndarray
                ) -> np.ndarray:
    """Runs from worst to best: most violated steps, then the smallest estimation-tube margin
    (the error closest to leaving its tube), then the smallest state margin (closest to leaving
    X); margins are positive where the condition holds. (The input and control-tube margins
    sit at CONSTRAINT_SHRINK in nearly every run, where the optimiser's constraint is active,
    so they do not tell runs apart.)"""
    return np.lexsort((state, estimation, -violations))


def _run_family(model: BatchModel, spec: ChunkSpec, position: int, run_ids: np.ndarray,
                plant: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """The runs ``run_ids`` of family ``spec.families[position]``: (runs table, worst runs
    step by step, the worst-first order of the picked runs' keys)."""
    family = spec.families[position]
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed,
                                                       spawn_key=(spec.index, position)))
    error = "vertices" if family == "adversarial" else spec.error
    R = int(run_ids.size)
    tracking = isinstance(model, TrackingBatchModel)
    if tracking:
        x0, xhat0 = sample_tracking_initial(model, R, rng, error=error)
    else:
        x0, xhat0 = sample_initial(model, R, rng, error=error)
    sampler = make_sampler(family)
    true_plant = None
    if plant is not None:
        sampler, true_plant = plant.sampler(sampler), plant(model)
    outcome = None
    if tracking:
        period, settle, unreachable = spec.tracking or (DEFAULT_REFERENCE_PERIOD,
                                                        DEFAULT_SETTLE, DEFAULT_UNREACHABLE)
        # the reference signals have their own stream: a run's references do not depend on
        # how many (lam, w, v) draws its family makes
        ref_rng = np.random.default_rng(np.random.SeedSequence(
            spec.seed, spawn_key=(spec.index, position, 1)))
        refs = sample_references(model, R, spec.steps, ref_rng, period=period,
                                 unreachable=unreachable)
        res, outcome = simulate_tracking_batch(model, x0, xhat0, spec.steps, sampler, refs,
                                               rng=rng, plant=true_plant,
                                               record=spec.keep_worst > 0, tol=spec.tol,
                                               settle=settle)
    else:
        res = simulate_batch(model, x0, xhat0, spec.steps, sampler, rng=rng,
                             plant=true_plant, record=spec.keep_worst > 0, tol=spec.tol)
    cols: dict[str, np.ndarray] = {
        "run": run_ids, "chunk": np.full(R, spec.index, dtype=np.int64),
        "family": np.array([family] * R, dtype=object),
        "n_steps": res.n_steps, "first_violation": res.first_violation,
        "admissible_margin": res.admissible_margin, "nominal_cost": res.nominal_cost,
        "true_cost": res.true_cost,
    }
    for d in range(model.nx):
        cols[f"x0_{d}"] = res.x0[:, d]
        cols[f"xhat0_{d}"] = res.xhat0[:, d]
    for c, name in enumerate(CONDITIONS):
        cols[f"viol_{name}"] = res.violations[:, c]
    for c, name in enumerate(MARGIN_CONDITIONS):
        cols[f"margin_{name}"] = res.worst_margin[:, c]
    n_viol = res.violations.sum(axis=1)
    if outcome is not None:
        cols.update(tracking_columns(outcome))
        n_viol = n_viol + outcome.value_violations
        fv, fo = res.first_violation, outcome.first_value_violation
        cols["first_violation"] = np.where((fv < 0) | ((fo >= 0) & (fo < fv)), fo, fv)
    worst: dict[str, list[np.ndarray]] = {}
    pick = np.zeros(0, dtype=np.int64)
    if spec.keep_worst > 0:
        tr = dict(res.trajectories)
        if outcome is not None:
            tr["r"], tr["theta"] = outcome.references, outcome.thetas
            tr["yr"], tr["gtheta"] = tr["x"] @ model.E.T, outcome.thetas @ model.G.T
        pick = worst_order(n_viol, res.worst_margin[:, 2],
                           res.worst_margin[:, 0])[:spec.keep_worst]
        T = tr["x"].shape[0]
        for r in pick:
            rows = {"run": np.full(T, run_ids[r]), "k": np.arange(T),
                    "active": np.append(tr["active"][:, r], False) if T > 1
                    else np.zeros(T, dtype=bool)}
            keys = [("x", model.nx), ("xhat", model.nx), ("xbar", model.nx), ("u", model.nu)]
            if outcome is not None:
                keys += [("r", model.n_reference), ("theta", model.n_theta),
                         ("yr", model.n_reference), ("gtheta", model.n_reference)]
            for key, width in keys:
                arr = tr[key][:, r]
                if arr.shape[0] < T:                                  # per-step: pad the end
                    arr = np.vstack([arr, np.full((T - arr.shape[0], width), np.nan)])
                for d in range(width):
                    rows[f"{key}_{d}"] = arr[:, d]
            for k, v in rows.items():
                worst.setdefault(k, []).append(np.asarray(v))
    return cols, {k: np.concatenate(v) for k, v in worst.items()}, run_ids[pick]


def run_chunk(payload: Any, spec: ChunkSpec, plant: Any = None) -> dict[str, Any]:
    """Simulate one chunk (on a worker) and return its runs table and worst trajectories.

    The chunk's runs are split by family (run r has family ``families[r % F]``); each
    family's runs are one vectorised batch with its own generator. The runs table is in run
    order; the worst runs are the chunk's ``keep_worst`` worst over all its families.

    ``payload`` is :func:`design_payload`'s bytes, or a design / BatchModel (threads, tests).
    ``plant`` is ``None`` (the design's LPV model) or a picklable plant factory of
    :mod:`tubempc.sim.campaign.case_plants`: ``plant(model)`` is the true plant and
    ``plant.sampler(s)`` the family sampler made consistent with it.
    """
    t0 = time.perf_counter()
    if isinstance(payload, tuple):
        model = _load_payload(payload)
    else:
        model = payload if isinstance(payload, (BatchModel, ScheduledBatchModel)) \
            else batch_model(payload)
    run_ids = np.arange(spec.start, spec.start + spec.runs, dtype=np.int64)
    positions = spec.family_of(run_ids)
    parts, worst_parts, picked = [], [], []
    for position in range(len(spec.families)):
        ids = run_ids[positions == position]
        if ids.size == 0:
            continue
        cols, worst, pick = _run_family(model, spec, position, ids, plant)
        parts.append(cols)
        worst_parts.append(worst)
        picked.append(pick)
    order = np.argsort(np.concatenate([p["run"] for p in parts]), kind="stable")
    runs = {k: np.concatenate([p[k] for p in parts])[order] for k in parts[0]}
    worst: dict[str, np.ndarray] = {}
    if spec.keep_worst > 0 and picked:
        # the chunk's worst over its families, in the same order as within a family
        cand = np.concatenate(picked)
        index = {int(r): i for i, r in enumerate(runs["run"])}
        rows = np.array([index[int(r)] for r in cand], dtype=np.int64)
        viol = sum(runs[f"viol_{c}"][rows] for c in CONDITIONS + TRACKING_CONDITIONS
                   if f"viol_{c}" in runs)
        best = cand[worst_order(np.asarray(viol), runs["margin_estimation_error_in_tube"][rows],
                                runs["margin_x_in_X"][rows])[:spec.keep_worst]]
        merged = {k: np.concatenate([w[k] for w in worst_parts if w]) for k in
                  next(w for w in worst_parts if w)}
        keep = np.isin(merged["run"], best)
        worst = {k: v[keep] for k, v in merged.items()}
    return {"index": spec.index, "runs": runs, "worst": worst,
            "seconds": time.perf_counter() - t0, "run_steps": int(runs["n_steps"].sum())}


def _design_sha(payload: tuple[bytes, bytes]) -> str:
    """A fingerprint of the design's content: every array (name, dtype, shape, bytes) and the
    JSON metadata without its timings (``info``) and file checksum. Not the files' bytes: the
    npz's zip entries carry their write time and ``info`` the design's run times, so the same
    design saved twice gives different bytes, and a resumed campaign must recognise it."""
    import io
    import json

    h = hashlib.sha256()
    meta = json.loads(payload[0])
    for key in ("info", "arrays_sha256", "sha256"):
        meta.pop(key, None)
    h.update(json.dumps(meta, sort_keys=True).encode())
    with np.load(io.BytesIO(payload[1]), allow_pickle=False) as z:
        for name in sorted(z.files):
            a = z[name]
            h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _prepare(out: Path, config: CampaignConfig, sha: str, design_meta: dict[str, Any]
             ) -> dict[str, Any]:
    """Check a folder to resume against this campaign, or describe a new one (nothing is
    written here: a bad request leaves no file behind)."""
    meta = storage.read_manifest(out)
    if meta is None:
        if out.exists() and not out.is_dir():
            raise DimensionError(f"--out {out} exists and is not a folder")
        if out.is_dir() and any(out.iterdir()):
            raise DimensionError(f"--out {out} is a non-empty folder without a campaign "
                                 "manifest; give a new or empty folder")
        return {"format": storage.FORMAT_NAME, "version": storage.FORMAT_VERSION,
                "config": config.identity(), "design_sha256": sha, "design": design_meta,
                "sessions": []}
    if meta.get("design_sha256") != sha:
        raise DimensionError(f"{out} holds a campaign of another design (checksum differs); "
                             "give a new --out")
    old = meta.get("config", {})
    new = config.identity()
    diff = [k for k in new if old.get(k) != new[k]]
    if diff:
        raise DimensionError(f"{out} holds a campaign with other settings ("
                             + ", ".join(f"{k}: {old.get(k)!r} on disk, {new[k]!r} now"
                                         for k in diff) + "); give a new --out")
    return meta


@dataclass
class _Session:
    started: float = field(default_factory=time.time)
    chunks: int = 0
    run_steps: int = 0
    compute_seconds: float = 0.0


def run_campaign(design: Any, out: str | Path, config: CampaignConfig, *,
                 scheduler: str | None = None, n_workers: int = 2, processes: bool = True,
                 client: Any = None, progress: Callable[[int, int], None] | None = None,
                 plots: bool = True, design_meta: dict[str, Any] | None = None,
                 plant: Any = None) -> dict[str, Any]:
    """Run (or resume) a campaign of ``design`` into the folder ``out`` and summarise it.

    Parameters
    ----------
    design:
        A :class:`~tubempc.control.Design`, a scheduled or a tracking design (saved into
        ``out/design/``; a scheduled one runs the vectorised loop of
        :mod:`tubempc.sim.campaign.scheduled`, a tracking one that of
        :mod:`tubempc.sim.campaign.tracking` with random reference steps).
    out:
        The campaign folder (new, empty, or one this campaign wrote: then it resumes).
    config:
        The :class:`CampaignConfig`.
    scheduler:
        Address of a running Dask scheduler (``tcp://host:8786``); ``None``: a
        ``LocalCluster`` of ``n_workers`` single-threaded workers (``processes=False``: threads).
    client:
        An existing ``distributed.Client`` (overrides ``scheduler``).
    progress:
        Called as ``progress(done, total)`` after each chunk is written; an exception it raises
        (e.g. ``KeyboardInterrupt``) stops the campaign, keeping what is on disk.
    plots:
        Write the histograms and worst-trajectory figures.
    design_meta:
        What to record about the design in the manifest (case, controller, path).

    Returns
    -------
    dict
        The summary (also written to ``out/summary.json``).

    Raises
    ------
    DimensionError
        If ``out`` holds something else, or a campaign with other settings or another design;
        reference options in ``config`` for a design that is not a tracking design.
    """
    from tubempc.sim.campaign.summary import write_summary

    if not isinstance(config, CampaignConfig):
        raise DimensionError(f"config must be a CampaignConfig; got {type(config).__name__}")
    _int(n_workers, "n_workers", 1, 1024)
    model = batch_model(design)               # validate before anything is written
    config = _with_reference_options(config, isinstance(model, TrackingBatchModel),
                                     getattr(design, "kind", type(design).__name__))
    out = Path(out)
    payload = design_payload(design)
    sha = _design_sha(payload)
    # the plant is part of what a resumed campaign must share (a different truth is refused)
    sha = sha if plant is None else hashlib.sha256(
        (sha + type(plant).__name__).encode()).hexdigest()
    meta = _prepare(out, config, sha, dict(design_meta or {}, kind=getattr(design, "kind", ""),
                                           plant=type(plant).__name__ if plant else "lpv"))
    done = storage.done_chunks(out)
    pending = [c for c in range(config.n_chunks) if c not in done]
    session = _Session()
    t0 = time.perf_counter()
    # connect (or start the local cluster) before writing: a wrong address leaves no file
    connection = _connect(scheduler, n_workers, processes, client) if pending else None
    try:
        out.mkdir(parents=True, exist_ok=True)
        storage.clean_temporaries(out)
        if not (out / "design" / "design.json").exists():
            storage.atomic_write_bytes(out / "design" / "design.npz", payload[1])
            storage.atomic_write_bytes(out / "design" / "design.json", payload[0])
        storage.write_manifest(out, meta)
        if connection is not None:
            _execute(connection[0], payload, config, pending, out, session, progress,
                     len(done), plant)
    finally:
        try:
            if out.is_dir():
                meta["sessions"].append({"started": session.started, "chunks": session.chunks,
                                         "run_steps": session.run_steps,
                                         "wall_seconds": time.perf_counter() - t0,
                                         "compute_seconds": session.compute_seconds})
                storage.write_manifest(out, meta)
        finally:
            if connection is not None:
                _disconnect(*connection)
    return write_summary(out, config, plots=plots)


def _with_reference_options(config: CampaignConfig, tracking: bool, kind: str
                            ) -> CampaignConfig:
    """A tracking design's config with every reference option set (defaults filled in, so
    the manifest records what ran); the options on any other design are refused by name."""
    if not tracking:
        flags = {"reference_period": "--reference-period", "settle": "--settle-steps",
                 "unreachable": "--unreachable-fraction"}
        given = [f"{flag} ({name})" for name, flag in flags.items()
                 if getattr(config, name) is not None]
        if given:
            raise DimensionError(f"{', '.join(given)}: reference options are for tracking "
                                 f"designs; this design is of kind {kind!r}")
        return config
    period, settle, unreachable = config.tracking or (DEFAULT_REFERENCE_PERIOD,
                                                      DEFAULT_SETTLE, DEFAULT_UNREACHABLE)
    return dataclasses.replace(config, reference_period=period, settle=settle,
                               unreachable=unreachable)


#: Seconds to wait for a --scheduler to answer before giving up (a wrong address is bad input).
SCHEDULER_TIMEOUT_S = 10.0


def _connect(scheduler: str | None, n_workers: int, processes: bool, client: Any
             ) -> tuple[Any, Any, bool]:
    """(client, own local cluster or None, whether the client is ours to close)."""
    if client is not None:
        return client, None, False
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise DimensionError("campaigns run on Dask: pip install 'tubempc[campaign]'") from exc
    if scheduler is not None:
        try:
            return Client(scheduler, timeout=SCHEDULER_TIMEOUT_S), None, True
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise DimensionError(f"--scheduler {scheduler!r}: no Dask scheduler answered "
                                 f"within {SCHEDULER_TIMEOUT_S:g} s ({type(exc).__name__}: "
                                 f"{exc})") from exc
    # many tiny matrices: threaded BLAS only thrashes (see the Makefile)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=processes,
                           dashboard_address=":0", silence_logs=40)
    return Client(cluster), cluster, True


def _disconnect(client: Any, cluster: Any, own: bool) -> None:
    if own:
        client.close()
    if cluster is not None:
        cluster.close()


def _execute(client: Any, payload: tuple[bytes, bytes], config: CampaignConfig,
             pending: list[int], out: Path, session: _Session, progress: Any,
             already: int, plant: Any = None) -> None:
    from distributed import as_completed

    futures: list[Any] = []
    try:
        remote = client.scatter(payload, broadcast=True)
        futures = [client.submit(run_chunk, remote, config.chunk(c), plant, pure=False)
                   for c in pending]
        total = config.n_chunks
        for fut in as_completed(futures):
            res = fut.result()
            idx = int(res["index"])
            if res["worst"]:
                storage.write_table(storage.worst_path(out, idx), res["worst"])
            storage.write_table(storage.chunk_path(out, idx), res["runs"])
            session.chunks += 1
            session.run_steps += int(res["run_steps"])
            session.compute_seconds += float(res["seconds"])
            if progress is not None:
                progress(already + session.chunks, total)
    finally:
        for fut in futures:
            fut.cancel()
