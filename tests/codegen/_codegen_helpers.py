"""Comparison rules of the C firmware against the Python controller (docs/codegen.md), and
what the family tests (test_scheduled_codegen, test_tracking_codegen, test_host) and the HIL
tests (tests/hil, importing this module as ``tests.codegen._codegen_helpers``) share: the
designs not in the repository, the cached host builds, the value as the C receives it, and the
sanitizer fuzz / loop runs checked bit for bit against the ctypes build.

* |du| <= DU_TOL[precision] wherever both say ok.
* Status must agree, except where the Python status changes within DELTA_REL * scale of the
  point along some axis (the point is that close to the domain boundary; float32 rounding
  ~1e-6 may legitimately put it on either side). Every other mismatch counts.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from tubempc.codegen.build import missing_tools


def needs(target: str) -> None:
    """Skip when ``target``'s toolchain is missing (CI installs it: `make toolchains`)."""
    missing = missing_tools(target)
    if missing:
        pytest.skip(f"{target} toolchain missing ({', '.join(missing)}): run `make toolchains`")


DU_TOL = {"float32": 1e-5, "float64": 1e-12}
DELTA_REL = 1e-5


def python_u(solution, K, X):
    """u = ubar_0 + K (x - xbar_0) of the Python law at each row of X; NaN where infeasible."""
    Z, feas = solution.evaluate_many(X)
    nx = X.shape[1]
    U = Z[:, nx:] + (X - Z[:, :nx]) @ K.T
    return U, feas


def law_scale(solution) -> float:
    return max(1.0, max(float(np.max(np.abs(r.h))) for r in solution.regions))


def near_boundary(solution, X, feas):
    """Whether the Python feasibility changes within delta of each point along an axis."""
    delta = DELTA_REL * law_scale(solution)
    near = np.zeros(X.shape[0], dtype=bool)
    for i in range(X.shape[1]):
        for s in (-1.0, 1.0):
            Y = X.copy()
            Y[:, i] += s * delta
            _, f2 = solution.evaluate_many(Y)
            near |= f2 != feas
    return near


DTYPE = {"float32": np.float32, "float64": np.float64}


def as_sent(v, precision):
    """The value as the C receives it, back in float64 (what Python is given too)."""
    return np.asarray(v, dtype=float).astype(DTYPE[precision]).astype(float)


def dims_of(res):
    """(nx, nu, ny, nv) of an export's tables."""
    t = res.tables
    return (t.nx, t.nu, t.ny, t.nv)


def host_firmware_cache(designs, tmp_path_factory, prefix):
    """(name, precision) -> (HostFirmware, ExportResult) of ``designs[name]``, exported once
    each into its own folder (ctypes caches a loaded .so by path); the tracking family's
    reference dimension is passed on."""
    from tubempc.codegen import export_c
    from tubempc.codegen.host import HostFirmware
    from tubempc.codegen.report import default_scenario

    cache = {}

    def get(name, precision):
        needs("host")
        if (name, precision) not in cache:
            d = designs[name]
            s = d.system
            res = export_c(d, tmp_path_factory.mktemp(f"{prefix}_{name}_{precision}"),
                           precision=precision, scenario=default_scenario(d, steps=120))
            cache[name, precision] = (HostFirmware(res.outdir, (s.nx, s.nu, s.ny, s.n_vertices),
                                                   precision,
                                                   nr=getattr(d, "n_reference", 0)), res)
        return cache[name, precision]

    return get


def fuzz_records(rng, n, ny, J, valid_y):
    """``n`` float32 records of ``ny + J`` values for the fuzz driver: random bit patterns,
    30 % of the values replaced by NaN/Inf/huge/plain specials, then about half the records by
    valid ones (outputs ``valid_y(rng, count)``, Dirichlet weights)."""
    recs = rng.integers(0, 256, size=(n, 4 * (ny + J)), dtype=np.uint8).view(np.float32).copy()
    specials = np.array([np.nan, np.inf, -np.inf, 1e30, 0.0, 1.0, 3e38], dtype=np.float32)
    mask = rng.random(recs.shape) < 0.3
    recs[mask] = rng.choice(specials, size=int(mask.sum()))
    valid = rng.random(len(recs)) < 0.5
    recs[valid] = np.hstack([valid_y(rng, int(valid.sum())),
                             rng.dirichlet(np.ones(J), int(valid.sum()))])
    return recs


