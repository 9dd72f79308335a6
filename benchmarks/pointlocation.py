"""Point location + law evaluation of generated C on the host, on the 4- and 6-state laws.

    .venv/bin/python benchmarks/pointlocation.py [--only "N=3"] [--layout regions lattice]
        [--box 6000] [--inside 3000] [--boundary 1000] [--rounds 20] [--leaf K]

For each problem of issue 15 (``tests/mpqp/_problems.py::two_mass`` at horizons 3, 4, 6 and
the 6-state chain at horizon 2) the mpQP is solved, its law of ``u_0`` is exported with the
project's code generator (:func:`tubempc.codegen.tables.law_design` + :func:`export_c`, float64,
each layout asked for), compiled with the host ``gcc -O2 -std=c99`` together with a timing
driver (``clock_gettime``; min over ``--rounds`` of one pass over all points) and run on
>= 10^4 points: uniform in the box of Theta enlarged by 10 %, inside regions (random convex
combinations of vertices) and just inside the boundary of the feasible set (the sampler of
``PWASolution.verify``, :mod:`tubempc.mpqp._boundary`). Every C result is checked against
Python's ``evaluate`` (status and |du|) and against a direct QP (daqp on the original problem,
``MPQP.online_qp``): misses (QP feasible, C infeasible; the distance to the nearest region is
printed), false positives (C feasible, QP infeasible), max |u_C - u_QP|. In the same run: daqp's
C solver on the same QP (``daqp_quadprog`` through ctypes, as benchmarks/embedded.py; the ctypes
overhead of a no-op call is printed beside it) and Python's ``evaluate`` per point. Table bytes
(float64 and float32) are :meth:`CompactTables.flash_bytes` with 16-bit indices. ``--leaf K``
rebuilds the tree with leaves of at most K regions before the export (a larger, faster tree
for the firmware; Python's evaluate then uses it too).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/embedded.py
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # before benchmarks/mpqp
from embedded import _daqp_c_seconds  # noqa: E402

from mpqp._problems import two_mass  # noqa: E402
from tubempc.codegen import export_c  # noqa: E402
from tubempc.codegen.compact import compact_tables, domain_inputs  # noqa: E402
from tubempc.codegen.emit import LoopScenario  # noqa: E402
from tubempc.codegen.tables import firmware_tables, law_design  # noqa: E402
from tubempc.mpqp import PWASolution  # noqa: E402
from tubempc.mpqp.tree import build_tree  # noqa: E402

PROBLEMS = [("two-mass (4 states) N=3", lambda: two_mass(3)),
            ("two-mass (4 states) N=4", lambda: two_mass(4)),
            ("two-mass (4 states) N=6", lambda: two_mass(6)),
            ("chain (6 states) N=2", lambda: two_mass(2, masses=3))]

#: The timing driver: reads points (float64), times tmpc_law over all of them per round, keeps
#: the fastest round, writes (u, status) back.
BENCH_C = r"""#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "tubempc.h"

