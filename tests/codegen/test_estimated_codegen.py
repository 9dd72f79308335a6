"""The bed's estimated controller in C (codegen._c_estimated): host build against Python."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest

from tubempc.codegen._c_estimated import estimated_sources
from tubempc.errors import CodegenError

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no host C compiler (cc)")


def _build(tmp_path, model, st, precision):
    for name, text in estimated_sources(model, st, precision=precision).items():
        (tmp_path / name).write_text(text)
    lib = tmp_path / f"libest_{precision}.so"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                    "-shared", "-fPIC", "-o", str(lib), "tubempc.c", "tubempc_data.c"],
                   cwd=tmp_path, check=True, capture_output=True)
    real = ctypes.c_double if precision == "float64" else ctypes.c_float

    class State(ctypes.Structure):
        _fields_ = [("xhat", real * 3), ("stage", ctypes.c_uint16)]

    so = ctypes.CDLL(str(lib))
    return so, State, real


def _python_law(model, st, zhat, y):
    """The law and observer exactly as simulate_offset_free evaluates them."""
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    Aa = np.block([[Ab, st.E[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    u = st.b * zhat[2] + float((st.K @ (zhat[:2] - st.a * zhat[2]))[0])
    nu = y - zhat[1]
    return u, Aa @ zhat + np.r_[Bb[:, 0], 0.0] * u + st.L[:, 0] * nu


def _replay(so, State, real, zhat0, ys):
    s = State()
    so.tmpc_init(ctypes.byref(s), (real * 3)(*zhat0))
    u, lam = (real * 1)(), (real * 1)(1.0)
    us, zs = [], []
    for y in ys:
        status = so.tmpc_step(ctypes.byref(s), ctypes.byref((real * 1)(y)), lam, u)
        assert status == 0 and s.stage == 1
        us.append(u[0])
        zs.append(list(s.xhat))
    return np.array(us), np.array(zs)


def _random_design(rng):
    """A system not in the repo: a random stable augmented design (2 states + 1 shift)."""
    A = np.array([[0.9, 0.05], [0.02, 0.8]]) + 0.01 * rng.standard_normal((2, 2))
    B = np.array([[0.01], [0.1]])
    model = SimpleNamespace(A=np.stack([A] * 4), B=np.stack([B] * 4))
    st = SimpleNamespace(E=rng.standard_normal(2) * 0.1, L=rng.standard_normal((3, 1)) * 0.3,
                         K=rng.standard_normal((1, 2)), a=rng.standard_normal(2),
                         b=float(rng.standard_normal()))
    return model, st


@pytest.fixture(scope="module")
def design_32():
    from tubempc.cases.case_3 import estimated_designs

    return estimated_designs()["3.2"]


def test_float64_build_equals_python_on_a_twin_run(design_32, tmp_path):
    """The 3.2 design's run from 67 C on the twin: fed the run's measurements, the C step
    gives the run's inputs and estimates to rounding (float64) and to float32's (float32)."""
    from tubempc.cases.case_3_estimated import estimated_run

    m, st, tc = design_32
    run = estimated_run(m, st, tc, (1.0, 1.15), 0.2, 0.1, np.random.default_rng(2), steps=60)
    ys = run.x[:-1, 1] + run.v
    zhat0 = np.r_[tc.xhat0, tc.dhat0]
    for precision, tol in (("float64", 1e-11), ("float32", 2e-4)):
        so, State, real = _build(tmp_path, m, st, precision)
        us, zs = _replay(so, State, real, zhat0, ys)
        assert np.max(np.abs(us - run.u)) <= tol, precision
        assert np.max(np.abs(zs[:, 2] - run.dhat[1:])) <= tol, precision


def test_a_random_design_not_in_the_repo(tmp_path):
    rng = np.random.default_rng(7)
    model, st = _random_design(rng)
    so, State, real = _build(tmp_path, model, st, "float64")
    zhat, ys = rng.standard_normal(3), rng.standard_normal(40)
    us, zs = _replay(so, State, real, zhat, ys)
    for k, y in enumerate(ys):
        u, zhat = _python_law(model, st, zhat, y)
        assert abs(us[k] - u) <= 1e-12 * max(1.0, abs(u)) and np.allclose(zs[k], zhat,
                                                                          rtol=1e-12, atol=1e-12)


def test_bad_measurement_keeps_the_estimate(tmp_path):
    model, st = _random_design(np.random.default_rng(1))
    so, State, real = _build(tmp_path, model, st, "float64")
    s = State()
    z0 = [0.3, -1.0, 2.0]
    so.tmpc_init(ctypes.byref(s), (real * 3)(*z0))
    u = (real * 1)()
    for bad in (float("nan"), float("inf"), -float("inf")):
        assert so.tmpc_step(ctypes.byref(s), ctypes.byref((real * 1)(bad)), None, u) == 2
        assert list(s.xhat) == z0
        assert u[0] == pytest.approx(_python_law(model, st, np.array(z0), 0.0)[0], abs=1e-12)
    assert so.tmpc_step(None, ctypes.byref((real * 1)(0.0)), None, u) == 2


def test_bad_precision_and_matrices_are_refused():
    model, st = _random_design(np.random.default_rng(3))
    with pytest.raises(CodegenError, match="precision"):
        estimated_sources(model, st, precision="float16")
    st.K = np.array([[np.nan, 1.0]])
    with pytest.raises(CodegenError, match="K"):
        estimated_sources(model, st)
