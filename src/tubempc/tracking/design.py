"""Tube MPC for tracking: the off-line design (tubes, terminal set for tracking, certificate,
one explicit law per stage in (xhat, r)).

Limon, Alvarado, Alamo, Camacho (2008), "MPC for tracking piecewise constant references for
constrained linear systems", Automatica 44:2382-2387, and Limon, Alvarado, Alamo, Camacho
(2010), "Robust tube-based MPC for tracking of constrained linear systems with additive
disturbances", J. Process Control 20:248-260, on the off-line output-feedback LPV tubes of
docs/theory.md. The argument (every inclusion, recursive feasibility under reference jumps,
convergence to the closest admissible steady state) is docs/theory.md, section "Tracking";
the user guide is docs/tracking.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._validation import as_scalar
from tubempc.control.design import (
    CertifiedStages,
    _check_initial_error,
    _check_tubes,
    check_stages,
    check_weight,
)
from tubempc.control.laws import ExplicitLaw
from tubempc.errors import DimensionError, EmptySetError, InfeasibleDesignError
from tubempc.mpqp import MPQP
from tubempc.sets import InclusionCertificate, Polytope, inclusion_margin, scale_about
from tubempc.sets.certificates import require_all_hold
from tubempc.systems import LPVSystem
from tubempc.tolerances import CERTIFICATE_MARGIN, CONSTRAINT_SHRINK, MAX_HORIZON
from tubempc.tubes.sequence import TubeSequence, TubeStage, certify_sequence

from .problem import output_rows, shrunk, tracking_stage_problem
from .steady import SteadyStateMap, admissible_steady_states, steady_state_map

__all__ = ["TrackingTubeMPC", "TrackingDesign", "TrackingStage", "certify_tracking",
           "KIND_TRACKING", "TRACKING_SLACK"]

KIND_TRACKING = "tracking-tube"
#: Tightening of Theta_s beyond the exact Pontryagin differences: CONSTRAINT_SHRINK for a
#: solver answer outside the posed set plus CERTIFICATE_MARGIN, so TR-X / TR-U hold with at
#: least CERTIFICATE_MARGIN (the tube design's T1 slack, docs/theory.md).
TRACKING_SLACK = CERTIFICATE_MARGIN + CONSTRAINT_SHRINK
#: daqp's "no lower bound" for the one-sided rows of the closest-steady-state QP.
_NO_LOWER_BOUND = -1e30


@dataclass(frozen=True)
class TrackingStage:
    """Stage i of a tracking design: the tube stage's data and its explicit law in (xhat, r),
    whose output is (xbar_0, ubar_0, theta)."""

    index: int
    L: np.ndarray
    K: np.ndarray
    estimation_tube: Polytope
    control_tube: Polytope
    state_region: Polytope
    input_region: Polytope
    outer_region: Polytope
    law: ExplicitLaw


@dataclass(frozen=True)
class TrackingDesign(CertifiedStages):
    """The product of :meth:`TrackingTubeMPC.design` (immutable).

    Attributes
    ----------
    kind : ``"tracking-tube"``.
    system, Q, R, horizon, initial_error : as in :class:`tubempc.control.Design`.
    offset_weight : T (nr, nr), the weight of the offset cost |G theta - r|_T^2.
    steady : the steady-state map (xs, us) = (Mx, Mu) theta and the tracked outputs E.
    reference_range : the box (polytope) of references the laws are solved for.
    stages : one :class:`TrackingStage` per stage.
    terminal_set, P_f, K_f : the tube design's Xf, the Riccati matrix and gain of
        (Abar, Bbar, Q, R).
    terminal_fraction : alpha, Delta = alpha Xf.
    delta : Delta, the set of x - xs of the terminal set for tracking.
    theta_set : Theta_s, the admissible steady states.
    template : the tube template directions (kept for re-certification on load).
    certificate : the tube conditions and the tracking conditions (TR-*), LP margins.
    safe_input : the input of every non-ok step.
    info : timings and sizes.
    """

    kind: str
    system: LPVSystem
    Q: np.ndarray
    R: np.ndarray
    offset_weight: np.ndarray
    horizon: int
    initial_error: Polytope
    steady: SteadyStateMap
    reference_range: Polytope
    stages: tuple[TrackingStage, ...]
    terminal_set: Polytope
    P_f: np.ndarray
    K_f: np.ndarray
    terminal_fraction: float
    delta: Polytope
    theta_set: Polytope
    template: np.ndarray
    certificate: tuple[InclusionCertificate, ...]
    safe_input: np.ndarray
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def n_reference(self) -> int:
        return self.steady.n_reference

    def __repr__(self) -> str:
        s = self.system
        return (f"TrackingDesign(nx={s.nx}, nu={s.nu}, nr={self.n_reference}, "
                f"vertices={s.n_vertices}, stages={self.n_stages}, horizon={self.horizon}, "
                f"regions={[st.law.n_regions for st in self.stages]}, "
                f"min_margin={self.min_margin:.3e})")

    def stage_problem(self, stage: int) -> MPQP:
        """The mpQP of ``stage`` (1-based) in the parameter (xhat, r)."""
        return tracking_stage_problem(
            self.system.A_nominal, self.system.B_nominal, self.Q, self.R, self.P_f,
            self.offset_weight, self.steady, self.stages, shrunk(self.delta), self.theta_set,
            self.reference_range, self.horizon, stage)

    def closest_admissible(self, r: Any) -> np.ndarray:
        """theta_s(r) = argmin over Theta_s of |G theta - r|_T: the steady state the loop
        converges to for a constant reference r (docs/theory.md, "Tracking")."""
        import daqp

        from tubempc._validation import as_vector

        rr = as_vector(r, "r", self.n_reference)
        G, T = self.steady.G, self.offset_weight
        H = np.array(G.T @ T @ G, dtype=float)
        A, b = np.array(self.theta_set.A, dtype=float), np.array(self.theta_set.b, dtype=float)
        x, _, flag, _ = daqp.solve(H, np.array(-G.T @ T @ rr, dtype=float), A, b,
                                   np.full(b.size, _NO_LOWER_BOUND),
                                   np.zeros(b.size, dtype=np.int32))
        if flag not in (1, 2):  # Theta_s is non-empty by construction
            raise InfeasibleDesignError("the admissible steady states are empty",
                                        condition="TR-X")
        return np.asarray(x)

    def feasible(self, xhat: Any, stage: int = 1) -> bool:
        """Whether the stage problem is feasible at the estimate ``xhat`` (for every reference
        of the range alike: r enters only the cost)."""
        from tubempc._validation import as_vector

        x = as_vector(xhat, "xhat", self.system.nx)
        if not 1 <= int(stage) <= self.n_stages:
            raise DimensionError(f"stage must be in 1..{self.n_stages}, got {stage}")
        r = np.asarray(self.reference_range.interior_point(), dtype=float)
        return self.stages[int(stage) - 1].law.evaluate(np.concatenate([x, r])) is not None

    def to_tube_sequence(self) -> TubeSequence:
        """The tube part as a :class:`~tubempc.tubes.TubeSequence` (for its certificate)."""
        stages = tuple(TubeStage(index=st.index, L=st.L, K=st.K,
                                 estimation_tube=st.estimation_tube,
                                 control_tube=st.control_tube, state_region=st.state_region,
                                 input_region=st.input_region, outer_region=st.outer_region)
                       for st in self.stages)
        return TubeSequence(system=self.system, stages=stages,
                            initial_error=self.initial_error, terminal_set=self.terminal_set,
                            P_f=self.P_f, K_f=self.K_f, Q=self.Q, R=self.R,
                            horizon=self.horizon, template=self.template)

    def controller(self, xhat0: Any, stage: int = 1, *, strict: bool = False) -> Any:
        """The on-line :class:`~tubempc.tracking.TrackingController` started at ``xhat0``."""
        from .controller import TrackingController

        return TrackingController(self, xhat0, stage, strict=strict)

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (JSON) and its arrays (``.npz``) beside it; returns the JSON path."""
        from .storage import save_tracking

        return save_tracking(self, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> TrackingDesign:
        """Read and re-certify a design written by :meth:`save`."""
        from .storage import load_tracking

        return load_tracking(Path(path))


def certify_tracking(system: LPVSystem, stage_N: Any, K_f: np.ndarray, steady: SteadyStateMap,
                     delta: Polytope, theta_set: Polytope) -> tuple[InclusionCertificate, ...]:
    """The tracking conditions of docs/theory.md ("Tracking") as LP margins.

    TR-inv: (Abar + Bbar K_f) Delta ⊆ Delta shrunk by CONSTRAINT_SHRINK (the posed set).
    TR-0:   0 ⊆ Delta posed, the margin being the radius of a ball about 0 inside it (the
            convergence argument moves theta by a small step inside that ball).
    TR-X:   Mx Theta_s ⊕ Delta ⊆ Xbar_N.   TR-U: Mu Theta_s ⊕ K_f Delta ⊆ Ubar_N.
    TR-SS (every vertex j): (A_j + B_j K_N) Sb_N ⊕ [(A_j - Abar) Mx + (B_j - Bbar) Mu] Theta_s
            ⊕ L_N C_j St_N ⊕ L_N V ⊆ Sb_N: the stationary control tube holds the model
            mismatch of a nominal trajectory resting at any admissible steady state.
    """
    n, m = system.nx, system.nu
    Ab, Bb = system.A_nominal, system.B_nominal
    A_K = Ab + Bb @ K_f
    out = [
        InclusionCertificate("TR-inv", inclusion_margin(shrunk(delta), [(A_K, delta)]),
                             None, None, "(Abar + Bbar K_f) Delta ⊆ Delta (posed)"),
        InclusionCertificate("TR-0", inclusion_margin(shrunk(delta), [np.zeros(n)]), None,
                             None, "0 in the interior of Delta (posed): the offset lemma"),
        InclusionCertificate("TR-X", inclusion_margin(
            stage_N.state_region, [(steady.Mx, theta_set), (np.eye(n), delta)]), None, None,
            "Mx Theta_s + Delta ⊆ Xbar_N"),
        InclusionCertificate("TR-U", inclusion_margin(
            stage_N.input_region, [(steady.Mu, theta_set), (K_f, delta)]), None, None,
            "Mu Theta_s + K_f Delta ⊆ Ubar_N"),
    ]
    for j in range(system.n_vertices):
        D = (system.A[j] - Ab) @ steady.Mx + (system.B[j] - Bb) @ steady.Mu
        terms = [(system.A[j] + system.B[j] @ stage_N.K, stage_N.control_tube), (D, theta_set),
                 (stage_N.L @ system.C[j], stage_N.estimation_tube), (stage_N.L, system.V)]
        out.append(InclusionCertificate("TR-SS", inclusion_margin(stage_N.control_tube, terms),
                                        None, j, "C2 at every admissible steady state"))
    del m
    return tuple(out)


def _check_reference_range(reference_range: Any, nr: int) -> Polytope:
    if not isinstance(reference_range, Polytope):
        raise DimensionError(f"reference_range must be a Polytope of dimension {nr} (the "
                             f"tracked outputs); got {type(reference_range).__name__}")
    if reference_range.dim != nr:
        raise DimensionError(f"reference_range must have dimension {nr} (rows of tracked); "
                             f"got {reference_range.dim}")
    if reference_range.is_empty:
        raise EmptySetError("reference_range is empty")
    if not reference_range.is_bounded:
        raise DimensionError("reference_range must be bounded (the laws are solved over it)")
    return reference_range


def _check_horizon(horizon: Any) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) \
            or not 1 <= horizon <= MAX_HORIZON:
        raise DimensionError(f"horizon must be an integer in 1..{MAX_HORIZON}, got "
                             f"{horizon!r}")
    return int(horizon)


