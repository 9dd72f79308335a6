"""The on-line half: observer, stage schedule, stage law and u = ubar_0 + K_i (xhat - xbar_0).

One controller class serves both the proposed method (explicit laws, point location) and the
Mayne et al. (2006) baseline (one stage, QP solved on-line): the difference is only the stage law
the :class:`~tubempc.control.design.Design` carries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar

import numpy as np

from tubempc._validation import readonly as _frozen
from tubempc.errors import ControllerInputError, DimensionError
from tubempc.tolerances import SIMPLEX_TOL

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.control.design import Design

__all__ = ["StepRecord", "TubeMPCController", "STATUS_OK", "STATUS_INFEASIBLE",
           "STATUS_BAD_INPUT"]

STATUS_OK = "ok"
STATUS_INFEASIBLE = "infeasible"
STATUS_BAD_INPUT = "bad_input"


@dataclass(frozen=True)
class StepRecord:
    """What one call of :meth:`TubeMPCController.step` did (for logging and the theorem checks).

    ``xhat`` is the estimate the step used (xhat_k), ``stage`` the 1-based stage i_k,
    ``xbar0``/``ubar0`` the law's output (NaN when the status is not ok), ``u`` the input applied.
    """

    k: int
    stage: int
    xhat: np.ndarray
    xbar0: np.ndarray
    ubar0: np.ndarray
    u: np.ndarray
    status: str



def _as_measurement(value: object) -> np.ndarray:
    """A float array of ``value``, or an empty one when it is not numeric (then the step
    reports bad input instead of raising: the firmware cannot raise either)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return np.zeros(0)
    return arr.reshape(-1) if arr.ndim <= 1 else arr


class StagedDesign(Protocol):
    """What :class:`ControllerState` needs of a design: its stages (their sets)."""

    @property
    def stages(self) -> Sequence[Any]: ...


#: The design family a controller runs (Design, ScheduledDesign, ...).
_D = TypeVar("_D", bound=StagedDesign)


class ControllerState(Generic[_D]):
    """What simulation and the logs read off an on-line controller, whatever its family:
    ``design``, ``tubes`` (the stage sets, for the theorem checks), ``xhat`` (the estimate the
    next step will use), ``k``, ``stage`` (1-based, the one the next step will use) and
    ``last`` (the last :class:`StepRecord`). Subclasses keep ``_design``, ``_xhat``, ``_k``
    and ``_last``; ``_design.stages`` holds the stages."""

    _design: _D
    _xhat: np.ndarray
    _k: int
    _last: StepRecord | None

    @property
    def design(self) -> _D:
        return self._design

    @property
    def tubes(self) -> _D:
        """The stage sets (``.stages[i].estimation_tube`` ...), for the theorem checks."""
        return self._design

    @property
    def xhat(self) -> np.ndarray:
        """The estimate the next step will use."""
        return self._xhat.copy()

    @property
    def k(self) -> int:
        return self._k

    @property
    def stage(self) -> int:
        """The 1-based stage the next step will use."""
        return min(self._k + 1, len(self._design.stages))

    @property
    def last(self) -> StepRecord | None:
        return self._last


