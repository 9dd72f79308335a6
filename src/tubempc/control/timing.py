"""Measure the on-line time per step of any controller without changing what it does."""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["TimedController", "SteppingController"]


class SteppingController(Protocol):
    """An on-line controller: ``step(y, lam)`` returns the input to apply."""

    def step(self, y: ArrayLike, lam: ArrayLike) -> np.ndarray: ...


class TimedController:
    """Delegate every attribute to ``controller`` and time each :meth:`step` call.

    ``seconds`` holds the wall time of each step (``time.perf_counter``), the number the
    report's Table 4.1 calls "on-line computational time per step".
    """

    def __init__(self, controller: SteppingController) -> None:
        self._controller = controller
        self.seconds: list[float] = []

    def step(self, y: ArrayLike, lam: ArrayLike) -> np.ndarray:
        t0 = time.perf_counter()
        u = self._controller.step(y, lam)
        self.seconds.append(time.perf_counter() - t0)
        return u

    def __getattr__(self, name: str) -> Any:
        return getattr(self._controller, name)

    @property
    def median_seconds(self) -> float:
        return float(np.median(self.seconds)) if self.seconds else float("nan")

    @property
    def mean_seconds(self) -> float:
        return float(np.mean(self.seconds)) if self.seconds else float("nan")
