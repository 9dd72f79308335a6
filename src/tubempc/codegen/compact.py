"""Compact firmware tables: shared hyperplanes and one affine input law per region.

Two exact size reductions of :class:`~tubempc.codegen.tables.FirmwareTables` (flash is the
scarce resource on an ATmega328P):

* Hyperplanes. Neighbouring regions share facets and the tree tests region facets (Tøndel et
  al. 2003), so every row ``a' x <= c`` is stored once, sign-canonical (first non-zero entry of
  ``a`` positive), and referenced by the code ``2 k + s`` (``s = 1``: the row is ``-a, -c``).
  Rows are merged only when they are bit-identical *in the working precision*, and negation is
  exact in IEEE arithmetic (``fl(-p) = -fl(p)``), so every comparison the firmware makes has
  exactly the value it would have with the uncompressed table.
* Laws. The step only needs ``u = ubar_0 + K_i (xhat - xbar_0)``; with the region's law
  ``xbar_0 = G_x x + g_x``, ``ubar_0 = G_u x + g_u`` this is ``u = F x + f`` with
  ``F = G_u + K_i (I - G_x)``, ``f = g_u - K_i g_x`` (composed in float64). Same function, a
  third of the numbers; the rounding differs from the Python controller's by a few ulps only
  (the equivalence tests bound it: 1e-5 in float32, 1e-12 in float64).

Layout ``"domain"`` (opt-in, smaller): a leaf of the tree with a single candidate region holds,
inside its cell, exactly that region's part of the stage law's domain (Tøndel et al. 2003: the
other regions have no volume in the cell). So for such a leaf the firmware checks the *domain*
D_i (convex: the feasible set of the mpQP, here the convex hull of the regions' vertices, a few
facets) instead of the region's rows, and the child code names the law directly; leaves with
several candidates are checked row by row as before. Decisions equal the region check up to
the region tolerance at the domain boundary; laws bit-identical in the working precision are
stored once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubempc._validation import readonly as _ro
from tubempc.codegen.tables import CodegenError, FirmwareTables
from tubempc.tolerances import CODEGEN_LAW_MERGE_TOL_FLOAT32, CODEGEN_LAW_MERGE_TOL_FLOAT64

__all__ = ["CompactTables", "compact_tables"]



@dataclass(frozen=True)
class CompactTables:
    """What the generated C stores (see the module docstring); arrays are read-only.

    ``hp_normal (H, nx)``, ``hp_offset (H,)``: canonical hyperplanes, already rounded to the
    working precision (float64 values exactly representable in it). ``node_hp``, ``row_hp``:
    codes ``2 k + s``. ``law_F (regions, nu, nx)``, ``law_f (regions, nu)``.
    """

    precision: str
    hp_normal: np.ndarray
    hp_offset: np.ndarray
    node_hp: np.ndarray
    node_children: np.ndarray
    stage_root: np.ndarray
    leaf_start: np.ndarray
    leaf_items: np.ndarray
    row_start: np.ndarray
    row_hp: np.ndarray
    law_F: np.ndarray
    law_f: np.ndarray
    layout: str = "regions"
    # layout "domain" only: per-stage domain facets, law of each checked region
    dom_start: np.ndarray | None = None
    dom_hp: np.ndarray | None = None
    region_law: np.ndarray | None = None
    # layout "domain": tree nodes scaled by their largest normal entry a_p (see _pivot_nodes)
    node_coef: np.ndarray | None = None  # (nodes, nx - 1) a_j / a_p, j != p
    node_q: np.ndarray | None = None  # (nodes,) c / a_p
    node_meta: np.ndarray | None = None  # (nodes,) 2 p + (a_p < 0)
    # layout "lattice" (tubempc.codegen.lattice.LatticeTables; dom_start / dom_hp as "domain")
    lat_law_start: np.ndarray | None = None
    lat_law: np.ndarray | None = None
    lat_term_start: np.ndarray | None = None
    lat_bits_start: np.ndarray | None = None
    lat_bits: np.ndarray | None = None  # uint8 bit sets
    lat_certificate: tuple[float, int] | None = None  # (largest relative excess, LPs)

    @property
    def node_children_c(self) -> np.ndarray:
        """The children table as the C code reads it: in layout "domain" the first child is
        packed with the node's pivot and flip bit, ``left * 2 nx + meta``."""
        if self.node_meta is None:
            return self.node_children
        nx2 = 2 * (self.node_coef.shape[1] + 1)
        out = self.node_children.copy()
        out[:, 0] = out[:, 0] * nx2 + self.node_meta
        return out

    @property
    def max_depth(self) -> int:
        """The most node tests on a root-to-leaf walk of any stage (the C loop bound)."""
        depth = 0
        if self.n_nodes == 0:  # layout "lattice": no tree
            return 0
        for root in self.stage_root:
            frontier, d = [int(root)], 0
            while frontier:
                d += 1
                frontier = [int(c) for k in frontier for c in self.node_children[k] if c >= 0]
            depth = max(depth, d)
        return depth

    @property
    def n_nodes(self) -> int:
        return int(self.node_children.shape[0])

    @property
    def n_hyperplanes(self) -> int:
        return int(self.hp_offset.shape[0])

    def flash_bytes(self, real_bytes: int, index_bytes: int) -> int:
        """Bytes of the tables (without code), for a quick estimate."""
        reals = self.hp_normal.size + self.hp_offset.size + self.law_F.size + self.law_f.size
        for extra_r in (self.node_coef, self.node_q):
            reals += 0 if extra_r is None else extra_r.size
        idx = (self.node_hp.size + self.node_children.size + self.stage_root.size
               + self.leaf_start.size + self.leaf_items.size + self.row_start.size
               + self.row_hp.size)
        for extra in (self.dom_start, self.dom_hp, self.region_law, self.lat_law_start,
                      self.lat_law, self.lat_term_start, self.lat_bits_start):
            idx += 0 if extra is None else extra.size
        bits = 0 if self.lat_bits is None else self.lat_bits.size
        return int(reals * real_bytes + idx * index_bytes + bits)


