"""Discretisation of continuous-time models: exact zero-order hold and forward Euler.

The zero-order-hold map is the classical one (e.g. Franklin, Powell & Workman, *Digital Control
of Dynamic Systems*, 3rd ed., sec. 4.3): with the input held constant over a sample,

    A_d = exp(Ac dt),   B_d = int_0^dt exp(Ac s) ds Bc,

both read off one matrix exponential of the augmented matrix [[Ac, Bc], [0, 0]] dt (Van Loan,
1978), which stays exact when Ac is singular (no inverse of Ac is needed).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from tubempc._validation import as_matrix, as_scalar
from tubempc.errors import DimensionError

__all__ = ["c2d_zoh", "c2d_euler", "c2d"]


def _check_pair(Ac: ArrayLike, Bc: ArrayLike, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    Ac = as_matrix(Ac, "Ac")
    if Ac.shape[0] != Ac.shape[1]:
        raise DimensionError(f"Ac must be square; got shape {Ac.shape}")
    Bc = as_matrix(Bc, "Bc", (Ac.shape[0], None))
    dt = as_scalar(dt, "dt", positive=True)
    return Ac, Bc, dt


def c2d_zoh(Ac: ArrayLike, Bc: ArrayLike, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``dx/dt = Ac x + Bc u``.

    Parameters
    ----------
    Ac : (n, n) array_like
    Bc : (n, m) array_like
    dt : float
        Sampling time, > 0.

    Returns
    -------
    (A, B) : tuple of ndarray
        ``A = expm(Ac dt)``, ``B = int_0^dt expm(Ac s) ds Bc`` (Van Loan's augmented exponential).
    """
    Ac, Bc, dt = _check_pair(Ac, Bc, dt)
    n, m = Bc.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = Ac
    aug[:n, n:] = Bc
    E = expm(aug * dt)
    return E[:n, :n].copy(), E[:n, n:].copy()


def c2d_euler(Ac: ArrayLike, Bc: ArrayLike, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward-Euler discretisation ``A = I + dt Ac``, ``B = dt Bc``.

    Euler is what the report uses for the CSTR design model (case 1.2); it keeps the
    vertex structure (it is affine in Ac, Bc), but it misstates stability for stiff or fast
    modes, so simulate plants with :func:`c2d_zoh`.
    """
    Ac, Bc, dt = _check_pair(Ac, Bc, dt)
    return np.eye(Ac.shape[0]) + dt * Ac, dt * Bc


def c2d(Ac: ArrayLike, Bc: ArrayLike, dt: float, method: str = "zoh"
        ) -> tuple[np.ndarray, np.ndarray]:
    """Dispatch to :func:`c2d_zoh` (``method="zoh"``) or :func:`c2d_euler` (``"euler"``)."""
    if method == "zoh":
        return c2d_zoh(Ac, Bc, dt)
    if method == "euler":
        return c2d_euler(Ac, Bc, dt)
    raise DimensionError(f"method must be 'zoh' or 'euler'; got {method!r}")
