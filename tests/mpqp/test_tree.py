"""The flat point-location tree (Tøndel, Johansen, Bemporad 2003)."""

from __future__ import annotations

import numpy as np
import pytest

from tubempc.errors import DimensionError
from tubempc.mpqp import MPQP
from tubempc.mpqp.tree import build_tree, depth_cap, leaf_size_of
from tubempc.sets import Polytope

from ._problems import double_integrator, two_mass


def _walk(tree, theta):
    """Walk the flat arrays exactly as a code generator would."""
    k, steps = 0, 0
    while True:
        steps += 1
        c = tree.children[k, 0] if tree.normals[k] @ theta <= tree.offsets[k] else \
            tree.children[k, 1]
        if c < 0:
            return int(-c - 1), steps
        k = int(c)


def test_tree_arrays_are_consistent():
    sol = double_integrator(10).solve()
    t = sol.tree
    K = t.size
    assert t.normals.shape == (K, 2) and t.offsets.shape == (K,) and t.children.shape == (K, 2)
    assert not t.normals.flags.writeable and not t.children.flags.writeable
    nodes = t.children[t.children >= 0]
    assert np.all(nodes < K) and np.all(nodes > 0)  # the root is never a child
    leaves = -t.children[t.children < 0] - 1
    assert set(leaves.tolist()) == set(range(len(t.leaf_regions)))
    covered = set(np.concatenate(t.leaf_regions).tolist())
    assert covered == set(range(len(sol.regions)))
    assert 1 <= t.depth < len(sol.regions)
    rng = np.random.default_rng(0)
    for th in rng.uniform(-5.0, 5.0, size=(300, 2)):
        leaf, steps = _walk(t, th)
        assert steps <= t.depth
        assert leaf == t.leaf_of(th)
        r = sol.locate(th)
        assert r == -1 or r in t.leaf_regions[leaf]


def test_tree_is_deterministic():
    sol = double_integrator(5).solve()
    R = sol.regions
    args = ([r.H for r in R], [r.h for r in R], [r.vertices for r in R], 1e-9)
    t1, t2 = build_tree(*args), build_tree(*args)
    assert np.array_equal(t1.normals, t2.normals) and np.array_equal(t1.children, t2.children)
    assert all(np.array_equal(a, b) for a, b in zip(t1.leaf_regions, t2.leaf_regions, strict=True))


def test_single_region_tree():
    prob = MPQP(H=[[1.0]], f=[0.0], F=[[-1.0]], A=np.zeros((0, 1)), b=np.zeros(0),
                B=np.zeros((0, 1)), Theta=Polytope.box([-1.0], [1.0]))
    sol = prob.solve()
    assert len(sol.regions) == 1
    assert sol.tree.size == 1 and sol.tree.depth == 1
    assert sol.tree.children.tolist() == [[-1, -1]]
    np.testing.assert_allclose(sol.evaluate([0.3]), [0.3], atol=1e-12)
    assert sol.evaluate([1.3]) is None


def _first_inside(sol, th):
    """Regions holding ``th`` (within the region tolerance), by a linear scan."""
    tol = sol.region_tolerance
    return [r for r, R in enumerate(sol.regions) if np.max(R.H @ th - R.h) <= tol]


def _near_facet_points(sol, rng, k):
    """Points just inside and just outside facets of random regions (where leaves meet)."""
    out = []
    for r in rng.choice(len(sol.regions), size=k):
        R = sol.regions[r]
        i = rng.integers(R.H.shape[0])
        on = np.abs(R.H[i] @ R.vertices.T - R.h[i]) <= 1e-7
        p = rng.dirichlet(np.ones(int(on.sum()))) @ R.vertices[on]
        out.append(p + rng.choice([-1e-7, -1e-10, 0.0, 1e-10, 1e-7]) * R.H[i])
    return np.array(out)