def run_fuzz(bdir: Path, recs: np.ndarray) -> list[str]:
    """The sanitized fuzz driver of build folder ``bdir`` on ``recs``: its output lines, one a
    record, after checking it exited cleanly with no sanitizer report."""
    proc = subprocess.run([str(bdir.resolve() / "fuzz")], input=recs.tobytes(),
                          capture_output=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert b"runtime error" not in proc.stderr and b"AddressSanitizer" not in proc.stderr
    lines = proc.stdout.decode().splitlines()
    assert len(lines) == len(recs)
    return lines


def assert_fuzz_matches(fw, recs, lines, step, ny, dtype) -> set[int]:
    """Each fuzz line (status, stage, u_1 as hex bits) equals the ctypes build's
    ``step(y, lam) -> (u, status)`` on the same record, bit for bit (NaN equal to NaN).
    Returns the status codes seen."""
    codes = {"ok": 0, "infeasible": 1, "bad_input": 2}
    for rec, line in zip(recs, lines, strict=True):
        u, status = step(rec[:ny], rec[ny:])
        f = line.split()
        assert int(f[0]) == codes[status] and int(f[1]) == fw.stage
        u_bits = np.frombuffer(bytes.fromhex(f[2])[::-1], dtype=dtype)[0]
        assert np.array_equal(np.array(u_bits, float), u[0], equal_nan=True)
    return {int(ln.split()[0]) for ln in lines}


def sanitized_loop_raw(bdir: Path) -> tuple[str, ...]:
    """The "S " lines of the sanitized closed-loop harness of build folder ``bdir``."""
    proc = subprocess.run([str(bdir.resolve() / "loop")], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return tuple(ln.strip() for ln in proc.stdout.splitlines() if ln.startswith("S "))


def oscillator_design():
    """Not in the repository: x+ = [[1, 0.1], [-0.1 k, 0.95]] x + [0; 0.1] u + w, y = x_1 + v,
    stiffness k in {0.5, 1, 2}; L_j places the poles of A_j - L_j C at 0.5 and 0.6."""
    from scipy.signal import place_poles

    from tubempc.scheduled import ScheduledTubeMPC
    from tubempc.sets import Polytope
    from tubempc.systems import LPVSystem

    A = [np.array([[1.0, 0.1], [-0.1 * k, 0.95]]) for k in (0.5, 1.0, 2.0)]
    C = [np.array([[1.0, 0.0]])] * 3
    L = np.array([place_poles(a.T, C[0].T, [0.5, 0.6]).gain_matrix.T for a in A])
    system = LPVSystem(A=A, B=[np.array([[0.0], [0.1]])] * 3, C=C,
                       X=Polytope.box([-5, -5], [5, 5]), U=Polytope.box([-2], [2]),
                       W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                       V=Polytope.box([-0.005], [0.005]))
    return ScheduledTubeMPC.design(system, np.eye(2), 0.1,
                                   Polytope.box([-0.02, -0.02], [0.02, 0.02]),
                                   observer_gains=L, horizon=2, transient=3)


def small_tracking():
    """Not in the repository, small enough for the ATmega328P (162 regions in (xhat, r)):
    x+ = [[0.6, 0.3], [-0.1 + d, 0.8]] x + [0; 1] u + w, d in {-0.02, 0.02}, y = x1 + v,
    references in [-2, 2] (admissible up to about +-1.25), 2 stages, horizon 2."""
    from scipy.signal import place_poles

    from tubempc.sets import Polytope
    from tubempc.synthesis import dlqr
    from tubempc.systems import LPVSystem
    from tubempc.tracking import TrackingTubeMPC
    from tubempc.tubes import design_tubes

    A = [np.array([[0.6, 0.3], [-0.1 + d, 0.8]]) for d in (-0.02, 0.02)]
    s = LPVSystem(A, np.array([[0.0], [1.0]]), [np.array([[1.0, 0.0]])] * 2,
                  X=Polytope.box([-5.0, -5.0], [5.0, 5.0]), U=Polytope.box([-4.0], [4.0]),
                  W=Polytope.box([-0.01, -0.01], [0.01, 0.01]), V=Polytope.box([-0.01], [0.01]))
    K = -np.asarray(dlqr(s.A_nominal, s.B_nominal, np.eye(2), np.array([[1.0]]))[0])
    L = place_poles(s.A_nominal.T, s.C_nominal.T, [0.2, 0.3]).gain_matrix.T
    tubes = design_tubes(s, np.eye(2), [[1.0]], 2, Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                         observer_gains=[0.7 * L, L], feedback_gains=K.reshape(1, 2),
                         region_sizes=[0.5] * 2, horizon=2)
    return TrackingTubeMPC.design(s, np.eye(2), [[1.0]],
                                  reference_range=Polytope.box([-2.0], [2.0]),
                                  offset_weight=[[5.0]], tubes=tubes, horizon=2)