class TrackingTubeMPC:
    """Off-line output-feedback tube MPC for tracking piecewise constant references (Limon et
    al. 2008, 2010) on the LPV tubes of docs/theory.md."""

    @staticmethod
    def design(system: LPVSystem, Q: Any, R: Any, initial_error: Polytope | None = None, *,
               reference_range: Polytope, offset_weight: Any, tracked: Any = None,
               horizon: int = 10, stages: int | None = None, tubes: TubeSequence | None = None,
               terminal_fraction: float = 0.5, safe_input: Any = None,
               progress: Callable[..., None] | None = None,
               **tube_options: Any) -> TrackingDesign:
        """Design tubes (or take ``tubes``), the terminal set for tracking, the certificate
        and one explicit law per stage in the parameter (xhat, r).

        Parameters
        ----------
        system:
            The LPV design model.
        Q, R:
            Stage cost weights; Q must be positive definite (the convergence argument needs
            |xbar - xs|_Q to vanish only at xs).
        initial_error:
            X0_err; with ``stages`` designs the tubes by :func:`tubempc.tubes.design_tubes`
            (``tube_options`` passed on). Not needed with ``tubes``.
        reference_range:
            The references r the laws are solved for (a bounded polytope in R^nr). It may
            reach beyond the admissible steady states: such a reference is unreachable and
            the loop goes to the closest admissible steady state.
        offset_weight:
            T (nr, nr), positive definite: the offset cost |G theta - r|_T^2.
        tracked:
            E (nr, nx), the tracked outputs (default: y = C(nominal) x).
        horizon:
            Prediction horizon n (>= N - 1).
        terminal_fraction:
            alpha in (0, 1]: Delta = alpha Xf. Smaller alpha admits more steady states and
            a smaller terminal region around each.
        safe_input:
            Input returned on every non-ok step (default 0, which must lie in U).
        progress:
            ``progress(stage=i, regions=found, pending=candidates)`` during the mpQP solves.

        Raises
        ------
        DimensionError
            Bad shapes or weights, a tracked output that does not determine the steady state.
        EmptySetError
            No admissible steady state (Theta_s empty).
        InfeasibleDesignError
            A certificate margin below CERTIFICATE_MARGIN (condition, stage, vertex named).
        """
        Q = check_weight(Q, "Q", system.nx, definite=True)
        R = check_weight(R, "R", system.nu, definite=True)
        horizon = _check_horizon(horizon)
        alpha = as_scalar(terminal_fraction, "terminal_fraction", positive=True)
        if not alpha <= 1.0:
            raise DimensionError(f"terminal_fraction must be in (0, 1]; got {alpha}")
        E = np.asarray(system.C_nominal if tracked is None else tracked, dtype=float)
        t0 = time.perf_counter()
        if tubes is None:
            from tubempc.tubes import design_tubes

            if stages is None or initial_error is None:
                raise DimensionError("pass stages and initial_error, or tubes")
            stages = check_stages(stages)
            _check_initial_error(initial_error, system)
            tubes = design_tubes(system, Q, R, stages, initial_error, horizon=horizon,
                                 **tube_options)
        _check_tubes(tubes, system, Q, R, horizon)
        info: dict[str, Any] = {"tube_seconds": time.perf_counter() - t0}
        steady = steady_state_map(system.A_nominal, system.B_nominal, E)
        T = check_weight(offset_weight, "offset_weight", steady.n_reference, definite=True)
        rng = _check_reference_range(reference_range, steady.n_reference)
        safe = np.zeros(system.nu) if safe_input is None else np.asarray(safe_input, float)
        if safe.shape != (system.nu,) or not system.U.contains(safe):
            raise DimensionError(f"safe_input must be a point of U of shape ({system.nu},), "
                                 f"got {safe!r}")
        last = tubes.stages[-1]
        delta = scale_about(tubes.terminal_set, np.zeros(system.nx), alpha)
        K_f = np.asarray(tubes.K_f, dtype=float)
        theta_set = admissible_steady_states(steady, last.state_region, last.input_region,
                                             delta, K_f, TRACKING_SLACK)
        certificate = require_all_hold(
            tuple(certify_sequence(tubes))
            + certify_tracking(system, last, K_f, steady, delta, theta_set), "tracking tube")
        return _assemble(system, tubes, Q, R, T, horizon, steady, rng, float(alpha), delta,
                         theta_set, certificate, safe, info, progress)