class TubeMPCController(ControllerState["Design"]):
    """On-line output-feedback tube MPC (docs/theory.md, "Online law, stage i").

    At time k with estimate xhat_k and stage i_k = min(k + 1, N):
    (xbar_0, ubar_0) = kappa_i(xhat_k); u_k = ubar_0 + K_i (xhat_k - xbar_0);
    xhat_{k+1} = A(lam) xhat_k + B(lam) u_k + L_i (y_k - C(lam) xhat_k).

    On bad input (y or lam of the wrong shape, NaN/Inf, lam off the simplex) a strict controller
    (``strict=True``) raises :class:`~tubempc.errors.ControllerInputError` naming the argument,
    and changes nothing; a non-strict one (the default) returns the design's safe input, leaves
    the estimate and the stage unchanged and records ``"bad_input"`` in :attr:`last`, as the
    generated firmware does (it cannot raise). Where the stage problem is infeasible at xhat_k
    (outside the law's domain) it returns the safe input and records ``"infeasible"``: the law
    is never extrapolated. The
    observer still runs then, since the estimate stays meaningful whatever input was applied.

    Parameters
    ----------
    design:
        The off-line design.
    xhat0:
        The initial estimate.
    stage:
        The 1-based stage to start at (default 1, i.e. time k = 0). Starting at stage i > 1
        means resuming a loop at time k = i - 1: the theorem then assumes the estimation
        and control errors lie in St_i and Sb_i.
    strict:
        Raise on bad input instead of returning the safe input. The default is ``False``: this
        controller is the reference model of the generated C firmware, step for step (status
        codes, the held estimate), and the code-generation, HIL and campaign checks compare
        the two on bad input too; a silently safe input is also the right behaviour in a loop
        that must not stop. Use ``strict=True`` in scripts and notebooks, where a wrong shape
        or a NaN is a programming error that should stop the script. An infeasible estimate
        is not bad input: it is reported by the status ``"infeasible"`` in both modes.
    """

    def __init__(self, design: Design, xhat0: np.ndarray, stage: int = 1, *,
                 strict: bool = False) -> None:
        from tubempc._validation import as_vector

        self._design = design
        self._system = design.system
        self._xhat = as_vector(xhat0, "xhat0", self._system.nx)
        n_stages = len(design.stages)
        if not isinstance(stage, (int, np.integer)) or isinstance(stage, bool) \
                or not 1 <= stage <= n_stages:
            raise DimensionError(f"stage must be an integer in 1..{n_stages}, got {stage!r}")
        self._k = int(stage) - 1
        if not isinstance(strict, (bool, np.bool_)):
            raise DimensionError(f"strict must be True or False, got {strict!r}")
        self._strict = bool(strict)
        self._last: StepRecord | None = None
        self._safe = np.array(design.safe_input, dtype=float)
        # Vertex stacks flattened once, so A(lam) = sum_j lam_j A_j is one small mat-vec per
        # step (the inputs were validated already; LPVSystem.matrices would check them again).
        sysm = self._system
        J = sysm.n_vertices
        self._A_flat = np.asarray(sysm.A, dtype=float).reshape(J, -1)
        self._B_flat = np.asarray(sysm.B, dtype=float).reshape(J, -1)
        self._C_flat = np.asarray(sysm.C, dtype=float).reshape(J, -1)

    # what sim and the logs read: design, tubes, xhat, k, stage, last (ControllerState)

    @property
    def strict(self) -> bool:
        """Whether bad input raises (True) or gives the safe input (False)."""
        return self._strict

    def __repr__(self) -> str:
        s = self._system
        return (f"TubeMPCController({self._design.kind}, nx={s.nx}, nu={s.nu}, "
                f"stages={self._design.n_stages}, k={self._k}, stage={self.stage}, "
                f"xhat={np.array2string(self._xhat, precision=4)}, strict={self._strict})")

    # -- the step ---------------------------------------------------------------------------
    def _valid_inputs(self, y: np.ndarray, lam: np.ndarray) -> bool:
        sysm = self._system
        if y.shape != (sysm.ny,) or lam.shape != (sysm.n_vertices,):
            return False
        values = y.tolist() + lam.tolist()
        if not all(map(math.isfinite, values)):
            return False
        return min(lam.tolist()) >= -SIMPLEX_TOL and abs(math.fsum(lam.tolist()) - 1.0) \
            <= SIMPLEX_TOL

    def _input_problem(self, y: np.ndarray, lam: np.ndarray) -> tuple[str, str]:
        """(argument, what is wrong) for the strict error."""
        sysm = self._system
        for name, arr, size in (("y", y, sysm.ny), ("lam", lam, sysm.n_vertices)):
            if arr.shape != (size,):
                return name, (f"{name} must be a numeric vector of shape ({size},); got shape "
                              f"{arr.shape}")
            if not np.all(np.isfinite(arr)):
                return name, f"{name} must be finite; got {arr.tolist()}"
        return "lam", (f"lam must lie on the unit simplex (entries >= 0, sum 1, tolerance "
                       f"{SIMPLEX_TOL:g}); got {lam.tolist()} (sum {math.fsum(lam.tolist())!r})")

    def step(self, y: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Advance one sample: measure ``y`` and the scheduling weights ``lam``, return ``u``.

        Parameters
        ----------
        y:
            Measured output, shape ``(ny,)``.
        lam:
            Scheduling weights on the unit simplex, shape ``(n_vertices,)``.
        """
        y, lam = _as_measurement(y), _as_measurement(lam)
        stage = self.stage
        data = self._design.stages[stage - 1]
        nx, nu = self._system.nx, self._system.nu
        nan_x, nan_u = np.full(nx, np.nan), np.full(nu, np.nan)
        xhat = self._xhat
        if not self._valid_inputs(y, lam):
            if self._strict:
                argument, message = self._input_problem(y, lam)
                raise ControllerInputError(f"controller.step: {message}", argument=argument)
            u = self._safe.copy()
            self._last = StepRecord(self._k, stage, _frozen(xhat), _frozen(nan_x),
                                    _frozen(nan_u), _frozen(u), STATUS_BAD_INPUT)
            return u
        out = data.law.evaluate(xhat)
        if out is None:
            u, xbar0, ubar0, status = self._safe.copy(), nan_x, nan_u, STATUS_INFEASIBLE
        else:
            xbar0, ubar0 = out[:nx], out[nx:nx + nu]
            u = ubar0 + data.K @ (xhat - xbar0)
            status = "ok"
        A = (lam @ self._A_flat).reshape(nx, nx)
        B = (lam @ self._B_flat).reshape(nx, nu)
        C = (lam @ self._C_flat).reshape(-1, nx)
        self._xhat = A @ xhat + B @ u + data.L @ (y - C @ xhat)
        self._last = StepRecord(self._k, stage, _frozen(xhat), _frozen(xbar0), _frozen(ubar0),
                                _frozen(u), status)
        self._k += 1
        return u

    def reset(self, xhat0: np.ndarray) -> None:
        """Start again from ``xhat0`` at stage 1."""
        from tubempc._validation import as_vector

        self._xhat = as_vector(xhat0, "xhat0", self._system.nx)
        self._k, self._last = 0, None
