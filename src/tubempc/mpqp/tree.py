"""Binary search tree over region hyperplanes for point location.

Tøndel, Johansen, Bemporad (2003), "Evaluation of piecewise affine control via binary search
tree", Automatica 39:945-950: every node tests one hyperplane of a region facet and a region goes
to the side(s) where it has volume (decided exactly from its vertices). Their construction scores
every facet hyperplane against every region at every node, and lets the tree grow until each
leaf holds one region; on 4-state MPC laws (thin regions, heavy duplication of the large ones)
that is superlinear in both time and size (54,097 nodes for 561 regions). Here, after the
truncated trees of Bayat, Johansen, Jokic (2011), "Flexible piecewise function evaluation
methods based on truncated binary search trees and lattice representation in explicit MPC"
(IEEE TCST 20:632-640):

* the candidate hyperplanes of a node are a deterministic sample (``_N_CANDIDATES``) of the facets
  of its regions that cut the bounding box of their vertices (not every facet of every region);
  a region's side is decided exactly from its vertices;
* a split must be balanced (larger side at most ``_BALANCE`` of the node) when one such
  candidate exists, and then duplicates the fewest regions (Tøndel's "smallest larger child"
  otherwise);
* a node of at most ``leaf_size_of(R)`` regions (6 up to ~80 regions, then sqrt(R) / 1.5, at
  most 32), or at depth ``depth_cap(R)`` = 2 ceil(log2 R) + 8, is a leaf; its regions are
  checked by their H-representation, in increasing index order.

So the depth is bounded by ``depth_cap`` and the work per level is about (regions in the level)
x (candidates) x (vertices a region). A parameter outside every region of its leaf is reported
infeasible, never extrapolated; a region is put on every side where it has a vertex beyond the
tolerance (or on both when it is flat about the hyperplane), so a point strictly inside a region
reaches a leaf that lists it.

Flat layout (what a code generator walks): node ``k`` tests ``normals[k] @ theta <=
offsets[k]``; true goes to ``children[k, 0]``, false to ``children[k, 1]``. A child ``>= 0`` is a
node, a child ``< 0`` is the leaf ``-(child + 1)``, whose regions are ``leaf_regions[leaf]``. The
root is node 0; a one-leaf tree has a single node with a zero normal and offset 0 (always true)
whose two children are leaf 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubempc._validation import readonly
from tubempc.errors import DimensionError

__all__ = ["PointLocationTree", "build_tree", "depth_cap", "leaf_size_of"]


def _ro(a: np.ndarray) -> np.ndarray:
    # Tree arrays keep their dtype (int children, float normals).
    return readonly(a, dtype=None)


#: Candidate hyperplanes scored at a node (a deterministic sample of its regions' facets).
_N_CANDIDATES = 32
#: A node with at most leaf_size_of(R) regions is a leaf (its regions are checked in one stacked
#: product): _LEAF_MIN for small laws, growing as sqrt(R) / _LEAF_SQRT_DIV up to _LEAF_MAX (on
#: the 4-state two-mass law at horizon 6, 2,495 regions, 32 gave 3,403 nodes and 84k leaf
#: items in 10 s; 16 gave 17,771 nodes and 207k items in 37 s, on the loaded machine).
_LEAF_MIN, _LEAF_MAX, _LEAF_SQRT_DIV = 6, 32, 1.5
#: A split is balanced when its larger side holds at most this fraction of the node's regions.
_BALANCE = 0.9


def leaf_size_of(n_regions: int) -> int:
    """Largest leaf that is not split further, for a tree over ``n_regions`` regions."""
    return int(np.clip(np.sqrt(max(n_regions, 1)) / _LEAF_SQRT_DIV, _LEAF_MIN, _LEAF_MAX))


def depth_cap(n_regions: int) -> int:
    """Most node tests on any root-to-leaf path of a tree over ``n_regions`` regions."""
    return 2 * int(np.ceil(np.log2(max(n_regions, 2)))) + 8


@dataclass(frozen=True)
class PointLocationTree:
    """Flat binary search tree (see the module docstring for the layout)."""

    normals: np.ndarray
    offsets: np.ndarray
    children: np.ndarray
    leaf_regions: tuple[np.ndarray, ...]
    depth: int

    @property
    def size(self) -> int:
        """Number of nodes."""
        return int(self.offsets.shape[0])

    @property
    def n_leaf_items(self) -> int:
        """Sum of the leaves' region counts (the size of the firmware's leaf table)."""
        return int(sum(x.size for x in self.leaf_regions))

    def leaf_of(self, theta: np.ndarray) -> int:
        """Leaf index reached by ``theta`` (one point)."""
        k = 0
        normals, offsets, children = self.normals, self.offsets, self.children
        while True:
            c = children[k, 0] if normals[k] @ theta <= offsets[k] else children[k, 1]
            if c < 0:
                return int(-c - 1)
            k = int(c)

    def leaves_of(self, X: np.ndarray) -> np.ndarray:
        """Leaf index of each row of ``X`` (vectorised walk, one numpy pass per level)."""
        n = X.shape[0]
        node = np.zeros(n, dtype=np.int64)
        leaf = np.full(n, -1, dtype=np.int64)
        act = np.arange(n)
        while act.size:
            nk = node[act]
            left = np.einsum("ij,ij->i", self.normals[nk], X[act]) <= self.offsets[nk]
            ch = self.children[nk, np.where(left, 0, 1)]
            done = ch < 0
            leaf[act[done]] = -ch[done] - 1
            node[act[~done]] = ch[~done]
            act = act[~done]
        return leaf


def _canonical_hyperplanes(As: list[np.ndarray], bs: list[np.ndarray], tol: float
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Distinct hyperplanes among all facet rows (unit rows; sign made canonical) and, per
    region, its facets' hyperplanes as a CSR pair ``(start (R + 1,), index)``."""
    A = np.vstack(As)
    b = np.concatenate(bs)
    first = np.argmax(np.abs(A) > 1e-12, axis=1)
    sgn = np.sign(A[np.arange(A.shape[0]), first])
    A = A * sgn[:, None]
    b = b * sgn
    key = np.round(np.hstack([A, b[:, None]]) / tol).astype(np.int64)
    _, idx, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    bounds = np.cumsum([0] + [a.shape[0] for a in As])
    return A[idx], b[idx], bounds, inv.reshape(-1)