@pytest.mark.parametrize("walk_all", [True, False])
def test_tree_agrees_with_linear_scan_on_the_two_mass_system(monkeypatch, walk_all):
    # 4 states, horizon 3 (149 regions): the tree's answer is a region a linear scan finds,
    # and "infeasible" exactly when the scan finds none, inside regions, near facets and
    # around the feasible set; with walk_all False the large-tree path walk is exercised.
    import tubempc.mpqp.solution as solution_module

    monkeypatch.setattr(solution_module, "_ALL_NODES_AT_ONCE", 10**9 if walk_all else 0)
    sol = two_mass(3).solve()
    t = sol.tree
    assert t.depth <= depth_cap(len(sol.regions))
    rng = np.random.default_rng(3)
    inside = np.array([rng.dirichlet(np.ones(R.vertices.shape[0])) @ R.vertices
                       for R in (sol.regions[r] for r in rng.choice(len(sol.regions), 300))])
    X = np.vstack([inside, _near_facet_points(sol, rng, 300),
                   rng.uniform(-5.5, 5.5, size=(300, 4))])
    Zm, fm = sol.evaluate_many(X)
    for i, th in enumerate(X):
        scan = _first_inside(sol, th)
        r = sol.locate(th)
        z = sol.evaluate(th)
        if scan:
            assert r in scan, (i, r, scan)
            np.testing.assert_allclose(z, sol.regions[r].gain @ th + sol.regions[r].offset,
                                       rtol=0, atol=1e-12)
            assert fm[i]
        else:
            assert r == -1 and z is None and not fm[i]


def test_tree_depth_is_bounded_and_leaves_are_sorted():
    sol = two_mass(3).solve()
    t = sol.tree
    assert t.depth <= depth_cap(len(sol.regions))
    for leaf in t.leaf_regions:
        assert np.all(np.diff(leaf) > 0)  # increasing index: the linear scan's order
    assert t.n_leaf_items == sum(x.size for x in t.leaf_regions)
    assert leaf_size_of(10) == 6 and leaf_size_of(10**6) == 32


def _labelled(sol, decimals=9):
    """Each region's label: the index of its u_0 law (equal laws, rounded, share a label)."""
    laws = np.array([np.r_[r.gain[0], r.offset[0]] for r in sol.regions])
    _, lab = np.unique(np.round(laws, decimals), axis=0, return_inverse=True)
    return lab.reshape(-1)


@pytest.mark.parametrize("which", ["double integrator", "oscillator"])
def test_labelled_tree_leaves_name_the_law_of_the_region_holding_the_point(which):
    """build_tree(labels=...) (the firmware's law tree): a leaf whose regions share one label
    gives that label at every point of its cell inside the regions; other leaves keep their
    regions in increasing order; a region holding the point is always listed (linear scan).
    Also on an oscillator that is not in the repository."""
    sol = (_oscillator() if which == "oscillator" else double_integrator(10)).solve()
    lab = _labelled(sol)
    regs = sol.regions
    t = build_tree([r.H for r in regs], [r.h for r in regs], [r.vertices for r in regs],
                   sol.region_tolerance, labels=lab)
    rng = np.random.default_rng(4)
    n_single = 0
    for leaf in t.leaf_regions:
        assert np.all(np.diff(leaf) > 0)
        n_single += int(np.unique(lab[leaf]).size == 1)
    assert n_single >= 0.9 * len(t.leaf_regions)
    X = sol._sample_inside(3000, rng)
    for th in X:
        inside = set(_first_inside(sol, th))
        leaf, steps = _walk(t, th)
        assert steps <= t.depth
        listed = set(t.leaf_regions[leaf].tolist())
        assert inside & listed, f"no region holding {th} is listed in leaf {leaf}"
        if len(set(lab[list(listed)].tolist())) == 1:  # the leaf names one law: the right one
            assert lab[next(iter(listed))] in {lab[r] for r in inside}
    with pytest.raises(DimensionError, match="labels"):
        build_tree([r.H for r in regs], [r.h for r in regs], [r.vertices for r in regs],
                   sol.region_tolerance, labels=lab[:-1])


def _oscillator():
    """Not in the repository: x+ = [[0.95, 0.3], [-0.3, 0.9]] x + [0; 0.4] u, |x| <= 4,
    |u| <= 0.8, N = 4, R = 0.5, P_f from the DARE."""
    import scipy.linalg as sla

    from tubempc.mpqp import condensed_mpc

    A, B = np.array([[0.95, 0.3], [-0.3, 0.9]]), np.array([[0.0], [0.4]])
    X, U = Polytope.box([-4.0, -4.0], [4.0, 4.0]), Polytope.box([-0.8], [0.8])
    P = sla.solve_discrete_are(A, B, np.eye(2), 0.5 * np.eye(1))
    return condensed_mpc(A, B, np.eye(2), 0.5 * np.eye(1), P, 4, X, U, None, X)
