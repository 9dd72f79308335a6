"""A point-location tree over *laws* instead of regions (layout ``"domain"``).

The firmware of layout ``"domain"`` only needs, at a point of the stage law's domain, the input
law ``u = F x + f`` of the region holding it, and many regions share one law (they differ only
in constraints active later in the horizon). So the tree of Tøndel, Johansen and Bemporad
(2003), "Evaluation of piecewise affine control via binary search tree", Automatica 39:945-950,
is built by the mpQP's own builder, :func:`tubempc.mpqp.tree.build_tree`, with the regions'
law indices as *labels*: the same hyperplanes (region facets), the same exact side test from
the vertices (a region goes to every side where it has a vertex beyond the tolerance, so a
leaf's candidates are exactly the regions with volume in its cell) and the same depth cap, but
a cell stops as soon as every candidate has the same law, cells are not truncated by size, and
a split is scored by the laws each side must still tell apart. That leaf names the law, and the
domain check of the stage decides feasibility. A cell whose candidates cannot be separated
(or that reaches the depth cap) although their laws differ keeps its regions, checked row by
row, first match wins, as :meth:`PWASolution.evaluate` does.

Why the firmware's tree is not the mpQP's tree itself: that one is truncated at
``leaf_size_of(R)`` regions a leaf (up to 32) because from Python a leaf costs one stacked
product; in the firmware every region of a multi-region leaf costs its rows in flash (the
resource the layout exists for), and the regions of one law need not be told apart at all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubempc.mpqp.tree import build_tree, depth_cap

__all__ = ["LawTree", "build_law_tree"]

#: Candidate hyperplanes sampled at a node. More than the mpQP tree's 32: the tree is built
#: once per export and its size is flash (measured on case 1.1, 727 regions: see
#: docs/codegen.md, "Table layouts").
_MAX_CANDIDATES = 256

#: Depth bound of a law tree, times the mpQP tree's :func:`depth_cap`: a leaf must name one law
#: (capped cells keep their regions' rows, which cost flash), so the cap is only a guard and
#: the C loop bound. Measured on case 1.1 tracking: depth 79 against 4 x 26 = 104; with the
#: mpQP tree's own cap (26) the tree had 796 nodes but 5,821 region rows (81 KB against 50 KB).
_DEPTH_FACTOR = 4


@dataclass(frozen=True)
class LawTree:
    """Flat tree: node ``k`` tests ``normals[k] x <= offsets[k]`` -> ``children[k, 0]``.

    A child ``>= 0`` is a node; ``< 0`` is a leaf ``-(c + 1)`` of ``leaves``: a tuple
    ``("law", law_index)`` or ``("regions", region indices)``.
    """

    normals: np.ndarray
    offsets: np.ndarray
    children: np.ndarray
    leaves: tuple[tuple[str, object], ...]


def build_law_tree(Hs: list[np.ndarray], hs: list[np.ndarray], vertices: list[np.ndarray],
                   laws: np.ndarray, tol: float) -> LawTree:
    """Build the law tree of one stage (regions ``H x <= h`` with ``vertices``, law labels)."""
    laws = np.asarray(laws, dtype=np.int64)
    if len(Hs) == 0:
        nx = 1
        return LawTree(np.zeros((1, nx)), np.zeros(1), np.array([[-1, -1]]),
                       (("regions", np.zeros(0, dtype=np.int64)),))
    tree = build_tree(list(Hs), list(hs), list(vertices), tol, labels=laws,
                      n_candidates=_MAX_CANDIDATES,
                      max_depth=_DEPTH_FACTOR * depth_cap(len(Hs)))
    leaves: list[tuple[str, object]] = []
    for S in tree.leaf_regions:
        one = np.unique(laws[S])
        leaves.append(("law", int(one[0])) if one.size == 1 else ("regions", np.array(S)))
    return LawTree(np.array(tree.normals), np.array(tree.offsets),
                   np.array(tree.children, dtype=np.int64), tuple(leaves))
