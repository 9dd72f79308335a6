"""The record of one closed-loop run, its Theorem 1 flags, costs and plots."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_square
from tubempc.control.report import MARGIN_CONVENTION as _CONVENTION

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from tubempc.control.online import StagedDesign
    from tubempc.systems.lpv import HalfspaceSet

__all__ = ["SimulationResult", "FLAG_NAMES", "MARGIN_CONVENTION"]

#: The sign convention of every margin tubempc reports (certificate, simulation, campaign).
MARGIN_CONVENTION: str = _CONVENTION

#: The per-step conditions of docs/theory.md's Theorem 1, in the order they are reported.
FLAG_NAMES: tuple[str, ...] = ("x_in_X", "u_in_U", "estimation_error_in_tube",
                               "control_error_in_tube", "feasible", "stage_monotone")


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run of :func:`tubempc.sim.simulate` (all arrays read-only).

    With ``T`` the number of steps actually run (``T < steps`` when the run stopped early, see
    ``stop_reason``):

    Attributes
    ----------
    x, xhat:
        Plant state and estimate, ``(T + 1, n)``; ``xhat[k]`` is the estimate step k used.
    xbar, ubar:
        The law's nominal (xbar_0, ubar_0) of each step, ``(T, n)``, ``(T, m)``; NaN where the
        controller reported no law value (status not ok).
    u, y:
        Applied input ``(T, m)`` and measured output ``(T, p)``.
    lam, w, v:
        The scenario's weights ``(T, J)``, disturbance ``(T, n)``, noise ``(T, p)``.
    stage, status:
        The controller's 1-based stage ``(T,)`` (int) and status ``(T,)`` (str).
    x_in_X:
        x_k in X for k = 0..T, ``(T + 1,)`` (None when the plant has no X).
    u_in_U:
        u_k in U, ``(T,)`` (None when the plant has no U).
    estimation_error_in_tube:
        xt_k = x_k - xhat_k in St_{i_k}, ``(T,)``; entry 0 is the initial-error assumption
        x_0 - xhat_0 in St_1 (None without the controller's tubes).
    control_error_in_tube:
        e_k = xhat_k - xbar0_k in Sb_{i_k}, ``(T,)``; False where xbar0_k is NaN (None without
        tubes).
    feasible:
        status == "ok", ``(T,)``.
    stage_monotone:
        stage_0 == 1, stage_k in {stage_{k-1}, stage_{k-1} + 1}, and stage_k <= N when the
        number of stages N is known, ``(T,)``.
    x_margin, u_margin, estimation_margin, control_margin:
        The measured slack behind each flag, with the toolbox's one sign convention
        (:data:`MARGIN_CONVENTION`: positive = the condition holds): min over the set's
        normalised rows of b - a'z, the distance to the nearest face (NaN where undefined;
        None with its flag). A flag holds when its margin is at least ``-tol``.
    admissible, admissible_margin:
        w_k in W and v_k in V (the smaller of the two margins), ``(T,)``, when the plant has W
        or V: whether the scenario kept to the theorem's assumption. Not a condition of the
        theorem, so not counted by :meth:`violations`; check it beside :attr:`all_hold`.
    tol:
        The flag threshold used (``SIM_FLAG_TOL`` by default).
    steps:
        The number of steps requested.
    stop_reason:
        ``None`` if all steps ran, else why the run stopped (status or violated condition).
    tubes, X, U:
        The stage sets and constraint sets the flags were measured against (for the plots).
    """

    x: np.ndarray
    xhat: np.ndarray
    xbar: np.ndarray
    ubar: np.ndarray
    u: np.ndarray
    y: np.ndarray
    lam: np.ndarray
    w: np.ndarray
    v: np.ndarray
    stage: np.ndarray
    status: np.ndarray
    x_in_X: np.ndarray | None
    u_in_U: np.ndarray | None
    estimation_error_in_tube: np.ndarray | None
    control_error_in_tube: np.ndarray | None
    feasible: np.ndarray
    stage_monotone: np.ndarray
    x_margin: np.ndarray | None
    u_margin: np.ndarray | None
    estimation_margin: np.ndarray | None
    control_margin: np.ndarray | None
    admissible: np.ndarray | None
    admissible_margin: np.ndarray | None
    tol: float
    steps: int
    stop_reason: str | None
    tubes: StagedDesign | None = None
    X: HalfspaceSet | None = None
    U: HalfspaceSet | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if isinstance(val, np.ndarray):
                val.setflags(write=False)

    def __repr__(self) -> str:
        failed = {k: v for k, v in self.violations().items() if v}
        verdict = "all hold" if self.all_hold else f"violations {failed}" if failed \
            else "stopped"
        stop = "" if self.stop_reason is None else f", stop_reason={self.stop_reason!r}"
        return (f"SimulationResult(steps={self.n_steps}/{self.steps}, nx={self.x.shape[1]}, "
                f"nu={self.u.shape[1]}, {verdict}{stop})")

    # -- summaries ------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        """Steps actually run (T)."""
        return int(self.u.shape[0])

    @property
    def initial_error_in_tube(self) -> bool | None:
        """x_0 - xhat_0 in St_1 (the theorem's initial-error assumption), None if unknown."""
        flag = self.estimation_error_in_tube
        if flag is None or flag.size == 0:
            return None
        return bool(flag[0])

    def violations(self) -> dict[str, int]:
        """Number of steps at which each measured condition fails (unmeasured ones left out)."""
        out: dict[str, int] = {}
        for name in FLAG_NAMES:
            flag = getattr(self, name)
            if flag is not None:
                out[name] = int(flag.size - np.count_nonzero(flag))
        return out

    @property
    def all_hold(self) -> bool:
        """Every measured condition held at every step and the run was not cut short."""
        return self.stop_reason is None and not any(self.violations().values())

    # -- costs ------------------------------------------------------------------------------
    def _weights(self, Q: ArrayLike, R: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        return (as_square(Q, "Q", self.x.shape[1]), as_square(R, "R", self.u.shape[1]))

    def nominal_cost(self, Q: ArrayLike, R: ArrayLike) -> float:
        """sum_k (xbar_k' Q xbar_k + ubar_k' R ubar_k) over the steps run: the performance cost
        of the report's Table 4.1 (it sums from k = 1; here k counts the run's steps 0..T-1,
        the nominal pair of the first step included). NaN if a step has no nominal pair."""
        Q, R = self._weights(Q, R)
        return float(np.einsum("ki,ij,kj->", self.xbar, Q, self.xbar)
                     + np.einsum("ki,ij,kj->", self.ubar, R, self.ubar))

    def true_cost(self, Q: ArrayLike, R: ArrayLike) -> float:
        """sum_k (x_k' Q x_k + u_k' R u_k), k = 0..T-1: the cost the plant actually incurs."""
        Q, R = self._weights(Q, R)
        x = self.x[:-1]
        return float(np.einsum("ki,ij,kj->", x, Q, x) + np.einsum("ki,ij,kj->", self.u, R, self.u))

    # -- plots ------------------------------------------------------------------------------
    def plot(self, ax: Axes | None = None, *, dims: tuple[int, int] = (0, 1),
             tubes: bool = False, legend: bool = True) -> Axes:
        """State-space trajectories as in the report's Fig. 4.4; see
        :func:`tubempc.sim.plotting.plot_states`."""
        from tubempc.sim.plotting import plot_states

        return plot_states(self, ax, dims=dims, tubes=tubes, legend=legend)

    def plot_inputs(self, ax: Axes | Sequence[Axes] | None = None, *, legend: bool = True
                    ) -> list[Axes]:
        """Inputs over time as in the report's Fig. 4.5; see
        :func:`tubempc.sim.plotting.plot_inputs`."""
        from tubempc.sim.plotting import plot_inputs

        return plot_inputs(self, ax, legend=legend)
