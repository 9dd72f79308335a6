"""The on-line half of tube MPC for tracking: observer, stage schedule, the explicit law in
(xhat, r), u = ubar_0 + K_i (xhat - xbar_0), and a reference-signal adapter for
:func:`tubempc.sim.simulate`.

Same conventions as :class:`tubempc.control.TubeMPCController` (the firmware's reference
model): on bad input a strict controller raises :class:`~tubempc.errors.ControllerInputError`
naming the argument, a non-strict one returns the safe input, keeps the estimate and the
stage, and records ``"bad_input"``. A reference outside the design's reference range is bad
input: the explicit laws are not defined there, and the law is never extrapolated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc._validation import as_vector
from tubempc._validation import readonly as _frozen
from tubempc.control.online import (
    STATUS_BAD_INPUT,
    STATUS_INFEASIBLE,
    STATUS_OK,
    ControllerState,
    StepRecord,
    _as_measurement,
)
from tubempc.errors import ControllerInputError, DimensionError
from tubempc.tolerances import CONTAINS_TOL, SIMPLEX_TOL

__all__ = ["TrackingController", "TrackingStepRecord", "ReferenceLoop", "simulate_tracking",
           "as_reference_signal"]


@dataclass(frozen=True)
class TrackingStepRecord(StepRecord):
    """A :class:`~tubempc.control.online.StepRecord` plus the reference r_k the step used and
    the artificial steady state theta (NaN when the status is not ok)."""

    reference: np.ndarray
    theta: np.ndarray


class TrackingController(ControllerState):
    """On-line output-feedback tube MPC for tracking (docs/theory.md, "Tracking").

    At time k with estimate xhat_k, reference r_k and stage i = min(k + 1, N):
    (xbar_0, ubar_0, theta) = kappa_i(xhat_k, r_k); u_k = ubar_0 + K_i (xhat_k - xbar_0);
    xhat_{k+1} = A(lam) xhat_k + B(lam) u_k + L_i (y_k - C(lam) xhat_k).
    """

    def __init__(self, design: Any, xhat0: Any, stage: int = 1, *,
                 strict: bool = False) -> None:
        self._design = design
        self._system = design.system
        self._xhat = as_vector(xhat0, "xhat0", self._system.nx)
        N = len(design.stages)
        if not isinstance(stage, (int, np.integer)) or isinstance(stage, bool) \
                or not 1 <= stage <= N:
            raise DimensionError(f"stage must be an integer in 1..{N}, got {stage!r}")
        if not isinstance(strict, (bool, np.bool_)):
            raise DimensionError(f"strict must be True or False, got {strict!r}")
        self._k = int(stage) - 1
        self._strict = bool(strict)
        self._last: TrackingStepRecord | None = None
        self._safe = np.array(design.safe_input, dtype=float)
        self._range_A, self._range_b = design.reference_range.normalised

    @property
    def strict(self) -> bool:
        return self._strict

    def __repr__(self) -> str:
        return (f"TrackingController(k={self._k}, stage={self.stage}, "
                f"xhat={np.array2string(self._xhat, precision=4)}, strict={self._strict})")

    def _problem(self, y: np.ndarray, lam: np.ndarray, r: np.ndarray) -> tuple[str, str] | None:
        """(argument, what is wrong), or None when the inputs are good."""
        s = self._system
        for name, arr, size in (("y", y, s.ny), ("lam", lam, s.n_vertices),
                                ("r", r, self._design.n_reference)):
            if arr.shape != (size,):
                return name, (f"{name} must be a numeric vector of shape ({size},); got shape "
                              f"{arr.shape}")
            if not all(map(math.isfinite, arr.tolist())):
                return name, f"{name} must be finite; got {arr.tolist()}"
        if min(lam.tolist()) < -SIMPLEX_TOL or abs(math.fsum(lam.tolist()) - 1.0) > SIMPLEX_TOL:
            return "lam", (f"lam must lie on the unit simplex (tolerance {SIMPLEX_TOL:g}); got "
                           f"{lam.tolist()} (sum {math.fsum(lam.tolist())!r})")
        excess = float(np.max(self._range_A @ r - self._range_b))
        if excess > CONTAINS_TOL:
            return "r", (f"r = {r.tolist()} lies outside the design's reference range by "
                         f"{excess:.3g}: the explicit laws are solved only over that range "
                         "(design with a larger reference_range)")
        return None

    def law_output(self, r: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """What the next step would apply for reference ``r``, without stepping:
        ``(xbar0, ubar0, theta, u)``, or None where infeasible."""
        s = self._system
        data = self._design.stages[self.stage - 1]
        out = data.law.evaluate(np.concatenate([self._xhat, np.asarray(r, float)]))
        if out is None:
            return None
        xbar0, ubar0, theta = out[:s.nx], out[s.nx:s.nx + s.nu], out[s.nx + s.nu:]
        return xbar0, ubar0, theta, ubar0 + data.K @ (self._xhat - xbar0)

    def step(self, y: Any, lam: Any, r: Any) -> np.ndarray:
        """Advance one sample: measure ``y`` and ``lam``, take the reference ``r``, return u.

        Parameters
        ----------
        y:
            Measured output, shape ``(ny,)``.
        lam:
            Scheduling weights on the unit simplex, shape ``(n_vertices,)``.
        r:
            Reference of the tracked outputs, shape ``(nr,)``, inside the design's
            reference range (it may be unreachable: the law then aims at the closest
            admissible steady state).

        Returns
        -------
        ndarray
            u_k, shape ``(nu,)``; the design's safe input on bad input or an infeasible
            estimate (``last.status`` says which).
        """
        y, lam, r = _as_measurement(y), _as_measurement(lam), _as_measurement(r)
        s, stage, xhat = self._system, self.stage, self._xhat
        nan_x, nan_u = np.full(s.nx, np.nan), np.full(s.nu, np.nan)
        nan_t = np.full(self._design.steady.n_theta, np.nan)
        problem = self._problem(y, lam, r)
        if problem is not None:
            if self._strict:
                raise ControllerInputError(f"controller.step: {problem[1]}",
                                           argument=problem[0])
            u = self._safe.copy()
            ref = r if r.ndim == 1 else np.zeros(0)
            self._last = TrackingStepRecord(self._k, stage, _frozen(xhat), _frozen(nan_x),
                                            _frozen(nan_u), _frozen(u), STATUS_BAD_INPUT,
                                            _frozen(ref.copy()), _frozen(nan_t))
            return u
        out = self.law_output(r)
        if out is None:
            u, xbar0, ubar0, theta, status = (self._safe.copy(), nan_x, nan_u, nan_t,
                                              STATUS_INFEASIBLE)
        else:
            xbar0, ubar0, theta, u = out
            status = STATUS_OK
        A, B, C = _blend(s, lam)
        data = self._design.stages[stage - 1]
        self._xhat = A @ xhat + B @ u + data.L @ (y - C @ xhat)
        self._last = TrackingStepRecord(self._k, stage, _frozen(xhat), _frozen(xbar0),
                                        _frozen(ubar0), _frozen(u), status, _frozen(r.copy()),
                                        _frozen(theta))
        self._k += 1
        return u

    def reset(self, xhat0: Any) -> None:
        """Start again from ``xhat0`` at stage 1."""
        self._xhat = as_vector(xhat0, "xhat0", self._system.nx)
        self._k, self._last = 0, None


def _blend(s: Any, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.tensordot(lam, s.A, axes=1), np.tensordot(lam, s.B, axes=1),
            np.tensordot(lam, s.C, axes=1))


def as_reference_signal(reference: Any, nr: int) -> Callable[[int], np.ndarray]:
    """``reference`` as a function k -> r_k: a callable, a constant (nr,) vector, or an array
    (steps, nr) held at its last row beyond its end."""
    if callable(reference):
        return lambda k: np.asarray(reference(k), dtype=float).reshape(-1)
    arr = np.asarray(reference, dtype=float)
    if arr.ndim <= 1 and arr.size == nr:
        const = arr.reshape(nr)
        return lambda k: const
    if arr.ndim == 2 and arr.shape[1] == nr and arr.shape[0] >= 1:
        return lambda k: arr[min(int(k), arr.shape[0] - 1)]
    if arr.ndim == 1 and nr == 1 and arr.size >= 1:
        col = arr.reshape(-1, 1)
        return lambda k: col[min(int(k), col.shape[0] - 1)]
    raise DimensionError(f"reference must be a callable k -> r, a vector of shape ({nr},) or an "
                         f"array of shape (steps, {nr}); got shape {arr.shape}")


class ReferenceLoop(ControllerState):
    """A :class:`TrackingController` with a reference signal, seen by
    :func:`tubempc.sim.simulate` as an ordinary output-feedback controller ``step(y, lam)``.

    ``references`` and ``thetas`` record r_k and theta_k of every step. ``preview()`` gives the
    coming step's record without stepping (the adversarial scenario needs it; the stage laws
    take (xhat, r), so simulate's own preview from ``law.evaluate(xhat)`` would not fit).
    """

    def __init__(self, controller: TrackingController, reference: Any) -> None:
        if not isinstance(controller, TrackingController):
            raise DimensionError(f"controller must be a TrackingController; got "
                                 f"{type(controller).__name__}")
        self.controller = controller
        self._signal = as_reference_signal(reference, controller.design.n_reference)
        self.references: list[np.ndarray] = []
        self.thetas: list[np.ndarray] = []

    # ControllerState reads these off the wrapped controller
    _design = property(lambda self: self.controller.design)
    _xhat = property(lambda self: self.controller._xhat)
    _k = property(lambda self: self.controller.k)
    _last = property(lambda self: self.controller.last)

    def step(self, y: Any, lam: Any) -> np.ndarray:
        r = self._signal(self.controller.k)
        u = self.controller.step(y, lam, r)
        self.references.append(np.asarray(r, dtype=float).copy())
        self.thetas.append(np.asarray(self.controller.last.theta, dtype=float).copy())
        return u

    def preview(self) -> StepRecord:
        c = self.controller
        s = c.design.system
        out = c.law_output(self._signal(c.k))
        if out is None:
            nan_x, nan_u = np.full(s.nx, np.nan), np.full(s.nu, np.nan)
            return StepRecord(c.k, c.stage, c.xhat, nan_x, nan_u, nan_u, STATUS_INFEASIBLE)
        xbar0, ubar0, _theta, u = out
        return StepRecord(c.k, c.stage, c.xhat, xbar0, ubar0, u, STATUS_OK)


def simulate_tracking(plant: Any, design: Any, x0: Any, xhat0: Any, steps: int, scenario: Any,
                      reference: Any, **options: Any) -> tuple[Any, ReferenceLoop]:
    """:func:`tubempc.sim.simulate` of ``design``'s tracking controller under ``reference``
    (see :func:`as_reference_signal`); returns the result and the loop (whose
    ``references``/``thetas`` hold r_k and theta_k). ``options`` go to simulate."""
    from tubempc.sim import simulate

    loop = ReferenceLoop(design.controller(xhat0, strict=options.pop("strict", False)),
                         reference)
    return simulate(plant, loop, x0, xhat0, steps, scenario, **options), loop
