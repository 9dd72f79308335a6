"""The off-line design: tubes + one stage law per stage, as one immutable object.

:class:`OfflineTubeMPC` builds the proposed controller (report section 3 (1), steps 1-4;
docs/theory.md):
gains and tubes from :func:`tubempc.tubes.design_tubes`, then one explicit law per stage from our
mpQP solver. :class:`MayneTubeMPC` builds the conventional output-feedback tube MPC of
Mayne, Raković, Findeisen and Allgöwer (2006), "Robust output feedback model predictive control of
constrained linear systems", Automatica 42(7):1217-1222: one stage for all time, the same QP
solved on-line at every sample.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_matrix
from tubempc.control.laws import ExplicitLaw, OnlineQPLaw
from tubempc.control.online import TubeMPCController
from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.mpqp import MPQP, condensed_mpc
from tubempc.sets import Polytope
from tubempc.sets.certificates import InclusionCertificate, require_all_hold
from tubempc.systems import LPVSystem
from tubempc.tolerances import CONSTRAINT_SHRINK, MAX_HORIZON

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.tubes import TubeSequence, TubeStage

__all__ = ["Design", "DesignStage", "OfflineTubeMPC", "MayneTubeMPC", "stage_problem",
           "stage_indices", "parameter_box", "shrunk", "DesignQualityWarning", "assess_quality"]

KIND_OFFLINE = "offline-tube"
KIND_MAYNE = "mayne2006"


class CertifiedStages:
    """The summary every design family shares (a mixin of the frozen design dataclasses; it
    adds no fields): its number of stages and its smallest certificate margin."""

    stages: tuple[Any, ...]
    certificate: tuple[InclusionCertificate, ...]

    @property
    def n_stages(self) -> int:
        return len(self.stages)

    @property
    def min_margin(self) -> float:
        """The smallest certificate margin (>= CERTIFICATE_MARGIN for a valid design)."""
        return min((c.margin for c in self.certificate), default=float("inf"))


@dataclass(frozen=True)
class DesignStage:
    """Everything of stage i that the on-line controller and the figures need."""

    L: np.ndarray
    K: np.ndarray
    estimation_tube: Polytope
    control_tube: Polytope
    state_region: Polytope
    input_region: Polytope
    law: ExplicitLaw | OnlineQPLaw


@dataclass(frozen=True)
class Design(CertifiedStages):
    """The product of the off-line phase (immutable).

    Attributes
    ----------
    kind:
        ``"offline-tube"`` (the proposed method) or ``"mayne2006"`` (the baseline).
    system:
        The LPV design model.
    Q, R, horizon:
        Cost weights and prediction horizon of the stage problems.
    initial_error:
        The set X0_err that x_0 - xhat_0 must lie in (contained in St_1).
    stages:
        One :class:`DesignStage` per stage, stage i at index i - 1.
    terminal_set, P_f, K_f:
        Terminal set Xf_N, terminal weight and terminal gain (discrete Riccati of the nominal
        model).
    certificate:
        Every condition's LP margin (docs/theory.md), computed at design time.
    safe_input:
        The input returned on every non-ok status (default 0, which lies in the interior of U).
    info:
        Timings and sizes of the off-line work (for ``tubempc info``).
    """

    kind: str
    system: LPVSystem
    Q: np.ndarray
    R: np.ndarray
    horizon: int
    initial_error: Polytope
    stages: tuple[DesignStage, ...]
    terminal_set: Polytope
    P_f: np.ndarray
    K_f: np.ndarray
    certificate: tuple[InclusionCertificate, ...]
    safe_input: np.ndarray
    info: Mapping[str, Any] = field(default_factory=dict)

    def controller(self, xhat0: np.ndarray, stage: int = 1, *,
                   strict: bool = False) -> TubeMPCController:
        """The on-line controller, started at the estimate ``xhat0`` and ``stage`` (default 1).

        ``strict=True`` makes bad input to ``step`` raise
        :class:`~tubempc.errors.ControllerInputError` instead of returning the safe input
        (the default, firmware parity: see :class:`~tubempc.control.TubeMPCController`)."""
        return TubeMPCController(self, xhat0, stage, strict=strict)

    def __repr__(self) -> str:
        s = self.system
        regions = self.info.get("regions")
        extra = f", regions={list(regions)}" if regions else ""
        return (f"Design({self.kind}, nx={s.nx}, nu={s.nu}, ny={s.ny}, "
                f"vertices={s.n_vertices}, stages={self.n_stages}, horizon={self.horizon}"
                f"{extra}, min_margin={self.min_margin:.3e})")

    def stage_problem(self, stage: int) -> MPQP:
        """The mpQP of ``stage`` (1-based) in the parameter xhat (docs/theory.md)."""
        return stage_problem(self.system, self.stages, self.terminal_set, self.P_f, self.Q,
                             self.R, self.horizon, stage)

    def domain_of_attraction(self, stage: int = 1) -> tuple[list[Polytope], float]:
        """The set of estimates xhat for which the stage problem is feasible, exactly, as the
        critical regions of its explicit solution, and its measure (area in 2-D).

        An explicit design answers from its own law; for an on-line QP design (the baseline)
        the same problem is solved explicitly here, only to describe its domain.
        """
        law = self.stages[stage - 1].law
        solution = law.solution if isinstance(law, ExplicitLaw) else \
            self.stage_problem(stage).solve()
        regions = [Polytope(r.H, r.h) for r in solution.regions]
        return regions, float(sum(r.volume for r in regions))

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (JSON) and its arrays beside it (``.npz``); returns the JSON path."""
        from tubempc.control.storage import save_design

        return save_design(self, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> Design:
        """Read a design written by :meth:`save`; a corrupt, foreign or newer file raises
        :class:`~tubempc.errors.DesignFileError`."""
        from tubempc.control.storage import load_design

        return load_design(Path(path))


def parameter_box(state_region: Polytope, control_tube: Polytope) -> Polytope:
    """A box containing every xhat the stage problem can accept: Xbar_i + Sb_i."""
    n = state_region.dim
    directions = np.vstack([np.eye(n), -np.eye(n)])
    h = state_region.support(directions) + control_tube.support(directions)
    return Polytope.box(-h[n:], h[:n])


def shrunk(P: Polytope) -> Polytope:
    """P with every (normalised) half-space moved inward by CONSTRAINT_SHRINK (docs/theory.md,
    numerical soundness): a solver answer that violates the shrunk set by its primal tolerance
    still lies in P itself, where the certificate holds."""
    A, b = P.normalised
    return Polytope(A, b - CONSTRAINT_SHRINK)


def stage_indices(n_stages: int, horizon: int, stage: int) -> list[int]:
    """The 0-based stage whose sets bind the prediction step t = 0..horizon-1 of the stage-
    ``stage`` (1-based) problem: ``min(stage + t, N) - 1``, the stage constraints indexed by
    absolute time (shared by this problem and :func:`tubempc.tracking.problem.
    tracking_stage_problem`).

    Raises
    ------
    DimensionError
        ``stage`` outside 1..N.
    InfeasibleDesignError
        (condition F1) ``stage + horizon < N``: only Xf_N is designed, and it is the terminal
        set of stage i only when i + horizon >= N.
    """
    if not 1 <= stage <= n_stages:
        raise DimensionError(f"stage must be in 1..{n_stages}, got {stage}")
    if stage + horizon < n_stages:
        raise InfeasibleDesignError(
            f"horizon {horizon} with {n_stages} stages needs terminal sets of earlier stages; "
            f"use horizon >= {n_stages - 1}", condition="F1")
    return [min(stage + t, n_stages) - 1 for t in range(horizon)]


def stage_problem(system: LPVSystem, stages: Sequence[TubeStage | DesignStage],
                  terminal_set: Polytope,
                  P_f: np.ndarray, Q: np.ndarray, R: np.ndarray, horizon: int,
                  stage: int) -> MPQP:
    """Build the stage-``stage`` optimisation of docs/theory.md as an mpQP in xhat.

    Decision (xbar_0, ubar_0..ubar_{n-1}); xhat - xbar_0 in Sb_i (shrunk by
    CONSTRAINT_SHRINK; Xbar_i, Ubar_i and Xf come shrunk from the tube design);
    xbar_t in Xbar_{min(i+t,N)}, ubar_t in Ubar_{min(i+t,N)}; xbar_n in Xf. The stage
    constraints are indexed by absolute time, so the shifted solution of stage i is feasible
    for stage i+1.
    """
    index = stage_indices(len(stages), horizon, stage)
    return condensed_mpc(
        system.A_nominal, system.B_nominal, Q, R, P_f, horizon,
        state_sets=[stages[j].state_region for j in index],
        input_sets=[stages[j].input_region for j in index],
        terminal_set=terminal_set,
        Theta=parameter_box(stages[stage - 1].state_region, stages[stage - 1].control_tube),
        initial_state_set=shrunk(stages[stage - 1].control_tube))


def check_weight(M: ArrayLike, name: str, size: int, *, definite: bool) -> np.ndarray:
    """``M`` as a symmetric ``(size, size)`` weight, positive definite (``definite``) or
    semidefinite; the message quotes the smallest eigenvalue and the value.

    Raises
    ------
    DimensionError
        On a wrong shape, NaN/Inf, an asymmetric or an indefinite (negative) matrix.
    """
    W = as_matrix(np.atleast_2d(M), name, (size, size))
    text = np.array2string(W, precision=4, separator=", ").replace("\n", "")
    if not np.allclose(W, W.T):
        raise DimensionError(f"{name} must be symmetric; got {name} = {text}")
    low = float(np.linalg.eigvalsh(W).min())
    if low < 0 or (definite and low <= 0):
        kind = "positive definite" if definite else "positive semidefinite"
        raise DimensionError(f"{name} must be {kind}; its smallest eigenvalue is {low:.4g} "
                             f"({name} = {text})")
    return W


def check_stages(stages: object) -> int:
    """``stages`` as the number of stages N, a positive integer (not a float, not a bool)."""
    if isinstance(stages, bool) or not isinstance(stages, (int, np.integer)) \
            or not 1 <= stages <= MAX_HORIZON:
        raise DimensionError(f"stages (the number of stages N) must be an integer in "
                             f"1..{MAX_HORIZON}; got {stages!r} ({type(stages).__name__})")
    return int(stages)


def _check_initial_error(initial_error: object, system: LPVSystem) -> None:
    from tubempc.errors import EmptySetError

    if not isinstance(initial_error, Polytope):
        raise DimensionError(f"initial_error must be a Polytope (the set X0_err of x0 - xhat0); "
                             f"got {type(initial_error).__name__}")
    if initial_error.dim != system.nx:
        raise DimensionError(f"initial_error must have dimension {system.nx} (nx); got "
                             f"{initial_error.dim}")
    if initial_error.is_empty:
        raise EmptySetError("initial_error (the set X0_err that x0 - xhat0 lies in) is empty: "
                            "no point satisfies its inequalities (for a box, check lower <= "
                            "upper in every coordinate)")


def _check_weights(Q: ArrayLike, R: ArrayLike, system: LPVSystem, horizon: int
                   ) -> tuple[np.ndarray, ...]:
    Q = check_weight(Q, "Q", system.nx, definite=False)
    R = check_weight(R, "R", system.nu, definite=True)
    if not isinstance(horizon, (int, np.integer)) or isinstance(horizon, bool) \
            or not 1 <= horizon <= MAX_HORIZON:
        raise DimensionError(f"horizon must be a positive integer of at most {MAX_HORIZON}, "
                             f"got {horizon!r}")
    return Q, R


def _check_tubes(tubes: TubeSequence, system: LPVSystem, Q: np.ndarray, R: np.ndarray,
                 horizon: int) -> None:
    """The tubes must be those of this system, cost and horizon: P_f is the Riccati matrix of
    (Abar, Bbar, Q, R), which the convergence argument needs, and the terminal set was built for
    the tubes' horizon."""
    tube_system = getattr(tubes, "system", system)
    for name in ("A", "B", "C"):
        mine, theirs = np.asarray(getattr(system, name)), np.asarray(getattr(tube_system, name))
        if mine.shape != theirs.shape or not np.array_equal(mine, theirs):
            raise DimensionError(f"tubes were designed for another system ({name} differs)")
    for name, M in (("Q", Q), ("R", R)):
        theirs = getattr(tubes, name, None)
        if theirs is not None and (np.shape(theirs) != M.shape
                                   or not np.allclose(theirs, M, rtol=1e-12, atol=0.0)):
            raise DimensionError(f"{name} differs from the {name} the tubes (and their terminal "
                                 f"weight P_f) were designed with")
    tube_horizon = getattr(tubes, "horizon", None)
    if tube_horizon is not None and horizon < tube_horizon \
            and horizon < len(tubes.stages) - 1:
        raise DimensionError(f"horizon {horizon} is shorter than the horizon {tube_horizon} the "
                             "tubes' terminal set was built for")


def _output_rows(system: LPVSystem) -> np.ndarray:
    # z = (xbar_0, ubar_0, ..., ubar_{n-1}) when the initial nominal state is free.
    return np.arange(system.nx + system.nu)


def _build(kind: str, system: LPVSystem, tubes: TubeSequence, Q: np.ndarray, R: np.ndarray,
           horizon: int, make_law: Callable[[MPQP], ExplicitLaw | OnlineQPLaw],
           safe_input: ArrayLike | None, info: dict[str, Any]) -> Design:
    _check_tubes(tubes, system, Q, R, horizon)
    safe = np.zeros(system.nu) if safe_input is None else np.asarray(safe_input, dtype=float)
    if safe.shape != (system.nu,) or not system.U.contains(safe):
        raise DimensionError(f"safe_input must be a point of U of shape ({system.nu},), "
                             f"got {safe!r}")
    # Re-certified here, whoever built the tubes: a Design never carries a failing certificate.
    certificate = require_all_hold(tuple(tubes.certify()), "tube")
    stages: list[DesignStage] = []
    for i, st in enumerate(tubes.stages, start=1):
        problem = stage_problem(system, tubes.stages, tubes.terminal_set, tubes.P_f, Q, R,
                                horizon, i)
        t0 = time.perf_counter()
        law = make_law(problem)
        info.setdefault("law_seconds", []).append(time.perf_counter() - t0)
        stages.append(DesignStage(L=np.asarray(st.L), K=np.asarray(st.K),
                                  estimation_tube=st.estimation_tube,
                                  control_tube=st.control_tube, state_region=st.state_region,
                                  input_region=st.input_region, law=law))
    return Design(kind=kind, system=system, Q=Q, R=R, horizon=int(horizon),
                  initial_error=tubes.initial_error,
                  stages=tuple(stages), terminal_set=tubes.terminal_set,
                  P_f=np.asarray(tubes.P_f), K_f=np.asarray(tubes.K_f),
                  certificate=certificate, safe_input=safe, info=info)


class OfflineTubeMPC:
    """The proposed off-line output-feedback tube MPC (Bumroongsri and Kheawhom, report
    MRG6180035, section 3 (1)), in docs/theory.md's sound reading."""

    @staticmethod
    def design(system: LPVSystem, Q: ArrayLike, R: ArrayLike, horizon: int,
               stages: int | None = None, initial_error: Polytope | None = None, *,
               tubes: TubeSequence | None = None,
               progress: Callable[..., None] | None = None,
               safe_input: ArrayLike | None = None,
               synthesis_progress: Callable[[str], None] | None = None,
               quality: bool = True, **tube_options: Any) -> Design:
        """Design gains, tubes, certificate and one explicit law per stage, all off-line.

        Either pass ``stages`` and ``initial_error`` (and options for
        :func:`tubempc.tubes.design_tubes`, e.g. ``starts``), or a ready ``tubes`` sequence.
        ``progress`` is called as ``progress(stage=i, regions=found, pending=candidates)``
        during the mpQP solves, ``synthesis_progress`` with one line of text per step of the
        tube synthesis.

        With ``quality`` (default), the design's domain of attraction is compared with X and
        with the maximal robust control invariant set (:func:`tubempc.tubes.design_quality`,
        an upper bound no design can beat): the numbers go to ``design.info["quality"]``, and
        a :class:`DesignQualityWarning` is issued when the domain is a small fraction of the
        bound.
        """
        Q, R = _check_weights(Q, R, system, horizon)
        t0 = time.perf_counter()
        if tubes is None:
            from tubempc.tubes import design_tubes

            if stages is None or initial_error is None:
                raise DimensionError("pass stages and initial_error, or tubes")
            stages = check_stages(stages)
            _check_initial_error(initial_error, system)
            if synthesis_progress is not None:
                tube_options["progress"] = synthesis_progress
            tubes = design_tubes(system, Q, R, stages, initial_error, **tube_options)
        info: dict[str, Any] = {"tube_seconds": time.perf_counter() - t0}

        stage_counter = iter(range(1, 10**9))

        def explicit(problem: MPQP) -> ExplicitLaw:
            stage = next(stage_counter)
            report = None if progress is None else (
                lambda regions, pending: progress(stage=stage, regions=regions,
                                                  pending=pending))
            solution = problem.solve(progress=report)
            return ExplicitLaw(solution.restrict(_output_rows(system)))

        design = _build(KIND_OFFLINE, system, tubes, Q, R, horizon, explicit, safe_input, info)
        info["regions"] = [st.law.n_regions for st in design.stages]
        if quality:
            info["quality"] = assess_quality(design)
        return design


class DesignQualityWarning(UserWarning):
    """The domain of attraction is a small fraction of what some controller could keep safe."""


#: seconds the maximal RCI bound of the quality report may take (a looser bound after it).
QUALITY_BOUND_TIME_LIMIT = 20.0


def assess_quality(design: Design) -> dict[str, Any]:
    """:func:`tubempc.tubes.design_quality` of ``design`` as a JSON-ready dict (the numbers a
    user must know: domain volume, its ratios to X and to the bound, and the summary line);
    warns with :class:`DesignQualityWarning` when the domain is a small fraction of the bound.
    """
    import warnings

    from tubempc.tubes.quality import design_quality

    t0 = time.perf_counter()
    q = design_quality(design, time_limit=QUALITY_BOUND_TIME_LIMIT)
    out = {"domain_volume": q.domain_volume, "x_volume": q.x_volume,
           "bound_volume": q.bound_volume, "bound_converged": bool(q.bound.converged),
           "bound_iterations": int(q.bound.iterations), "ratio_to_X": q.ratio_to_X,
           "ratio_to_bound": q.ratio_to_bound, "warning": q.warning, "summary": q.summary(),
           "seconds": time.perf_counter() - t0}
    if q.warning is not None:
        warnings.warn(q.summary(), DesignQualityWarning, stacklevel=3)
    return out


class MayneTubeMPC:
    """Conventional output-feedback tube MPC (Mayne et al. 2006), docs/theory.md's baseline:
    constant
    L, K and tubes, the stage QP solved on-line with daqp at every sample."""

    @staticmethod
    def design(system: LPVSystem, Q: ArrayLike, R: ArrayLike, horizon: int,
               initial_error: Polytope | None = None, *, tubes: TubeSequence | None = None,
               safe_input: ArrayLike | None = None, **tube_options: Any) -> Design:
        Q, R = _check_weights(Q, R, system, horizon)
        t0 = time.perf_counter()
        if tubes is None:
            from tubempc.tubes import design_tubes

            if initial_error is None:
                raise DimensionError("pass initial_error, or tubes")
            _check_initial_error(initial_error, system)
            tubes = design_tubes(system, Q, R, 1, initial_error, **tube_options)
        if len(tubes.stages) != 1:
            raise DimensionError(f"the baseline has one stage, got {len(tubes.stages)}")
        info: dict[str, Any] = {"tube_seconds": time.perf_counter() - t0}

        def online(problem: MPQP) -> OnlineQPLaw:
            return OnlineQPLaw(problem, _output_rows(system))

        design = _build(KIND_MAYNE, system, tubes, Q, R, horizon, online, safe_input, info)
        return design