def _assemble(system: LPVSystem, tubes: Any, Q: np.ndarray, R: np.ndarray, T: np.ndarray,
              horizon: int, steady: SteadyStateMap, rng: Polytope, alpha: float,
              delta: Polytope, theta_set: Polytope,
              certificate: tuple[InclusionCertificate, ...], safe: np.ndarray,
              info: dict[str, Any], progress: Callable[..., None] | None) -> TrackingDesign:
    """The explicit laws and the design object; :meth:`TrackingTubeMPC.design` calls it only
    after every condition of ``certificate`` holds."""
    K_f = np.asarray(tubes.K_f, dtype=float)
    rows = output_rows(system.nx, system.nu, steady.n_theta, horizon)
    built: list[TrackingStage] = []
    info["law_seconds"] = []
    for i, st in enumerate(tubes.stages, start=1):
        problem = tracking_stage_problem(
            system.A_nominal, system.B_nominal, Q, R, np.asarray(tubes.P_f), T, steady,
            tubes.stages, shrunk(delta), theta_set, rng, horizon, i)
        if np.any(problem.B[:, system.nx:] != 0.0):
            # The argument for reference jumps: r may only enter the cost.
            raise InfeasibleDesignError(f"stage {i}: the reference enters the constraints",
                                        condition="TR-R", stage=i)
        report = None if progress is None else (
            lambda regions, pending, i=i: progress(stage=i, regions=regions,
                                                   pending=pending))
        t1 = time.perf_counter()
        solution = problem.solve(progress=report)
        info["law_seconds"].append(time.perf_counter() - t1)
        built.append(TrackingStage(index=i, L=np.asarray(st.L), K=np.asarray(st.K),
                                   estimation_tube=st.estimation_tube,
                                   control_tube=st.control_tube,
                                   state_region=st.state_region,
                                   input_region=st.input_region,
                                   outer_region=st.outer_region,
                                   law=ExplicitLaw(solution.restrict(rows))))
    info["regions"] = [st.law.n_regions for st in built]
    info["theta_vertices"] = np.asarray(theta_set.vertices).tolist()
    # How large the LPV mismatch of a nominal trajectory at rest gets (docs/theory.md): per
    # vertex j, max over the admissible steady states of |(A_j - Abar) xs + (B_j - Bbar) us|_inf.
    Vt = np.asarray(theta_set.vertices, dtype=float)
    info["steady_state_mismatch"] = [
        float(np.max(np.abs(Vt @ ((system.A[j] - system.A_nominal) @ steady.Mx
                                  + (system.B[j] - system.B_nominal) @ steady.Mu).T)))
        for j in range(system.n_vertices)]
    return TrackingDesign(
        kind=KIND_TRACKING, system=system, Q=Q, R=R, offset_weight=T, horizon=horizon,
        initial_error=tubes.initial_error, steady=steady, reference_range=rng,
        stages=tuple(built), terminal_set=tubes.terminal_set, P_f=np.asarray(tubes.P_f),
        K_f=K_f, terminal_fraction=alpha, delta=delta, theta_set=theta_set,
        template=np.asarray(tubes.template), certificate=certificate, safe_input=safe,
        info=info)
