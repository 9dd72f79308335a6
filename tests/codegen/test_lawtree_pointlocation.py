"""Generated point location on bare mpQP laws (issue 15) and the layout "lattice".

:func:`tubempc.codegen.tables.law_design` presents an mpQP law of u_0 as a one-stage design, so
the code generator writes its point location (``tmpc_law``, ``tmpc_locate``). On the 4-state
two-mass law at horizon 3 (149 regions) and on a 2-state system not in the repository, the C
(float64, host, through ctypes) is checked at >= 10^4 points - uniform in the box of Theta
+ 10 %, inside regions, and just inside the boundary of the feasible set (the sampler of
``PWASolution.verify``) - against Python's ``evaluate`` (same status everywhere, |du| <=
1e-15 of the law's term size) and against a direct QP (no miss, no false positive, |du| <=
1e-8). The lattice's certificate is checked to refuse a law that is not continuous and a law
of two inputs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tubempc.codegen import export_c
from tubempc.codegen.compact import compact_tables, domain_inputs
from tubempc.codegen.emit import LoopScenario
from tubempc.codegen.host import HostFirmware
from tubempc.codegen.lattice import lattice_value
from tubempc.codegen.tables import firmware_tables, law_design
from tubempc.errors import CodegenError, DimensionError
from tubempc.mpqp import PWASolution, condensed_mpc
from tubempc.sets import Polytope
from tubempc.tolerances import CODEGEN_LATTICE_TOL

from ._codegen_helpers import needs

#: C against Python's evaluate (same float64 arithmetic up to summation order and the law
#: merge, relative to the size of the law's terms: the two-mass law has gains ~5e4, so
#: |F x| ~ 2e5 cancels to |u| <= 1) and against the direct QP (absolute: issue 15's target).
DU_PYTHON_REL, DU_QP = 1e-15, 1e-8


def _term_size(sol, X) -> float:
    """max_r sum_k |G_rk| max|x_k| + |g_r|: the size of the terms u = G x + g cancels from."""
    xmax = np.max(np.abs(X), axis=0)
    return max(1.0, max(float(np.max(np.abs(r.gain) @ xmax + np.abs(r.offset)))
                         for r in sol.regions))


def _two_mass_law():
    from tests.mpqp._problems import two_mass

    prob = two_mass(3)
    return prob, prob.solve().restrict(prob.rows_u0)


def _oscillator_law():
    """Not in the repository: a lightly damped oscillator, |x| <= 4, |u| <= 0.8, N = 4."""
    import scipy.linalg as sla

    A = np.array([[0.95, 0.3], [-0.3, 0.9]])
    B = np.array([[0.0], [0.4]])
    X, U = Polytope.box([-4.0, -4.0], [4.0, 4.0]), Polytope.box([-0.8], [0.8])
    P = sla.solve_discrete_are(A, B, np.eye(2), 0.5 * np.eye(1))
    prob = condensed_mpc(A, B, np.eye(2), 0.5 * np.eye(1), P, 4, X, U, None, X)
    return prob, prob.solve().restrict(prob.rows_u0)


@pytest.fixture(scope="module", params=["two-mass N=3", "oscillator"])
def law(request):
    return _two_mass_law() if request.param == "two-mass N=3" else _oscillator_law()


@pytest.fixture(scope="module")
def points(law):
    """10^4 points: 6,000 in the box + 10 %, 3,000 inside regions, 1,000 near K's boundary;
    with the direct QP's u_0 (NaN where infeasible)."""
    prob, sol = law
    rng = np.random.default_rng(7)
    X = np.vstack([sol._sample_box(6000, rng), sol._sample_inside(3000, rng),
                   sol._sample_boundary(1000, rng)])
    Uq = np.full(X.shape[0], np.nan)
    for i, th in enumerate(X):
        z, _ = prob.online_qp(th)
        if z is not None:
            Uq[i] = z[prob.rows_u0[0]]
    return X, Uq


def _firmware(sol, layout, tmp_path_factory):
    needs("host")
    out = tmp_path_factory.mktemp(f"law_{layout}")
    nx = sol.nth
    res = export_c(law_design(sol), out, "host", "float64", layout=layout,
                   scenario=LoopScenario(xhat0=(0.0,) * nx, x0=(0.0,) * nx))
    return res, HostFirmware(out, (nx, 1, 1, 1), "float64")