def build_tree(region_A: list[np.ndarray], region_b: list[np.ndarray],
               region_vertices: list[np.ndarray], tol: float, *,
               leaf: int | None = None, labels: np.ndarray | None = None,
               n_candidates: int = _N_CANDIDATES, max_depth: int | None = None
               ) -> PointLocationTree:
    """Build the truncated tree (see the module docstring) from regions' facets and vertices.

    ``tol`` decides when a region has volume on a side: some vertex beyond the hyperplane by
    more than ``tol``. ``leaf`` overrides :func:`leaf_size_of`. Deterministic: the same regions
    give the same tree.

    ``labels`` (one integer per region, e.g. the index of its input law) builds a tree over
    *labels* instead (the firmware's layout "domain", :mod:`tubempc.codegen.lawtree`): a node
    whose regions all have one label is a leaf whatever its size, no other node is truncated
    by size (``leaf`` defaults to 1), and a split is scored by the labels each side must still
    tell apart, ``3 max(l_left, l_right) + 2 min(l_left, l_right)``, then by the regions on
    both sides. ``n_candidates`` hyperplanes are sampled at a node (default ``_N_CANDIDATES``);
    ``max_depth`` overrides :func:`depth_cap`.
    """
    R = len(region_A)
    if labels is not None:
        labels = np.asarray(labels, dtype=np.int64).reshape(-1)
        if labels.size != R:
            raise DimensionError(f"labels must have one entry per region ({R}); got shape "
                                 f"{labels.shape}")
    leaf_size = (1 if labels is not None else leaf_size_of(R)) if leaf is None else int(leaf)
    nth = region_A[0].shape[1] if R else 1
    if R <= max(1, leaf_size):
        return PointLocationTree(_ro(np.zeros((1, nth))), _ro(np.zeros(1)),
                                 _ro(np.array([[-1, -1]], dtype=np.int64)),
                                 (_ro(np.arange(R, dtype=np.int64)),), 1)
    b = _Builder(region_A, region_b, region_vertices, tol, labels, int(n_candidates))
    cap = depth_cap(R) if max_depth is None else int(max_depth)
    normals: list[np.ndarray] = []
    offsets: list[float] = []
    children: list[list[int]] = []
    leaves: list[np.ndarray] = []
    depth = 0
    # depth-first, left child first: (region set, parent node, side, depth of this node)
    stack: list[tuple[np.ndarray, int, int, int]] = [(np.arange(R), -1, 0, 1)]
    while stack:
        S, parent, side, d = stack.pop()
        split = (b.split(S) if S.size > leaf_size and d <= cap and not b.one_label(S)
                 else None)
        if split is None:
            leaves.append(np.asarray(S, dtype=np.int64))
            ref = -len(leaves)
            if parent < 0:  # the whole tree is one leaf of several regions
                normals.append(np.zeros(nth))
                offsets.append(0.0)
                children.append([ref, ref])
                depth = max(depth, 1)
            else:
                children[parent][side] = ref
            depth = max(depth, d - 1)
            continue
        k, L, Rg = split
        node = len(offsets)
        normals.append(b.P_A[k])
        offsets.append(float(b.P_b[k]))
        children.append([0, 0])
        if parent >= 0:
            children[parent][side] = node
        depth = max(depth, d)
        stack.append((Rg, node, 1, d + 1))
        stack.append((L, node, 0, d + 1))
    return PointLocationTree(_ro(np.array(normals)), _ro(np.array(offsets)),
                             _ro(np.array(children, dtype=np.int64)),
                             tuple(_ro(x) for x in leaves), int(depth))