int main(int argc, char **argv)
{
    long n, i;
    int r, rounds;
    double best = 1e300, *buf;
    tmpc_real *x, *u;
    int *st;
    FILE *f;
    struct timespec a, b;
    if (argc != 5) {
        return 2;
    }
    n = atol(argv[2]);
    rounds = atoi(argv[3]);
    buf = malloc(sizeof(double) * (size_t)(n * TMPC_NP));
    x = malloc(sizeof(tmpc_real) * (size_t)(n * TMPC_NP));
    u = malloc(sizeof(tmpc_real) * (size_t)(n * TMPC_NU));
    st = malloc(sizeof(int) * (size_t)n);
    f = fopen(argv[1], "rb");
    if (!f || fread(buf, sizeof(double), (size_t)(n * TMPC_NP), f) != (size_t)(n * TMPC_NP)) {
        return 3;
    }
    fclose(f);
    for (i = 0; i < n * TMPC_NP; ++i) {
        x[i] = (tmpc_real)buf[i];
    }
    for (r = 0; r < rounds; ++r) {
        double dt;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (i = 0; i < n; ++i) {
            st[i] = tmpc_law(1u, x + i * TMPC_NP, u + i * TMPC_NU);
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        dt = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (dt < best) {
            best = dt;
        }
    }
    f = fopen(argv[4], "wb");
    for (i = 0; i < n; ++i) {
        double v[TMPC_NU + 1];
        int m;
        for (m = 0; m < TMPC_NU; ++m) {
            v[m] = (double)u[i * TMPC_NU + m];
        }
        v[TMPC_NU] = (double)st[i];
        fwrite(v, sizeof(double), TMPC_NU + 1, f);
    }
    fclose(f);
    printf("%.17g\n", best / (double)n);
    return 0;
}
"""


def _points(law, prob, n_box: int, n_inside: int, n_boundary: int, rng) -> np.ndarray:
    # the samplers of PWASolution.verify (box + 10 %, inside regions, just inside K's boundary)
    return np.vstack([law._sample_box(n_box, rng), law._sample_inside(n_inside, rng),
                      law._sample_boundary(n_boundary, rng)])


def _run_c(law, layout: str, X: np.ndarray, rounds: int, work: Path
           ) -> tuple[np.ndarray, np.ndarray, float, dict]:
    """(u (k, nu), status (k,), seconds per point, table bytes) of the generated C."""
    d = law_design(law)
    out = work / f"fw_{layout}"
    nx = X.shape[1]
    export_c(d, out, "host", "float64", layout=layout,
             scenario=LoopScenario(xhat0=(0.0,) * nx, x0=(0.0,) * nx))
    (out / "pl_bench.c").write_text(BENCH_C)
    exe = out / "pl_bench"
    subprocess.run(["gcc", "-O2", "-std=c99", "-o", str(exe), str(out / "tubempc.c"),
                    str(out / "tubempc_data.c"), str(out / "pl_bench.c")], check=True)
    pts, res = work / "points.bin", work / "result.bin"
    np.ascontiguousarray(X, dtype=np.float64).tofile(pts)
    got = subprocess.run([str(exe), str(pts), str(len(X)), str(rounds), str(res)], check=True,
                         capture_output=True, text=True)
    R = np.fromfile(res, dtype=np.float64).reshape(len(X), -1)
    t = firmware_tables(d)
    dom, verts = domain_inputs(d) if layout != "regions" else (None, None)
    size = {p: compact_tables(t, p, layout, dom, verts).flash_bytes(8 if p == "float64" else 4,
                                                                     2)
            for p in ("float64", "float32")}
    return R[:, :-1], R[:, -1].astype(int), float(got.stdout), size


def bench(name: str, make, layouts: list[str], args) -> None:
    prob = make()
    t0 = time.perf_counter()
    sol = prob.solve()
    t_solve = time.perf_counter() - t0
    law = sol.restrict(prob.rows_u0)
    if args.leaf:  # the firmware's tree grown further than the Python one (more flash)
        R = law.regions
        t0 = time.perf_counter()
        tree = build_tree([r.H for r in R], [r.h for r in R], [r.vertices for r in R],
                          law.region_tolerance, leaf=args.leaf)
        print(f"  tree rebuilt with leaf size {args.leaf} in {time.perf_counter() - t0:.1f} s")
        sol = PWASolution(prob, sol.regions, tree, sol.rows, sol.stats)
        law = sol.restrict(prob.rows_u0)
    rng = np.random.default_rng(0)
    X = _points(law, prob, args.box, args.inside, args.boundary, rng)
    nb = X.shape[0] - args.box - args.inside
    Zp, feas_p = law.evaluate_many(X)
    Uq = np.full((X.shape[0], len(prob.rows_u0)), np.nan)
    for i, th in enumerate(X):
        z, _ = prob.online_qp(th)
        if z is not None:
            Uq[i] = z[prob.rows_u0]
    feas_q = ~np.isnan(Uq[:, 0])
    tree = sol.tree
    print(f"\n{name}: {len(sol.regions)} regions, solved in {t_solve:.1f} s; tree depth "
          f"{tree.depth}, {tree.size} nodes, {tree.n_leaf_items} leaf items; {X.shape[0]} "
          f"points ({args.box} box, {args.inside} inside, {nb} boundary), QP-feasible "
          f"{int(feas_q.sum())}")
    sample = X[feas_q][:2000]
    t0 = time.perf_counter()
    for th in sample:
        law.evaluate(th)
    py_us = (time.perf_counter() - t0) / len(sample) * 1e6
    qp = _daqp_c_seconds(prob, sample[:1000])
    qp_txt = ("daqp C: layout not recognised" if qp is None else
              f"daqp C solver {qp[0] * 1e6:.2f} us per QP (ctypes overhead ~{qp[1] * 1e6:.2f} "
              "us)")
    print(f"  Python evaluate {py_us:.1f} us per point; {qp_txt}")
    with tempfile.TemporaryDirectory() as tmp:
        for layout in layouts:
            try:
                U, st, sec, size = _run_c(law, layout, X, args.rounds, Path(tmp))
            except Exception as exc:  # a layout that does not apply (e.g. lattice, nu > 1)
                print(f"  layout {layout}: not generated ({type(exc).__name__}: {exc})")
                continue
            ok = st == 0
            both_p = ok & feas_p
            both_q = ok & feas_q
            miss = np.flatnonzero(feas_q & ~ok)
            fp = int(np.sum(ok & ~feas_q))
            dist = [min(float(np.max(r.H @ X[i] - r.h)) for r in law.regions) for i in miss]
            print(f"  C layout {layout:8s}: {sec * 1e9:7.1f} ns per point (min of "
                  f"{args.rounds} rounds, gcc -O2); tables {size['float64']:,} B float64 / "
                  f"{size['float32']:,} B float32; vs Python: {int(np.sum(ok != feas_p))} "
                  f"status mismatches, max |du| "
                  f"{np.max(np.abs(U[both_p] - Zp[both_p]), initial=0):.1e}; vs QP: "
                  f"{miss.size} misses ({int(np.sum(miss >= X.shape[0] - nb))} at the boundary"
                  + (f", {max(dist):.1e} from the nearest region at most" if dist else "")
                  + f"), {fp} false positives, max |du| "
                  f"{np.max(np.abs(U[both_q] - Uq[both_q]), initial=0):.1e}")
            if qp is not None:
                print(f"    ratio daqp C / this C: {qp[0] / sec:.0f}x "
                      f"({(qp[0] - qp[1]) / sec:.0f}x without the ctypes overhead)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", default=[])
    ap.add_argument("--layout", nargs="+", default=["regions", "lattice"],
                    choices=["regions", "domain", "lattice"])
    ap.add_argument("--box", type=int, default=6000)
    ap.add_argument("--inside", type=int, default=3000)
    ap.add_argument("--boundary", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--leaf", type=int, default=0,
                    help="rebuild the tree with this leaf size (default: the solver's tree)")
    args = ap.parse_args(argv)
    for name, make in PROBLEMS:
        if args.only and not any(o in name for o in args.only):
            continue
        bench(name, make, args.layout, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
