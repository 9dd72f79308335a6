"""The numbers the firmware needs, taken out of a :class:`~tubempc.control.Design`.

:func:`firmware_tables` flattens every stage's explicit law (point-location tree of Tøndel,
Johansen and Bemporad (2003), "Evaluation of piecewise affine control via binary search tree",
Automatica 39:945-950, plus the regions' H-representations and affine laws) into a handful of
global arrays with per-stage offsets, so that the generated C walks one set of tables with
loops (no per-stage code, no recursion) and every index fits a fixed integer type.

The flattening keeps the order of everything the Python controller iterates over (tree nodes,
the regions of a leaf, the rows of a region), because the firmware must mirror
:meth:`tubempc.mpqp.PWASolution.evaluate` decision for decision.

Two families are flattened (``FirmwareTables.family``, the design's ``kind``): the tube family
(``offline-tube``: the law gives z = (xbar_0, ubar_0), one observer gain L_i and feedback K_i
per stage) and the scheduled family (``scheduled-tube``, docs/theory.md "Scheduled tubes": the
law kappa_i gives u directly, the observer gains L_j are per vertex). A scheduled law is stored
as z = (0, u) with K_i = 0, so the composed law of :mod:`tubempc.codegen.compact`,
F = G_u + K_i (I - G_x), is G_u exactly and both families share one table format.

The tracking family (``tracking-tube``, docs/theory.md "Tracking", Limon et al. 2008, 2010)
has laws in the parameter p = (xhat, r) of dimension ``n_param = nx + nr``: the tree, the
region rows and the gains act on p, the law gives (xbar_0, ubar_0, theta) of which the
firmware keeps (xbar_0, ubar_0), and the reference range (normalised rows ``ref_A r <=
ref_b``) is a table so the firmware can refuse a reference outside it as the Python
controller does. For the other families ``n_param = nx`` and ``nr = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc._validation import readonly as _ro
from tubempc.errors import CodegenError, DimensionError
from tubempc.tolerances import (
    CODEGEN_FLOAT32_REGION_REL_TOL,
    CODEGEN_FLOAT32_SIMPLEX_TOL,
    SIMPLEX_TOL,
)

__all__ = ["CodegenError", "FirmwareTables", "LawDesign", "firmware_tables", "law_design",
           "region_tolerance",
           "PRECISIONS", "SCHEDULED_FAMILY", "TRACKING_FAMILY"]

#: Supported working precisions of the generated C.
PRECISIONS = ("float32", "float64")
#: The design kind of the scheduled family (tubempc.scheduled.design.KIND_SCHEDULED).
SCHEDULED_FAMILY = "scheduled-tube"
#: The design kind of the tracking family (tubempc.tracking.design.KIND_TRACKING).
TRACKING_FAMILY = "tracking-tube"



def region_tolerance(solution: Any) -> float:
    """The absolute region-membership tolerance :meth:`PWASolution.evaluate` uses
    (:attr:`PWASolution.region_tolerance`: MPQP_REGION_TOL scaled by the problem's size)."""
    return float(solution.region_tolerance)


@dataclass(frozen=True)
class FirmwareTables:
    """Flattened, read-only tables of a design (see the module docstring).

    Tree children are coded as in :class:`~tubempc.mpqp.PointLocationTree` but with *global*
    indices: ``c >= 0`` a node of ``node_normals``, ``c < 0`` the leaf ``-(c + 1)`` of
    ``leaf_start``. ``stage_root[s]`` is the node where stage ``s`` (0-based) starts.
    ``leaf_items[leaf_start[l]:leaf_start[l+1]]`` are global region indices in the order the
    Python evaluator checks them; region ``r`` has rows ``row_start[r]:row_start[r+1]`` of
    ``row_H``/``row_h`` and the law ``z = gain[r] x + offset[r]``, z = (xbar_0, ubar_0).
    """

    nx: int
    nu: int
    ny: int
    nv: int
    n_stages: int
    A: np.ndarray  # (nv, nx, nx)
    B: np.ndarray  # (nv, nx, nu)
    C: np.ndarray  # (nv, ny, nx)
    L: np.ndarray  # (N, nx, ny) per stage; scheduled family: (nv, nx, ny) per vertex
    K: np.ndarray  # (N, nu, nx); zeros in the scheduled family
    safe_input: np.ndarray  # (nu,)
    stage_root: np.ndarray  # (N,)
    stage_depth: np.ndarray  # (N,)
    node_normals: np.ndarray  # (nodes, nx)
    node_offsets: np.ndarray  # (nodes,)
    node_children: np.ndarray  # (nodes, 2)
    leaf_start: np.ndarray  # (leaves + 1,)
    leaf_items: np.ndarray  # (sum of leaf sizes,)
    row_start: np.ndarray  # (regions + 1,)
    row_H: np.ndarray  # (rows, nx)
    row_h: np.ndarray  # (rows,)
    gain: np.ndarray  # (regions, nx + nu, nx)
    offset: np.ndarray  # (regions, nx + nu)
    region_tol64: float
    region_tol32: float
    simplex_tol64: float
    simplex_tol32: float
    regions_per_stage: tuple[int, ...]
    region_stage: np.ndarray  # (regions,) 0-based stage of each region
    family: str = "offline-tube"  # the design's kind: offline-, scheduled- or tracking-tube
    n_param: int = 0  # dimension of the law's parameter: nx, or nx + nr (tracking); 0: nx
    nr: int = 0  # references (tracking family), else 0
    ref_A: np.ndarray | None = None  # (rows, nr) normalised rows of the reference range
    ref_b: np.ndarray | None = None  # (rows,)
    ref_default: np.ndarray | None = None  # (nr,) the reference tmpc_init sets

    @property
    def np_(self) -> int:
        """The law's parameter dimension (nx, or nx + nr in the tracking family)."""
        return self.n_param or self.nx

    @property
    def n_nodes(self) -> int:
        return int(self.node_offsets.shape[0])

    @property
    def n_regions(self) -> int:
        return int(self.row_start.shape[0] - 1)

    @property
    def n_leaves(self) -> int:
        return int(self.leaf_start.shape[0] - 1)

    @property
    def max_depth(self) -> int:
        return int(self.stage_depth.max())

    def region_tol(self, precision: str) -> float:
        return self.region_tol32 if precision == "float32" else self.region_tol64

    def simplex_tol(self, precision: str) -> float:
        return self.simplex_tol32 if precision == "float32" else self.simplex_tol64


def _law_solution(stage: Any, i: int) -> Any:
    law = stage.law
    if getattr(law, "kind", None) != "explicit" or not hasattr(law, "solution"):
        raise CodegenError(
            f"stage {i} has a {getattr(law, 'kind', type(law).__name__)!r} law: only explicit "
            "laws (OfflineTubeMPC designs) can be exported to C; the Mayne baseline solves a QP "
            "on-line")
    return law.solution


def firmware_tables(design: Any) -> FirmwareTables:
    """Flatten ``design`` (an :class:`OfflineTubeMPC` design or a
    :class:`~tubempc.scheduled.ScheduledDesign`) into :class:`FirmwareTables`.

    Raises
    ------
    CodegenError
        If a stage's law is not explicit (the baseline) or a law's outputs are not
        (xbar_0, ubar_0) (tube family) or u (scheduled family).
    """
    sysm = design.system
    family = str(getattr(design, "kind", "offline-tube"))
    scheduled = family == SCHEDULED_FAMILY
    tracking = family == TRACKING_FAMILY
    nx, nu, ny, nv = sysm.nx, sysm.nu, sysm.ny, sysm.n_vertices
    nr = int(design.n_reference) if tracking else 0
    npar = nx + nr  # the law's parameter: xhat, or (xhat, r) in the tracking family
    stages = tuple(design.stages)
    if not stages:
        raise CodegenError("the design has no stages")
    normals: list[np.ndarray] = []
    offsets: list[np.ndarray] = []
    children: list[np.ndarray] = []
    leaf_start, leaf_items = [0], []
    row_start, row_H, row_h, gains, offs = [0], [], [], [], []
    roots, depths, n_regions, tols = [], [], [], []
    for i, st in enumerate(stages, start=1):
        sol = _law_solution(st, i)
        regions, tree = sol.regions, sol.tree
        node0, leaf0, reg0 = sum(len(o) for o in offsets), len(leaf_start) - 1, len(gains)
        ch = np.asarray(tree.children, dtype=np.int64)
        if ch.ndim != 2 or ch.shape[1] != 2 or ch.shape[0] == 0:
            raise CodegenError(f"stage {i}: tree children must have shape (K, 2) with K >= 1, "
                               f"got {ch.shape}")
        # Re-code children with global node and leaf numbers.
        children.append(np.where(ch >= 0, ch + node0, ch - leaf0))
        normals.append(np.asarray(tree.normals, dtype=float).reshape(-1, npar))
        offsets.append(np.asarray(tree.offsets, dtype=float).reshape(-1))
        for leaf in tree.leaf_regions:
            leaf_items.extend(int(r) + reg0 for r in np.asarray(leaf).reshape(-1))
            leaf_start.append(len(leaf_items))
        for r, reg in enumerate(regions):
            G, g = np.asarray(reg.gain, float), np.asarray(reg.offset, float)
            if scheduled:  # kappa_i gives u: stored as z = (0, u), see the module docstring
                if G.shape != (nu, nx) or g.shape != (nu,):
                    raise CodegenError(
                        f"stage {i} region {r}: a scheduled law must give u, gain of shape "
                        f"({nu}, {nx}) and offset ({nu},); got {G.shape} and {g.shape}")
                G, g = np.vstack([np.zeros((nx, nx)), G]), np.concatenate([np.zeros(nx), g])
            if tracking:  # (xbar_0, ubar_0, theta): theta is not needed on-line
                n_theta = int(design.steady.n_theta)
                if G.shape != (nx + nu + n_theta, npar) or g.shape != (nx + nu + n_theta,):
                    raise CodegenError(
                        f"stage {i} region {r}: a tracking law must give (xbar_0, ubar_0, "
                        f"theta), gain of shape ({nx + nu + n_theta}, {npar}) and offset "
                        f"({nx + nu + n_theta},); got {G.shape} and {g.shape}")
                G, g = G[:nx + nu], g[:nx + nu]
            if G.shape != (nx + nu, npar) or g.shape != (nx + nu,):
                raise CodegenError(
                    f"stage {i} region {r}: the law must give (xbar_0, ubar_0), gain of shape "
                    f"({nx + nu}, {npar}) and offset ({nx + nu},); got {G.shape} and "
                    f"{g.shape}")
            H, h = np.asarray(reg.H, float).reshape(-1, npar), np.asarray(reg.h, float)
            row_H.append(H)
            row_h.append(h.reshape(-1))
            row_start.append(row_start[-1] + H.shape[0])
            gains.append(G)
            offs.append(g)
        roots.append(node0)
        depths.append(_walk_depth(ch, i))
        n_regions.append(len(regions))
        tols.append(region_tolerance(sol))
    all_h = np.concatenate(row_h) if row_h else np.zeros(0)
    scale = max(1.0, float(np.max(np.abs(all_h), initial=0.0)))
    tables = FirmwareTables(
        nx=nx, nu=nu, ny=ny, nv=nv, n_stages=len(stages),
        A=_ro(sysm.A), B=_ro(sysm.B), C=_ro(sysm.C),
        L=_ro(np.asarray(design.observer_gains, float).reshape(nv, nx, ny) if scheduled else
              np.stack([np.asarray(st.L, float).reshape(nx, ny) for st in stages])),
        K=_ro(np.zeros((len(stages), nu, nx)) if scheduled else
              np.stack([np.asarray(st.K, float).reshape(nu, nx) for st in stages])),
        safe_input=_ro(np.asarray(design.safe_input, float).reshape(nu)),
        stage_root=_ro(roots, np.int64), stage_depth=_ro(depths, np.int64),
        node_normals=_ro(np.vstack(normals)), node_offsets=_ro(np.concatenate(offsets)),
        node_children=_ro(np.vstack(children), np.int64),
        leaf_start=_ro(leaf_start, np.int64), leaf_items=_ro(leaf_items, np.int64),
        row_start=_ro(row_start, np.int64),
        row_H=_ro(np.vstack(row_H) if row_H else np.zeros((0, npar))), row_h=_ro(all_h),
        gain=_ro(np.stack(gains) if gains else np.zeros((0, nx + nu, npar))),
        offset=_ro(np.stack(offs) if offs else np.zeros((0, nx + nu))),
        # float64 mirrors the Python evaluator exactly; a single tolerance for all stages is
        # the largest (they differ only if the stage problems have different scales).
        region_tol64=max(tols),
        # float32: rounding of H x - h is ~(nx + 1) * 6e-8 * |x|, far above the float64
        # tolerance; a point inside the domain must not be reported infeasible because of it.
        region_tol32=max(max(tols), CODEGEN_FLOAT32_REGION_REL_TOL * scale),
        simplex_tol64=SIMPLEX_TOL, simplex_tol32=CODEGEN_FLOAT32_SIMPLEX_TOL,
        regions_per_stage=tuple(n_regions),
        region_stage=_ro(np.repeat(np.arange(len(stages)), n_regions), np.int64),
        family=family, n_param=npar, nr=nr, **_reference_tables(design, tracking))
    _check_consistency(tables)
    return tables


def _reference_tables(design: Any, tracking: bool) -> dict[str, Any]:
    """The reference range's normalised rows (the controller's range check) and the reference
    ``tmpc_init`` starts with: the mean of the range's vertices (inside it, the range being
    convex)."""
    if not tracking:
        return {}
    A, b = design.reference_range.normalised
    mid = np.asarray(design.reference_range.vertices, dtype=float).mean(axis=0)
    return {"ref_A": _ro(np.asarray(A, float)), "ref_b": _ro(np.asarray(b, float)),
            "ref_default": _ro(mid.reshape(-1))}


def _check_consistency(t: FirmwareTables) -> None:
    """Every coded index must land inside its table (the C code trusts them)."""
    ch = t.node_children
    bad_node = (ch >= t.n_nodes)
    bad_leaf = (ch < 0) & (-(ch + 1) >= t.n_leaves)
    if np.any(bad_node) or np.any(bad_leaf):
        raise DimensionError("tree children point outside the node or leaf tables")
    if t.leaf_items.size and (t.leaf_items.min() < 0 or t.leaf_items.max() >= t.n_regions):
        raise DimensionError("leaf regions point outside the region table")
    for name, arr in (("A", t.A), ("B", t.B), ("C", t.C), ("L", t.L), ("K", t.K),
                      ("node_normals", t.node_normals), ("row_H", t.row_H), ("gain", t.gain)):
        if not np.all(np.isfinite(arr)):
            raise DimensionError(f"{name} has NaN/Inf entries (shape {arr.shape})")


def _walk_depth(children: np.ndarray, stage: int) -> int:
    """The most node tests on a root-to-leaf walk (the C loop bound); a cycle is an error."""
    depth, frontier, seen = 0, [0], 0
    while frontier:
        depth += 1
        seen += len(frontier)
        if seen > children.shape[0]:
            raise DimensionError(f"stage {stage}: the point-location tree is not a tree "
                                 f"({children.shape[0]} nodes, a node is reached twice)")
        frontier = [int(c) for k in frontier for c in children[k] if c >= 0]
    return depth


@dataclass(frozen=True)
class _LawStage:
    law: Any


@dataclass(frozen=True)
class _ExplicitLaw:
    solution: Any
    kind: str = "explicit"


@dataclass(frozen=True)
class _Vertices:
    vertices: np.ndarray


@dataclass(frozen=True)
class _LawSystem:
    nx: int
    nu: int
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: _Vertices
    V: _Vertices
    ny: int = 1
    n_vertices: int = 1


@dataclass(frozen=True)
class LawDesign:
    """A bare explicit law ``u = kappa(theta)`` (a :class:`~tubempc.mpqp.PWASolution`
    restricted to the outputs the firmware needs) presented as a one-stage design of the
    scheduled family, whose stored law is the mpQP's law itself (z = (0, u), K = 0, see the
    module docstring). :func:`~tubempc.codegen.export_c` then writes its point location and
    law, ``tmpc_locate(1, theta)`` and ``tmpc_law(1, theta, u)``, in any table layout: how the
    generated point location is measured and checked on mpQP laws that are not designs
    (``benchmarks/pointlocation.py``). The step and observer tables are zeros (one vertex, one
    output) and are not meant to be run.
    """

    solution: Any
    safe_input: np.ndarray
    kind: str = SCHEDULED_FAMILY

    @property
    def stages(self) -> tuple[_LawStage, ...]:
        return (_LawStage(_ExplicitLaw(self.solution)),)

    @property
    def system(self) -> _LawSystem:
        nx, nu = self.solution.nth, int(self.safe_input.size)
        return _LawSystem(nx, nu, np.zeros((1, nx, nx)), np.zeros((1, nx, nu)),
                          np.zeros((1, 1, nx)), _Vertices(np.zeros((1, nx))),
                          _Vertices(np.zeros((1, 1))))

    @property
    def observer_gains(self) -> np.ndarray:
        return np.zeros((1, self.solution.nth, 1))


def law_design(solution: Any, safe_input: Any = None) -> LawDesign:
    """:class:`LawDesign` of ``solution`` (a PWASolution whose law gives the firmware's
    output, e.g. ``sol.restrict(prob.rows_u0)``); ``safe_input`` defaults to zeros.

    Raises
    ------
    DimensionError
        If ``safe_input`` does not have one entry per law output.
    """
    m = int(np.asarray(solution.regions[0].offset).size) if solution.regions else 0
    safe = np.zeros(m) if safe_input is None else np.asarray(safe_input, float).reshape(-1)
    if safe.size != m or m == 0:
        raise DimensionError(f"safe_input must have one entry per law output ({m}); got "
                             f"shape {np.shape(safe_input)}")
    return LawDesign(solution, safe)