class _Builder:
    """Per-region data of one build: hyperplanes (CSR per region), vertices, vertex boxes."""

    def __init__(self, region_A, region_b, region_vertices, tol, labels=None,
                 n_candidates=_N_CANDIDATES):
        self.tol = tol
        self.labels = labels
        self.n_cand = n_candidates
        self.P_A, self.P_b, self.f_start, self.f_hp = _canonical_hyperplanes(
            region_A, region_b, max(tol, 1e-12) * 10)
        self.n_facets = np.diff(self.f_start)
        counts = np.array([v.shape[0] for v in region_vertices], dtype=np.int64)
        self.V = np.vstack(region_vertices)
        self.v_start = np.r_[0, np.cumsum(counts)]
        self.lo = np.array([v.min(axis=0) for v in region_vertices])
        self.hi = np.array([v.max(axis=0) for v in region_vertices])
        self.rng = np.random.default_rng(0)

    def _candidates(self, S: np.ndarray) -> np.ndarray:
        """A sample of the node's facet hyperplanes that cut the vertex box of its regions."""
        lo, hi = self.lo[S].min(axis=0), self.hi[S].max(axis=0)
        k = 4 * self.n_cand
        rs = S[self.rng.integers(0, S.size, k)]
        pick = self.f_start[rs] + (self.rng.random(k) * self.n_facets[rs]).astype(np.int64)
        cand = np.unique(self.f_hp[pick])
        PA = self.P_A[cand]
        ext = np.abs(PA) @ (0.5 * (hi - lo))
        mid = PA @ (0.5 * (hi + lo)) - self.P_b[cand]
        cand = cand[np.abs(mid) < ext - self.tol]
        if cand.size > self.n_cand:
            cand = cand[np.sort(self.rng.choice(cand.size, self.n_cand, replace=False))]
        return cand

    def one_label(self, S: np.ndarray) -> bool:
        """Whether the regions ``S`` all carry one label (a leaf of a labelled tree)."""
        return self.labels is not None and np.unique(self.labels[S]).size == 1

    def split(self, S: np.ndarray) -> tuple[int, np.ndarray, np.ndarray] | None:
        """The chosen hyperplane and the regions of each side, or None (a leaf)."""
        cand = self._candidates(S)
        if cand.size == 0:
            return None
        n, tol = S.size, self.tol
        vs, ve = self.v_start[S], self.v_start[S + 1]
        cnt = ve - vs
        starts = np.r_[0, np.cumsum(cnt)[:-1]]
        idx = np.repeat(vs - starts, cnt) + np.arange(int(cnt.sum()))
        D = self.P_A[cand] @ self.V[idx].T - self.P_b[cand, None]  # (candidates, vertices)
        left = np.minimum.reduceat(D, starts, axis=1) < -tol
        right = np.maximum.reduceat(D, starts, axis=1) > tol
        flat = ~left & ~right  # thinner than tol about the hyperplane: keep it on both sides
        left |= flat
        right |= flat
        nl, nr = left.sum(axis=1), right.sum(axis=1)
        big = np.maximum(nl, nr)
        ok = big < n
        if not np.any(ok):
            return None
        worst = np.iinfo(np.int64).max
        if self.labels is not None:  # labels left to tell apart on each side, then duplicates
            lab = self.labels[S]
            n_l = np.zeros(cand.size, dtype=np.int64)
            n_r = np.zeros(cand.size, dtype=np.int64)
            for i in np.flatnonzero(ok):
                n_l[i], n_r[i] = np.unique(lab[left[i]]).size, np.unique(lab[right[i]]).size
            primary = 3 * np.maximum(n_l, n_r) + 2 * np.minimum(n_l, n_r)
            score = np.where(ok, primary * (2 * n + 1) + nl + nr, worst)
            j = int(np.argmin(score))
            return int(cand[j]), S[left[j]], S[right[j]]
        bal = ok & (big <= _BALANCE * n)
        if np.any(bal):  # balanced: fewest duplicated regions, then the smaller larger side
            score = np.where(bal, (nl + nr) * (n + 1) + big, worst)
        else:  # Tøndel et al.: the smallest larger side, then the fewest regions in both
            score = np.where(ok, big * (2 * n + 2) + nl + nr, worst)
        j = int(np.argmin(score))
        return int(cand[j]), S[left[j]], S[right[j]]