def _round(a: np.ndarray, precision: str) -> np.ndarray:
    dtype = np.float32 if precision == "float32" else np.float64
    return np.asarray(a, dtype=float).astype(dtype)


def _canonical(N: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sign-canonical rows (first non-zero entry positive) and the sign bit applied."""
    nz = N != 0
    first = np.where(nz.any(axis=1), np.argmax(nz, axis=1), 0)
    neg = N[np.arange(N.shape[0]), first] < 0
    sgn = np.where(neg, -1, 1).astype(N.dtype)
    return N * sgn[:, None], c * sgn, neg.astype(np.int64)


def _encode(N: np.ndarray, c: np.ndarray, precision: str) -> tuple[np.ndarray, np.ndarray]:
    """Shared sign-canonical hyperplanes (rows of [normal, offset]) and the code of each row."""
    Nr, cr = _round(N, precision), _round(c, precision)
    Nc, cc, neg = _canonical(Nr, cr)
    # -0.0 and 0.0 are the same hyperplane entry; the sign fold keeps values exact either way.
    Nc, cc = Nc + 0.0, cc + 0.0
    bits = np.hstack([Nc, cc[:, None]])
    keys = bits.view(np.uint32 if precision == "float32" else np.uint64)
    uniq, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    # keep the hyperplanes in order of first use (deterministic and cache friendly)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    code = 2 * rank[inverse] + neg
    hp = bits[first[order]].astype(float)
    if hp.shape[0] * 2 >= 2 ** 31:
        raise CodegenError(f"{hp.shape[0]} hyperplanes do not fit the index type")
    return hp, code


def _laws(t: FirmwareTables) -> tuple[np.ndarray, np.ndarray]:
    """The composed input law u = F p + f of every region; p = xhat, or (xhat, r) in the
    tracking family, where xhat = E p with E = [I 0] and F = G_u + K_i (E - G_x)."""
    nx, nu, npar = t.nx, t.nu, t.np_
    Gx, gx = t.gain[:, :nx, :], t.offset[:, :nx]
    Gu, gu = t.gain[:, nx:, :], t.offset[:, nx:]
    K = t.K[t.region_stage]  # (regions, nu, nx)
    E = np.eye(nx, npar)
    F = Gu + np.einsum("rij,rjk->rik", K, E[None] - Gx)
    f = gu - np.einsum("rij,rj->ri", K, gx)
    return F.reshape(-1, nu, npar), f.reshape(-1, nu)


def _dedup_laws(F: np.ndarray, f: np.ndarray, precision: str
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct laws (grid of the merge tolerance; first region's law kept), in order of the
    first region using them, and the law index of every region."""
    q = CODEGEN_LAW_MERGE_TOL_FLOAT32 if precision == "float32" else CODEGEN_LAW_MERGE_TOL_FLOAT64
    L = np.hstack([F.reshape(F.shape[0], -1), f])
    # float keys (not int64: entries above ~9e4 would overflow the cast at q = 1e-14 and
    # merge different laws); +0.0 folds -0.0 into 0.0
    key = np.round(L / q) + 0.0 if L.size else np.zeros((0, 1))
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    uniq = first[order]
    return F[uniq], f[uniq], rank[inv.reshape(-1)]


def compact_tables(t: FirmwareTables, precision: str, layout: str = "regions",
                   domains: list[tuple[np.ndarray, np.ndarray]] | None = None,
                   vertices: list[np.ndarray] | None = None) -> CompactTables:
    """Share hyperplanes and compose the input laws (see the module docstring).

    Parameters
    ----------
    t:
        The firmware tables of the design.
    precision:
        ``"float32"`` or ``"float64"``.
    layout:
        ``"regions"``, ``"domain"`` or ``"lattice"``.
    domains:
        With ``layout="domain"`` or ``"lattice"``: per stage the H-representation (A, b),
        unit rows, of the stage law's domain.
    vertices:
        With ``layout="domain"`` or ``"lattice"``: every region's vertices in global order
        (see :func:`domain_inputs`).

    Returns
    -------
    CompactTables

    Raises
    ------
    CodegenError
        On an unknown layout, or ``domains``/``vertices`` missing or of the wrong length.
    """
    if layout in ("domain", "lattice"):
        if domains is None or len(domains) != t.n_stages or vertices is None \
                or len(vertices) != t.n_regions:
            raise CodegenError(f"layout {layout!r} needs one domain polytope per stage and the "
                               "vertices of every region")
        compact_with_domains = _compact_domain if layout == "domain" else _compact_lattice
        return compact_with_domains(t, precision, domains, vertices)
    if layout != "regions":
        raise CodegenError(f"layout must be 'regions', 'domain' or 'lattice'; got {layout!r}")
    N = np.vstack([t.node_normals, t.row_H])
    c = np.concatenate([t.node_offsets, t.row_h])
    hp, code = _encode(N, c, precision)
    n_nodes, nx = t.n_nodes, t.np_
    F, f, law_idx = _dedup_laws(*_laws(t), precision)
    return CompactTables(
        precision=precision, hp_normal=_ro(hp[:, :nx]), hp_offset=_ro(hp[:, nx]),
        node_hp=_ro(code[:n_nodes], np.int64), node_children=t.node_children,
        stage_root=t.stage_root, leaf_start=t.leaf_start, leaf_items=t.leaf_items,
        row_start=t.row_start, row_hp=_ro(code[n_nodes:], np.int64),
        law_F=_ro(F), law_f=_ro(f), region_law=_ro(law_idx, np.int64))


def _pivot_nodes(N: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Store a node test ``a' x <= c`` as ``x_p + sum_j (a_j / a_p) x_j  <= c / a_p`` (``>=``
    when a_p < 0), p the largest |a_j|: one number fewer per node. The test is the same in
    exact arithmetic; its rounding differs from the unit row's by an ulp, which can route a
    point within ~1e-7 of a facet to the neighbouring leaf, where the (continuous) law differs
    by ~gain * 1e-7 and the domain check is the same. A zero normal (a one-leaf stage, both
    children equal) is stored as zeros."""
    n, nx = N.shape
    p = np.argmax(np.abs(N), axis=1)
    ap = N[np.arange(n), p]
    zero = ap == 0
    safe = np.where(zero, 1.0, ap)
    scaled = N / safe[:, None]
    mask = np.ones_like(N, dtype=bool)
    mask[np.arange(n), p] = False
    coef = scaled[mask].reshape(n, nx - 1)
    q = c / safe
    coef[zero], q[zero] = 0.0, 0.0
    meta = 2 * p + (ap < 0)
    return coef, q, meta.astype(np.int64)


def _prune(children: np.ndarray, roots: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Collapse every node whose two children are the same single-law leaf (the point gets
    that law, and the stage's domain check, on either side), bottom-up, then renumber the
    remaining nodes. A stage root is never removed (the walk starts at a node)."""
    ch = children.copy()
    is_root = np.zeros(ch.shape[0], dtype=bool)
    is_root[roots] = True
    changed = True
    while changed:
        changed = False
        same = (ch[:, 0] == ch[:, 1]) & (ch[:, 0] < 0) & ((-(ch[:, 0] + 1)) % 2 == 0)
        for k in np.flatnonzero(same & ~is_root):
            code = ch[k, 0]
            hit = ch == k
            if np.any(hit):
                ch[hit] = code
                changed = True
    reach = np.zeros(ch.shape[0], dtype=bool)
    stack = [int(r) for r in roots]
    while stack:
        k = stack.pop()
        if reach[k]:
            continue
        reach[k] = True
        stack.extend(int(c) for c in ch[k] if c >= 0)
    keep = np.flatnonzero(reach)
    new = np.full(ch.shape[0], -1, dtype=np.int64)
    new[keep] = np.arange(keep.size)
    out = ch[keep]
    out = np.where(out >= 0, new[np.maximum(out, 0)], out)
    return out, keep, new[roots]


def domain_inputs(design: object) -> tuple[list[tuple[np.ndarray, np.ndarray]],
                                           list[np.ndarray]]:
    """(:func:`stage_domains`, every region's vertices in global order) of ``design``."""
    verts = [np.asarray(r.vertices, float) for st in design.stages  # type: ignore[attr-defined]
             for r in st.law.solution.regions]
    return stage_domains(design), verts


def _hull(V: np.ndarray):
    """qhull's hull of ``V``; neighbouring regions repeat each vertex up to rounding, and in 4-D
    and more those near-duplicates can make qhull fail (a "wide merge"): then the hull of the
    vertices merged on a 1e-12, then a 1e-10 grid (moving the hull by at most that, far below
    the region tolerance) is taken."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return ConvexHull(V)
    except QhullError:
        pass
    for decimals in (12, 10):
        try:
            return ConvexHull(np.unique(np.round(V, decimals), axis=0))
        except QhullError:
            continue
    raise CodegenError(f"the convex hull of the stage's {V.shape[0]} region vertices failed "
                       "in qhull: use layout 'regions'")


def stage_domains(design: object) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per stage, the convex hull of all region vertices of its law (the mpQP's feasible
    set, convex) as unit rows ``A x <= b``."""
    out = []
    for st in design.stages:  # type: ignore[attr-defined]
        V = np.vstack([np.asarray(r.vertices) for r in st.law.solution.regions])
        hull = _hull(V)
        E = hull.equations  # n' x + c <= 0 inside, unit normals
        A, b = E[:, :-1], -E[:, -1]
        # qhull reports a facet once per simplex of a triangulated facet: drop repeats
        key = np.round(np.hstack([A, b[:, None]]), 12)
        _, idx = np.unique(key, axis=0, return_index=True)
        idx = np.sort(idx)
        out.append((A[idx], b[idx]))
    return out


def _compact_domain(t: FirmwareTables, precision: str,
                    domains: list[tuple[np.ndarray, np.ndarray]],
                    vertices: list[np.ndarray]) -> CompactTables:
    from tubempc.codegen.lawtree import build_law_tree

    F, f, law_idx = _dedup_laws(*_laws(t), precision)
    reg0 = np.concatenate([[0], np.cumsum(t.regions_per_stage)])
    normals, offsets, kids, roots = [], [], [], []
    m_start, m_items, checked = [0], [], []
    node0 = 0
    for s in range(t.n_stages):
        regs = np.arange(reg0[s], reg0[s + 1])
        tree = build_law_tree([t.row_H[t.row_start[r]:t.row_start[r + 1]] for r in regs],
                              [t.row_h[t.row_start[r]:t.row_start[r + 1]] for r in regs],
                              [vertices[r] for r in regs], law_idx[regs], t.region_tol64)
        # leaf codes: even 2 * law (one law: domain check), odd 2 * m + 1 (regions checked)
        codes = []
        for kind, what in tree.leaves:
            if kind == "law":
                codes.append(2 * int(what))
                continue
            codes.append(2 * (len(m_start) - 1) + 1)
            for r in np.asarray(what, dtype=np.int64) + reg0[s]:
                checked.append(int(r))
                m_items.append(len(checked) - 1)
            m_start.append(len(m_items))
        codes_arr = np.array(codes, dtype=np.int64)
        ch = tree.children
        kids.append(np.where(ch >= 0, ch + node0,
                             -(codes_arr[np.maximum(-(ch + 1), 0)] + 1)))
        normals.append(tree.normals)
        offsets.append(tree.offsets)
        roots.append(node0)
        node0 += tree.offsets.shape[0]
    node_N, node_c = np.vstack(normals), np.concatenate(offsets)
    children, keep, roots_new = _prune(np.vstack(kids), np.array(roots, dtype=np.int64))
    node_N, node_c = node_N[keep], node_c[keep]
    checked_arr = np.array(checked, dtype=np.int64)
    rows_H, rows_h, r_start = [], [], [0]
    for r in checked_arr:
        sl = slice(t.row_start[r], t.row_start[r + 1])
        rows_H.append(t.row_H[sl])
        rows_h.append(t.row_h[sl])
        r_start.append(r_start[-1] + sl.stop - sl.start)
    d_start = np.concatenate([[0], np.cumsum([A.shape[0] for A, _ in domains])])
    nx = t.np_  # the law's parameter dimension
    # only the domain facets and the rows of checked regions go through the shared table
    N = np.vstack([*[A for A, _ in domains], *rows_H]).reshape(-1, nx)
    c = np.concatenate([*[b for _, b in domains], *rows_h])
    hp, code = _encode(N, c, precision)
    n_dom = int(d_start[-1])
    coef, q, meta = _pivot_nodes(node_N, node_c)
    return CompactTables(
        precision=precision, hp_normal=_ro(hp[:, :nx]), hp_offset=_ro(hp[:, nx]),
        node_hp=_ro(np.zeros(0), np.int64), node_children=_ro(children, np.int64),
        node_coef=_ro(coef), node_q=_ro(q), node_meta=_ro(meta, np.int64),
        stage_root=_ro(roots_new, np.int64), leaf_start=_ro(m_start, np.int64),
        leaf_items=_ro(m_items, np.int64), row_start=_ro(r_start, np.int64),
        row_hp=_ro(code[n_dom:], np.int64), law_F=_ro(F), law_f=_ro(f),
        layout="domain", dom_start=_ro(d_start, np.int64),
        dom_hp=_ro(code[:n_dom], np.int64),
        region_law=_ro(law_idx[checked_arr] if checked_arr.size else np.zeros(0), np.int64))


def _compact_lattice(t: FirmwareTables, precision: str,
                     domains: list[tuple[np.ndarray, np.ndarray]],
                     vertices: list[np.ndarray]) -> CompactTables:
    """Layout "lattice" (:mod:`tubempc.codegen.lattice`): no tree and no region rows; the
    stage domains' facets, the distinct laws and the max-min terms as bit sets."""
    from tubempc.codegen.lattice import lattice_tables

    F, f, law_idx = _dedup_laws(*_laws(t), precision)
    rs = t.row_start
    lat = lattice_tables(F, f, law_idx, t.regions_per_stage, vertices,
                         [t.row_H[rs[r]:rs[r + 1]] for r in range(t.n_regions)],
                         [t.row_h[rs[r]:rs[r + 1]] for r in range(t.n_regions)])
    d_start = np.concatenate([[0], np.cumsum([A.shape[0] for A, _ in domains])])
    nx = t.np_
    hp, code = _encode(np.vstack([A for A, _ in domains]).reshape(-1, nx),
                       np.concatenate([b for _, b in domains]), precision)
    empty = _ro(np.zeros(0), np.int64)
    return CompactTables(
        precision=precision, hp_normal=_ro(hp[:, :nx]), hp_offset=_ro(hp[:, nx]),
        node_hp=empty, node_children=_ro(np.zeros((0, 2)), np.int64),
        stage_root=_ro(np.zeros(t.n_stages), np.int64), leaf_start=empty, leaf_items=empty,
        row_start=empty, row_hp=empty, law_F=_ro(F), law_f=_ro(f), layout="lattice",
        dom_start=_ro(d_start, np.int64), dom_hp=_ro(code, np.int64),
        region_law=_ro(law_idx, np.int64),
        lat_law_start=_ro(lat.law_start, np.int64), lat_law=_ro(lat.law, np.int64),
        lat_term_start=_ro(lat.term_start, np.int64),
        lat_bits_start=_ro(lat.bits_start, np.int64), lat_bits=_ro(lat.bits, np.uint8),
        lat_certificate=(lat.certified_excess, lat.n_lp))
