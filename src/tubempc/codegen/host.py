"""The host build of the firmware through ctypes: the equivalence tests' window on the C.

:class:`HostFirmware` loads ``build/host/libtubempc.so`` of an exported folder and offers the
same ``step(y, lam)`` as :class:`tubempc.control.TubeMPCController` (plus the C status), the
scheduled family's stateless ``act`` (``tmpc_act``), the tracking family's ``step_ref(y, lam,
r)`` (``tmpc_step_ref``, as :meth:`tubempc.tracking.TrackingController.step`), and a batched
law evaluation (one C call for many points, so 10^5 states cost milliseconds).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._validation import as_matrix, as_vector
from tubempc.codegen.build import build
from tubempc.codegen.tables import CodegenError

__all__ = ["HostFirmware", "STATUS_NAMES"]

#: C status code -> the Python controller's status string.
STATUS_NAMES = {0: "ok", 1: "infeasible", 2: "bad_input"}


class HostFirmware:
    """The generated controller, compiled for the host and called through ctypes.

    Parameters
    ----------
    outdir:
        A folder written by :func:`~tubempc.codegen.export_c` (built here if needed).
    dims:
        ``(nx, nu, ny, nv)`` of the design.
    precision:
        ``"float32"`` or ``"float64"``, as exported.
    nr:
        References of a tracking design (0 for the other families): the laws' point is then
        (xhat, r), of dimension ``nx + nr``.
    """

    def __init__(self, outdir: str | Path, dims: tuple[int, int, int, int],
                 precision: str, nr: int = 0) -> None:
        bdir = build(outdir, "host")
        self._lib = ctypes.CDLL(str((bdir / "libtubempc.so").resolve()))
        self.nx, self.nu, self.ny, self.nv = dims
        self.nr = int(nr)
        self.dtype = np.float32 if precision == "float32" else np.float64
        real = ctypes.c_float if precision == "float32" else ctypes.c_double
        self._real_p = ctypes.POINTER(real)
        size = self._lib.tmpc_sizeof_state()
        self._state = ctypes.create_string_buffer(int(size))
        lib = self._lib
        lib.tmpc_step.restype = ctypes.c_int
        lib.tmpc_law.restype = ctypes.c_int
        lib.tmpc_locate.restype = ctypes.c_int
        lib.tmpc_law_batch.restype = ctypes.c_int
        lib.tmpc_law_batch.argtypes = [ctypes.c_uint, ctypes.c_long, ctypes.c_void_p,
                                       ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        self._xhat_view = np.frombuffer(self._state, dtype=self.dtype, count=self.nx)
        self._xhat_view_w = self._xhat_view

    def _flat(self, v: Any) -> np.ndarray:
        """``v`` as a contiguous 1-D array of the working precision, values as they are (NaN
        and all: the C checks them); the callers check the shape."""
        return np.ascontiguousarray(np.asarray(v, dtype=self.dtype).reshape(-1))

    def _ptr(self, a: np.ndarray) -> Any:
        return a.ctypes.data_as(self._real_p)

    def reset(self, xhat0: Any) -> None:
        """``tmpc_init`` at ``xhat0``."""
        x = np.ascontiguousarray(as_vector(xhat0, "xhat0", self.nx), dtype=self.dtype)
        self._lib.tmpc_init(self._state, self._ptr(x))

    def set_state(self, xhat: Any, stage: int) -> None:
        """Overwrite the C state (estimate and 1-based stage): used to compare single steps
        from the same state (the controller's own dynamics, y held fixed, need not be
        stable, so two free-running controllers drift apart from rounding alone)."""
        self._xhat_view_w[:] = as_vector(xhat, "xhat", self.nx)
        off = self.nx * np.dtype(self.dtype).itemsize
        np.frombuffer(self._state, dtype=np.uint16, count=1, offset=off)[0] = int(stage)

    @property
    def xhat(self) -> np.ndarray:
        """The estimate the next step uses (a float64 copy)."""
        return np.array(self._xhat_view, dtype=float)

    @property
    def stage(self) -> int:
        off = self.nx * np.dtype(self.dtype).itemsize
        return int(np.frombuffer(self._state, dtype=np.uint16, count=1, offset=off)[0])

    def step(self, y: Any, lam: Any) -> tuple[np.ndarray, str]:
        """One ``tmpc_step``; values are passed as they are (NaN, Inf and all), only their
        shapes are checked. Returns ``(u, status)``."""
        yv = self._flat(y)
        lv = self._flat(lam)
        if yv.shape != (self.ny,) or lv.shape != (self.nv,):
            raise CodegenError(f"y must have shape ({self.ny},) and lam ({self.nv},); got "
                               f"{yv.shape} and {lv.shape}")
        u = np.zeros(self.nu, dtype=self.dtype)
        code = self._lib.tmpc_step(self._state, self._ptr(yv), self._ptr(lv), self._ptr(u))
        return u.astype(float), STATUS_NAMES[code]

    def step_ref(self, y: Any, lam: Any, r: Any) -> tuple[np.ndarray, str]:
        """One ``tmpc_step_ref`` of the tracking family; values passed as they are (NaN,
        Inf, a reference outside the range), only shapes checked. Returns ``(u, status)``.

        Raises
        ------
        CodegenError
            The firmware is not of the tracking family, or a shape is wrong.
        """
        if not self.nr or not hasattr(self._lib, "tmpc_step_ref"):
            raise CodegenError("tmpc_step_ref is the tracking family's step; this firmware "
                               "was exported from another family (or nr was not given)")
        yv = self._flat(y)
        lv = self._flat(lam)
        rv = self._flat(r)
        if yv.shape != (self.ny,) or lv.shape != (self.nv,) or rv.shape != (self.nr,):
            raise CodegenError(f"y must have shape ({self.ny},), lam ({self.nv},) and r "
                               f"({self.nr},); got {yv.shape}, {lv.shape} and {rv.shape}")
        u = np.zeros(self.nu, dtype=self.dtype)
        code = self._lib.tmpc_step_ref(self._state, self._ptr(yv), self._ptr(lv),
                                       self._ptr(rv), self._ptr(u))
        return u.astype(float), STATUS_NAMES[code]

    def act(self, stage: int, xhat: Any, y: Any, lam: Any) -> tuple[np.ndarray, np.ndarray, str]:
        """One ``tmpc_act`` of the scheduled family (no state): ``(u, xhat_next, status)``,
        as :meth:`tubempc.scheduled.ScheduledController.peek` at ``stage``. Values are passed
        as they are (NaN and all); ``stage`` is passed unchecked (the C checks it).

        Raises
        ------
        CodegenError
            The firmware is of the tube family (it has no ``tmpc_act``), or a shape is wrong.
        """
        if not hasattr(self._lib, "tmpc_act"):
            raise CodegenError("tmpc_act is the scheduled family's stage map; this firmware "
                               "was exported from a tube design")
        x = self._flat(xhat)
        yv = self._flat(y)
        lv = self._flat(lam)
        if x.shape != (self.nx,) or yv.shape != (self.ny,) or lv.shape != (self.nv,):
            raise CodegenError(f"xhat must have shape ({self.nx},), y ({self.ny},) and lam "
                               f"({self.nv},); got {x.shape}, {yv.shape} and {lv.shape}")
        u = np.zeros(self.nu, dtype=self.dtype)
        xn = np.zeros(self.nx, dtype=self.dtype)
        code = self._lib.tmpc_act(ctypes.c_uint(int(stage)), self._ptr(x), self._ptr(yv),
                                  self._ptr(lv), self._ptr(u), self._ptr(xn))
        return u.astype(float), xn.astype(float), STATUS_NAMES[code]

    def law_many(self, stage: int, X: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``tmpc_law`` and ``tmpc_locate`` at every row of ``X`` (k, nx), or (k, nx + nr)
        points (xhat, r) of a tracking design, in one C call.

        Returns ``(U (k, nu), status (k,) int, region (k,) int)``; U is NaN where not ok.
        """
        Xc = np.ascontiguousarray(as_matrix(X, "X", (None, self.nx + self.nr)),
                                  dtype=self.dtype)
        k = Xc.shape[0]
        U = np.full((k, self.nu), np.nan, dtype=self.dtype)
        status = np.zeros(k, dtype=np.intc)
        region = np.zeros(k, dtype=np.intc)
        self._lib.tmpc_law_batch(int(stage), k, Xc.ctypes.data, U.ctypes.data,
                                 status.ctypes.data, region.ctypes.data)
        return U.astype(float), status.astype(int), region.astype(int)