@pytest.mark.parametrize("layout", ["regions", "lattice"])
def test_generated_point_location_matches_python_and_the_qp(law, points, layout,
                                                            tmp_path_factory):
    prob, sol = law
    X, Uq = points
    assert X.shape[0] >= 9_900  # a boundary ray whose LP fails is skipped
    res, fw = _firmware(sol, layout, tmp_path_factory)
    U, status, _ = fw.law_many(1, X)
    ok = status == 0
    Zp, feas = sol.evaluate_many(X)
    feas_q = ~np.isnan(Uq)
    assert np.array_equal(ok, feas), f"{int(np.sum(ok != feas))} status mismatches"
    assert np.max(np.abs(U[ok, 0] - Zp[ok, 0])) <= DU_PYTHON_REL * _term_size(sol, X)
    misses = np.flatnonzero(feas_q & ~ok)
    assert misses.size == 0, f"{misses.size} misses, e.g. at {X[misses[:3]]}"
    assert int(np.sum(ok & ~feas_q)) == 0
    err = float(np.max(np.abs(U[ok, 0] - Uq[ok])))
    n_boundary = int(np.sum(feas_q[-1000:]))
    print(f"{layout}: {sol.n_regions} regions, {X.shape[0]} points ({n_boundary} feasible "
          f"boundary points), max |u_C - u_QP| {err:.1e}, table bytes "
          f"{res.compact.flash_bytes(8, 2)}")
    assert err <= DU_QP


def test_lattice_tables_reproduce_the_law_in_python(law):
    """The decoded terms' max-min equals the law inside regions (the certificate's claim),
    and every term has at least one law."""
    _, sol = law
    d = law_design(sol)
    t = firmware_tables(d)
    c = compact_tables(t, "float64", "lattice", *domain_inputs(d))
    from tubempc.codegen.lattice import LatticeTables

    lat = LatticeTables(c.lat_law_start, c.lat_law, c.lat_term_start, c.lat_bits_start,
                        c.lat_bits)
    terms = lat.terms(0)
    assert terms and all(tm.size >= 1 for tm in terms)
    assert c.lat_certificate[0] <= CODEGEN_LATTICE_TOL
    X = sol._sample_inside(3000, np.random.default_rng(3))
    Z, feas = sol.evaluate_many(X)
    F, f = c.law_F[lat.law, 0], c.law_f[lat.law, 0]
    got = lattice_value(X[feas] @ F.T + f, terms)
    assert np.max(np.abs(got - Z[feas, 0])) <= 1e-9


def test_lattice_refuses_a_law_that_is_not_continuous():
    """One region's offset moved by 0.3: the max-min cannot represent the law; the certificate
    names the stage, term and region (the other layouts still export it)."""
    _, sol = _oscillator_law()
    big = int(np.argmax([np.prod(np.ptp(r.vertices, axis=0)) for r in sol.regions]))
    regions = list(sol.regions)
    regions[big] = dataclasses.replace(regions[big], offset=regions[big].offset + 0.3)
    bad = PWASolution(sol.problem, tuple(regions), sol.tree, sol.rows, sol.stats)
    d = law_design(bad)
    with pytest.raises(CodegenError, match="lattice.*stage 1.*region"):
        compact_tables(firmware_tables(d), "float64", "lattice", *domain_inputs(d))
    compact_tables(firmware_tables(d), "float64", "domain", *domain_inputs(d))


def test_lattice_refuses_two_inputs_and_law_design_checks_the_safe_input():
    prob, sol = _oscillator_law()
    full = prob.solve().restrict(np.r_[prob.rows_u0, prob.rows_u(1)])  # u_0 and u_1
    d = law_design(full)
    with pytest.raises(CodegenError, match="single input"):
        compact_tables(firmware_tables(d), "float64", "lattice", *domain_inputs(d))
    with pytest.raises(DimensionError, match="safe_input"):
        law_design(sol, safe_input=[0.0, 0.0])
