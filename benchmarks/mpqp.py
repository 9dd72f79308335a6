"""Benchmark: tubempc.mpqp against ppopt 1.6.12 (``geometric``) on the same problems, same run.

Per problem, ``--rounds`` rounds; each round runs, one after the other, our solver (the generic
``MPQP(...)`` construction + solve from the same arrays ppopt gets), ppopt with its default
sub-solvers and ppopt with daqp as its QP solver, so a burst of load from other jobs on the
shared machine hits all of them alike. Reported: min and median wall time of each, our
exploration and our tree build separately (the tree is rebuilt and timed on its own), regions,
tree depth / nodes / leaf items, and, for every solution, the check against a direct QP (daqp on
the original problem, :meth:`MPQP.online_qp`) at sampled parameters: uniform in the box of Theta
enlarged by 10 % plus points just inside the boundary of the feasible set (ray shooting):
misses (QP feasible, law not), false positives, max |z - z_QP|. Then the time per point of
evaluating from Python: our ``evaluate``, ppopt's ``PointLocation``, and daqp solving the QP on
prebuilt arrays.

Run: ``python benchmarks/mpqp.py`` in the main venv (our side only) or
``.venv-compare/bin/python benchmarks/mpqp.py`` for the comparison (``make compare``).
``--quick``: the double integrators only; ``--only SUBSTR``: problems whose name contains it;
ppopt is skipped where it is marked too slow (minutes to hours) unless ``--ppopt-all``.
A benchmark, not a test: numbers depend on the machine and its load; ratios come from one run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from mpqp._problems import double_integrator, triple_integrator, two_mass  # noqa: E402
from tubempc.mpqp import MPQP  # noqa: E402
from tubempc.mpqp._boundary import boundary_points  # noqa: E402
from tubempc.mpqp.solver import _interior_parameter  # noqa: E402
from tubempc.mpqp.tree import build_tree  # noqa: E402
from tubempc.tolerances import MPQP_REGION_TOL  # noqa: E402

try:  # optional comparison
    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm, solve_mpqp
    from ppopt.mpqp_program import MPQP_Program
    from ppopt.solver import Solver, default_solver_options
    from ppopt.upop.point_location import PointLocation
    HAVE_PPOPT = True
except ImportError:
    HAVE_PPOPT = False

#: (name, builder, run ppopt by default)
PROBLEMS = [("double integrator N=5", lambda: double_integrator(5), True),
            ("double integrator N=10", lambda: double_integrator(10), True),
            ("double integrator N=20", lambda: double_integrator(20), True),
            ("triple integrator N=5", lambda: triple_integrator(5), True),
            ("triple integrator N=10", lambda: triple_integrator(10), True),
            ("triple integrator N=20", lambda: triple_integrator(20), True),
            ("two-mass (4 states) N=3", lambda: two_mass(3), True),
            ("two-mass (4 states) N=4", lambda: two_mass(4), True),
            ("two-mass (4 states) N=6", lambda: two_mass(6), False),
            ("two-mass (4 states) N=8", lambda: two_mass(8), False),
            ("two-mass (4 states) N=10", lambda: two_mass(10), False),
            ("chain (6 states) N=2", lambda: two_mass(2, masses=3), False)]


def _ours(prob):
    t0 = time.perf_counter()
    sol = MPQP(prob.H, prob.f, prob.F, prob.A, prob.b, prob.B, prob.Theta).solve()
    total = time.perf_counter() - t0
    R = sol.regions
    t1 = time.perf_counter()
    build_tree([r.H for r in R], [r.h for r in R], [r.vertices for r in R],
               MPQP_REGION_TOL * sol.problem._scale)
    return sol, total, sol.stats.seconds, time.perf_counter() - t1


def _ppopt(prob, qp_solver=None):
    t0 = time.perf_counter()
    solver = None
    if qp_solver is not None:
        opts = default_solver_options()
        opts["qp"] = qp_solver
        solver = Solver(solvers=opts)
    prog = MPQP_Program(np.array(prob.A), np.array(prob.b).reshape(-1, 1),
                        np.array(prob.f).reshape(-1, 1), np.array(prob.F), np.array(prob.H),
                        np.array(prob.Theta.A), np.array(prob.Theta.b).reshape(-1, 1),
                        np.array(prob.B), solver=solver)
    sol = solve_mpqp(prog, mpqp_algorithm.geometric)
    return sol, time.perf_counter() - t0


def _lean_daqp(prob):
    """The cheapest on-line QP from Python: daqp on prebuilt arrays, one call per point."""
    import daqp

    H, f, F = np.array(prob.H), np.array(prob.f), np.array(prob.F)
    A, b, B = np.array(prob.A), np.array(prob.b), np.array(prob.B)
    blo = np.full(b.size, -1e30)
    sense = np.zeros(b.size, dtype=np.int32)

    def solve(theta):
        return daqp.solve(H, f + F @ theta, A, b + B @ theta, blo, sense)

    return solve


def _check(law, prob, X, refs):
    """(misses, false positives, max |dz|) of ``law(theta) -> z or None`` against ``refs``."""
    miss = fp = 0
    dz = 0.0
    for x, zq in zip(X, refs, strict=True):
        z = law(x)
        if zq is None:
            fp += int(z is not None)
        elif z is None:
            miss += 1
        else:
            dz = max(dz, float(np.max(np.abs(np.ravel(z) - zq))))
    return miss, fp, dz


def _per_point(fn, X):
    t0 = time.perf_counter()
    for x in X:
        fn(x)
    return (time.perf_counter() - t0) / X.shape[0] * 1e6


def _stat(v):
    return (min(v), float(np.median(v))) if v else (float("nan"), float("nan"))


def run(name, make, with_pp, args, rng):
    prob = make()
    runs = {"ours": [], "pp": [], "pp_daqp": []}
    explore, tree = [], []
    sol = psol = psol_d = None
    for _ in range(args.rounds):
        sol, t, te, tt = _ours(prob)
        runs["ours"].append(t)
        explore.append(te)
        tree.append(tt)
        if with_pp:
            psol, t = _ppopt(prob)
            runs["pp"].append(t)
            psol_d, t = _ppopt(prob, "daqp")
            runs["pp_daqp"].append(t)
    lo = np.min(np.asarray(prob.Theta.A), axis=0) * 0 - 5.5  # Theta is the box |x| <= 5
    X = np.vstack([rng.uniform(lo, -lo, size=(args.points, prob.nth)),
                   boundary_points(prob, _interior_parameter(prob)[0], args.boundary, rng)])
    refs = [prob.online_qp(x)[0] for x in X]
    row = dict(name=name, regions=len(sol.regions), depth=sol.tree.depth, nodes=sol.tree.size,
               items=sol.tree.n_leaf_items, n_check=X.shape[0],
               n_feas=sum(r is not None for r in refs), ours=_stat(runs["ours"]),
               explore=_stat(explore), tree=_stat(tree),
               chk_ours=_check(sol.evaluate, prob, X, refs))
    qp = _lean_daqp(prob)
    fns = {"us_eval": sol.evaluate, "us_daqp": qp}
    if with_pp:
        pl = PointLocation(psol)
        pl.evaluate(X[0].reshape(-1, 1))  # numba compiles on the first call
        fns["us_pp"] = lambda x, pl=pl: pl.evaluate(x.reshape(-1, 1))
        row.update(pp_regions=len(psol.critical_regions),
                   ppd_regions=len(psol_d.critical_regions), pp=_stat(runs["pp"]),
                   ppd=_stat(runs["pp_daqp"]),
                   chk_pp=_check(lambda x: psol.evaluate(x.reshape(-1, 1)), prob, X, refs),
                   chk_ppd=_check(lambda x: psol_d.evaluate(x.reshape(-1, 1)), prob, X, refs))
    Xe = X[:min(2000, X.shape[0])]
    times = {k: [] for k in fns}
    for _ in range(5):  # alternating rounds, best and median
        for k, fn in fns.items():
            times[k].append(_per_point(fn, Xe))
    row.update({k: _stat(v) for k, v in times.items()})
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="double integrators only")
    ap.add_argument("--only", action="append", default=[], help="problems containing this")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--boundary", type=int, default=200)
    ap.add_argument("--ppopt-all", action="store_true", help="run ppopt on every problem")
    args = ap.parse_args()
    if not HAVE_PPOPT:
        print("ppopt not installed: `make compare` (builds .venv-compare with ppopt==1.6.12); "
              "printing our side only\n")
    rng = np.random.default_rng(0)
    todo = PROBLEMS[:3] if args.quick else PROBLEMS
    if args.only:
        todo = [p for p in todo if any(s in p[0] for s in args.only)]
    rows = []
    for name, make, pp in todo:
        row = run(name, make, HAVE_PPOPT and (pp or args.ppopt_all), args, rng)
        rows.append(row)
        print(row, flush=True)
    print(f"\n{args.rounds} interleaved rounds; times min / median (s); checks against daqp at "
          f"{args.points} box + {args.boundary} boundary points: misses / false positives / "
          "max dz\n")
    print("| problem | regions (ours / ppopt / ppopt+daqp) | ours total (explore + tree) s | "
          "ppopt s | ppopt+daqp s | speed-up (median, vs ppopt / +daqp) | depth / nodes / "
          "leaf items | check ours | check ppopt / +daqp | eval us/pt (ours / ppopt / daqp) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    nan = (float("nan"), float("nan"))
    for r in rows:
        g = r.get
        o, pp, ppd = r["ours"], g("pp", nan), g("ppd", nan)
        c = r["chk_ours"]
        cp, cpd = g("chk_pp"), g("chk_ppd")
        chk_pp = "-" if cp is None else (f"{cp[0]}/{cp[1]}/{cp[2]:.0e} ; "
                                         f"{cpd[0]}/{cpd[1]}/{cpd[2]:.0e}")
        print(f"| {r['name']} | {r['regions']} / {g('pp_regions', '-')} / "
              f"{g('ppd_regions', '-')} | {o[0]:.2f} / {o[1]:.2f} ({r['explore'][1]:.2f} + "
              f"{r['tree'][1]:.2f}) | {pp[0]:.2f} / {pp[1]:.2f} | {ppd[0]:.2f} / {ppd[1]:.2f} | "
              f"{pp[1] / o[1]:.1f}x / {ppd[1] / o[1]:.1f}x | {r['depth']} / {r['nodes']} / "
              f"{r['items']} | {c[0]}/{c[1]}/{c[2]:.0e} | {chk_pp} | {r['us_eval'][0]:.1f} / "
              f"{g('us_pp', nan)[0]:.1f} / {r['us_daqp'][0]:.1f} |")


if __name__ == "__main__":
    main()
