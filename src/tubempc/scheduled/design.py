"""Scheduled tubes: an output-feedback robust MPC that uses the measured lambda on-line.

docs/theory.md, "Scheduled tubes" (the extension to designs scheduled on the measured
lambda) gives the argument. In short, with B constant and C constant (or L common):

* observer  xhat+ = A(lam) xhat + B u + L(lam) nu,  nu = y - C(lam) xhat,  L(lam) = sum lam_j L_j
* control   u = sum_j lam_j kappa_i(A_j xhat + L_j nu): one explicit law kappa_i per stage,
  evaluated at the J vertex points p_j and mixed with the measured weights.

Because nu is measured before u is applied, xhat+ = sum_j lam_j (p_j + B u_j) is a convex
combination of the vertex successors p_j + B kappa_i(p_j), each in the next stage's set D_{i+1}
(convex): no model-mismatch term, no bilinear term. The sets D_i are robust controllable sets
(Kerrigan 2000) down to the maximal robust control invariant set of the observer state inside
X ⊖ St (or inside a terminal region); St is a multi-vertex RPI set of the estimation error
(Raković et al. 2005, extended to vertex matrices by :func:`tubempc.sets.rpi_outer_multi`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tubempc.control.laws import ExplicitLaw
from tubempc.errors import (
    DimensionError,
    EmptySetError,
    InfeasibleDesignError,
    NotConvergedError,
)
from tubempc.mpqp import MPQP
from tubempc.scheduled.certificate import certify_scheduled, law_cover_gap
from tubempc.scheduled.estimation import innovation_terms, stationary_tube, transient_tubes
from tubempc.scheduled.sets import RCIResult, erode, law_domain, maximal_rci, one_step_set
from tubempc.sets import InclusionCertificate, Polytope
from tubempc.sets.certificates import require_all_hold
from tubempc.systems import LPVSystem
from tubempc.tolerances import SCHEDULED_COVER_TOL, SCHEDULED_SHRINK

__all__ = ["ScheduledStage", "ScheduledDesign", "ScheduledTubeMPC", "KIND_SCHEDULED",
           "ScheduledSets", "scheduled_sets", "design_from_sets", "compact_state_region"]

KIND_SCHEDULED = "scheduled-tube"


@dataclass(frozen=True)
class ScheduledStage:
    """Stage i of a scheduled design (stage N is stationary).

    Attributes
    ----------
    index : int
        i (1-based).
    domain : Polytope
        D_i: the estimate xhat_k lies in it at stage i = min(k + 1, N) (Theorem 1 below).
    law_domain : Polytope
        P_i = D_{i+1} ⊕ (-B U) (both eroded): where the stage law kappa_i is defined.
    law : ExplicitLaw
        kappa_i(p) = argmin (p + B u)' P (p + B u) + u' R u  s.t.  p + B u in D_{i+1},
        u in U (eroded by SCHEDULED_SHRINK); explicit, piecewise affine on P_i.
    estimation_tube : Polytope
        St_i, containing x - xhat at stage i (the stationary St from stage M + 1 on).
    L : ndarray (J, n, p)
        The per-vertex observer gains L_j.
    """

    index: int
    domain: Polytope
    law_domain: Polytope
    law: ExplicitLaw
    estimation_tube: Polytope
    L: np.ndarray

    @property
    def control_tube(self) -> Polytope:
        """The set the closed-loop checks measure ``xhat - xbar0`` against: D_i, since the
        record's xbar0 is the origin (this family has no nominal trajectory)."""
        return self.domain


@dataclass(frozen=True)
class ScheduledDesign:
    """The product of :meth:`ScheduledTubeMPC.design` (immutable).

    ``stages[i - 1]`` is stage i; ``certificate`` holds every inclusion of the argument with
    its LP margin (all >= CERTIFICATE_MARGIN); ``cost_P`` is the weight of the one-step cost
    (the Riccati matrix of the nominal model); ``terminal_set`` is D_N.
    """

    kind: str
    system: LPVSystem
    Q: np.ndarray
    R: np.ndarray
    horizon: int
    initial_error: Polytope
    observer_gains: np.ndarray
    estimation_tube: Polytope
    state_region: Polytope
    stages: tuple[ScheduledStage, ...]
    cost_P: np.ndarray
    certificate: tuple[InclusionCertificate, ...]
    safe_input: np.ndarray
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def n_stages(self) -> int:
        return len(self.stages)

    @property
    def terminal_set(self) -> Polytope:
        return self.stages[-1].domain

    @property
    def min_margin(self) -> float:
        return min(c.margin for c in self.certificate)

    def start_margin(self, xhat0: Any) -> float:
        """Depth of ``xhat0`` inside D_1 (>= 0 iff it is a feasible start)."""
        An, bn = self.stages[0].domain.normalised
        return float(np.min(bn - An @ np.asarray(xhat0, dtype=float)))

    def domain_of_attraction(self, stage: int = 1) -> tuple[list[Polytope], float]:
        """D_stage (one polytope) and its area: the estimates from which stage ``stage`` can
        start."""
        D = self.stages[stage - 1].domain
        return [D], float(D.volume)

    def save(self, path: Any) -> Any:
        """Write ``path`` (JSON) and its arrays (``.npz``); returns the JSON path."""
        from tubempc.scheduled.storage import save_scheduled

        return save_scheduled(self, path)

    @classmethod
    def load(cls, path: Any) -> ScheduledDesign:
        """Read and re-certify a design written by :meth:`save`."""
        from tubempc.scheduled.storage import load_scheduled

        return load_scheduled(path)

    def controller(self, xhat0: Any, stage: int = 1) -> Any:
        """The on-line controller (:class:`tubempc.scheduled.ScheduledController`)."""
        from tubempc.scheduled.controller import ScheduledController

        return ScheduledController(self, xhat0, stage)


def _common(mats: Sequence[np.ndarray], name: str) -> np.ndarray:
    first = np.asarray(mats[0], dtype=float)
    if any(not np.array_equal(np.asarray(M, dtype=float), first) for M in mats[1:]):
        raise DimensionError(f"the scheduled family needs {name} the same at every vertex "
                             f"(docs/theory.md: with {name}(lam) varying, per-vertex inputs are "
                             "not admissible); design for "
                             "tubempc.scheduled.with_common_input(system) (one common B, the "
                             "rest in W) or use OfflineTubeMPC")
    return first


def _observer_gains(system: LPVSystem, gains: Any) -> np.ndarray:
    J, n, p = system.n_vertices, system.nx, system.ny
    L = np.asarray(gains, dtype=float)
    if L.shape == (n, p):
        L = np.broadcast_to(L, (J, n, p)).copy()
    if L.shape != (J, n, p):
        raise DimensionError(f"observer_gains must be ({n}, {p}) or ({J}, {n}, {p}); got "
                             f"{L.shape}")
    C = [np.asarray(c, dtype=float) for c in system.C]
    if any(not np.array_equal(c, C[0]) for c in C[1:]) and \
            any(not np.array_equal(Lj, L[0]) for Lj in L[1:]):
        raise DimensionError("per-vertex observer gains need C the same at every vertex: "
                             "(A(lam) - L(lam) C(lam)) is bilinear in lam otherwise; pass one "
                             "common gain")
    L.setflags(write=False)
    return L


def _weights(Q: Any, R: Any, system: LPVSystem) -> tuple[np.ndarray, np.ndarray]:
    Qm = np.asarray(Q, dtype=float)
    Rm = np.atleast_2d(np.asarray(R, dtype=float))
    if Qm.shape != (system.nx, system.nx) or Rm.shape != (system.nu, system.nu):
        raise DimensionError(f"Q must be ({system.nx}, {system.nx}) and R ({system.nu}, "
                             f"{system.nu}); got {Qm.shape} and {Rm.shape}")
    if not (np.all(np.isfinite(Qm)) and np.all(np.isfinite(Rm))) \
            or not np.allclose(Qm, Qm.T) or not np.allclose(Rm, Rm.T):
        raise DimensionError("Q and R must be finite and symmetric")
    if np.linalg.eigvalsh(Qm).min() < 0 or np.linalg.eigvalsh(Rm).min() <= 0:
        raise DimensionError("Q must be positive semidefinite and R positive definite")
    return Qm, Rm


def _stage_law(target: Polytope, domain: Polytope, B: np.ndarray, U: Polytope,
               P: np.ndarray, R: np.ndarray) -> ExplicitLaw:
    """kappa(p) = argmin (p + B u)' P (p + B u) + u' R u s.t. p + B u in target, u in U
    (both eroded by SCHEDULED_SHRINK), explicit over ``domain``."""
    t_s = erode(target, extra=SCHEDULED_SHRINK)
    u_s = erode(U, extra=SCHEDULED_SHRINK)
    Ht, ht = t_s.normalised
    Hu, hu = u_s.normalised
    m = B.shape[1]
    H = B.T @ P @ B + R
    A = np.vstack([Ht @ B, Hu])
    b = np.concatenate([ht, hu])
    Bth = np.vstack([-Ht, np.zeros((Hu.shape[0], B.shape[0]))])
    problem = MPQP(H, np.zeros(m), B.T @ P, A, b, Bth, domain)
    return ExplicitLaw(problem.solve().restrict(np.arange(m)))


@dataclass(frozen=True)
class ScheduledSets:
    """The set part of a scheduled design for fixed gains (no laws yet): what the synthesis
    (:mod:`tubempc.scheduled.search`) scores before it pays for the explicit laws.

    ``tubes[i - 1]`` is St_i and ``sets[i - 1]`` is D_i (i = 1..N); ``stationary`` is St,
    ``region`` the tightened X ⊖ St, ``rci`` the result of :func:`maximal_rci` (D_N).
    """

    tubes: tuple[Polytope, ...]
    sets: tuple[Polytope, ...]
    stationary: Polytope
    region: Polytope
    rci: RCIResult


def compact_state_region(system: LPVSystem, state_bounds: Polytope | None) -> Polytope:
    """X ∩ state_bounds, which must be compact (the sets are computed inside it)."""
    X = system.X if state_bounds is None else (system.X & state_bounds)
    if not X.is_bounded:
        raise DimensionError("X is unbounded: pass state_bounds (a polytope that makes "
                             "X ∩ state_bounds compact)")
    return X


def scheduled_sets(system: LPVSystem, L: np.ndarray, initial_error: Polytope, X: Polytope,
                   terminal_region: Polytope | None, horizon: int, transient: int, *,
                   stationary: Polytope | None = None, rci: RCIResult | None = None,
                   tubes: Sequence[Polytope] | None = None,
                   rci_max_iter: int = 200) -> ScheduledSets:
    """St, the transient tubes St_1..St_M and the sets D_1..D_N (N = M + horizon + 1) for the
    gains ``L`` (J, n, p); ``stationary``, ``rci`` and ``tubes`` (at least M transient tubes of
    :func:`transient_tubes`, whose first M are those of M) may be passed in when already known
    for these gains (St and D_N do not depend on M); ``rci_max_iter`` caps the iterations of
    :func:`maximal_rci`.

    Raises
    ------
    InfeasibleDesignError
        ``"T1-X"`` when X ⊖ St_i is empty, ``"RCI"`` when no robust control invariant set
        exists in X ⊖ St, ``"S1"`` when D_1 is empty.
    """
    B = np.asarray(system.B[0], dtype=float)
    A = [np.asarray(a, dtype=float) for a in system.A]
    St = stationary_tube(system, L) if stationary is None else stationary
    M = int(transient)
    tubes = list(transient_tubes(system, L, initial_error, St, M) if tubes is None
                 else tubes[:M])
    if len(tubes) != M:
        raise DimensionError(f"tubes must hold at least {M} transient tubes; got {len(tubes)}")
    tubes += [St] * (int(horizon) + 1)  # N = transient + horizon + 1 stages

    def tightened(S: Polytope) -> Polytope:
        Xs = erode(X, [(np.eye(system.nx), S)], SCHEDULED_SHRINK)
        if Xs.is_empty:
            raise InfeasibleDesignError("X ⊖ St is empty", condition="T1-X")
        return Xs

    Xs = tightened(St)
    if rci is None:
        region = Xs if terminal_region is None else (Xs & terminal_region)
        try:
            rci = maximal_rci(region, A, B, system.U, innovation_terms(system, L, St),
                              max_iter=rci_max_iter)
        except EmptySetError as exc:
            raise InfeasibleDesignError(f"no robust control invariant set: {exc}",
                                        condition="RCI") from exc
        except NotConvergedError as exc:  # no certifiable D_N for these gains
            raise InfeasibleDesignError(f"no certified robust control invariant set: {exc}",
                                        condition="RCI") from exc
    sets = [rci.set]
    for S in reversed(tubes[:-1]):  # D_i = Pre_{St_i}(D_{i+1}), i = N-1..1
        sets.append(one_step_set(law_domain(sets[-1], B, system.U), tightened(S), A,
                                 innovation_terms(system, L, S)))
    sets.reverse()
    if sets[0].is_empty:
        raise InfeasibleDesignError("the stage-1 set D_1 is empty", condition="S1", stage=1)
    return ScheduledSets(tubes=tuple(tubes), sets=tuple(sets), stationary=St, region=Xs,
                         rci=rci)


def design_from_sets(system: LPVSystem, Q: np.ndarray, R: np.ndarray,
                     initial_error: Polytope, L: np.ndarray, built: ScheduledSets,
                     horizon: int, safe_input: Any = None,
                     info: dict[str, Any] | None = None) -> ScheduledDesign:
    """The explicit stage laws and the certificate on top of ``built`` (docs/theory.md):
    raises InfeasibleDesignError (``"K-cover"`` or the failing certificate condition)."""
    t0 = time.perf_counter()
    from tubempc.synthesis import dlqr

    B = np.asarray(system.B[0], dtype=float)
    P = dlqr(system.A_nominal, B, Q, R)[1]
    sets = built.sets
    stages = []
    for i, (D, S) in enumerate(zip(sets, built.tubes, strict=True), start=1):
        target = sets[min(i, len(sets) - 1)]
        dom = law_domain(target, B, system.U)
        law = _stage_law(target, dom, B, system.U, P, R)
        gap = law_cover_gap(law, dom)
        if gap > SCHEDULED_COVER_TOL:
            raise InfeasibleDesignError(f"the stage-{i} law covers only {1 - gap:.6f} of "
                                        "its domain", condition="K-cover", margin=-gap,
                                        stage=i)
        stages.append(ScheduledStage(index=i, domain=D, law_domain=dom, law=law,
                                     estimation_tube=S, L=L))
    certificate = require_all_hold(
        certify_scheduled(system, list(L), initial_error, stages), "scheduled")
    safe = np.zeros(system.nu) if safe_input is None else np.asarray(safe_input, float)
    if safe.shape != (system.nu,) or not system.U.contains(safe):
        raise DimensionError(f"safe_input must be a point of U of shape ({system.nu},)")
    out_info = dict(info or {})
    out_info.update({"seconds": out_info.get("seconds", 0.0) + time.perf_counter() - t0,
                     "rci_iterations": built.rci.iterations, "rci_gap": built.rci.gap,
                     "regions": [s.law.n_regions for s in stages],
                     "transient": len(stages) - int(horizon) - 1})
    return ScheduledDesign(kind=KIND_SCHEDULED, system=system, Q=Q, R=R,
                           horizon=int(horizon), initial_error=initial_error,
                           observer_gains=L, estimation_tube=built.stationary,
                           state_region=built.region, stages=tuple(stages), cost_P=P,
                           certificate=certificate, safe_input=safe, info=out_info)


class ScheduledTubeMPC:
    """Scheduled output-feedback tube MPC on the measured lambda (docs/theory.md)."""

    @staticmethod
    def design(system: LPVSystem, Q: Any, R: Any, initial_error: Polytope, *,
               observer_gains: Any = None, state_bounds: Polytope | None = None,
               terminal_region: Polytope | None = None, horizon: int = 0,
               transient: int | None = None, safe_input: Any = None, starts: Any = None,
               progress: Callable[[str], None] | None = None,
               diagnose: bool = True) -> ScheduledDesign:
        """Design St, the robust controllable sets, one explicit law per stage and the
        certificate, all off-line.

        Parameters
        ----------
        system:
            The LPV design model; B must be the same at every vertex.
        Q, R:
            Weights of the one-step cost; its terminal weight is the Riccati matrix of the
            nominal model (Abar, B, Q, R).
        initial_error:
            X0_err (x_0 - xhat_0 lies in it); must lie in St_1.
        observer_gains:
            L_j per vertex, (J, n, p), or one (n, p) gain; None (default): chosen by the
            synthesis of :mod:`tubempc.scheduled.search` (LMI, Kalman and scaled candidates
            scored by the stage-1 set D_1; docs/theory.md, "Scheduled tubes").
        state_bounds:
            A polytope intersected with X to make it compact (the sets are computed inside
            it; X may be unbounded, as the CSTR's). Required when X is unbounded.
        terminal_region:
            Optional region the terminal set D_N must lie in (default: none, D_N is the
            maximal robust control invariant set inside X ⊖ St).
        horizon:
            n >= 0: the number of robust controllable sets above D_N with the stationary St.
            With no terminal region D_N is already the largest such set, so n adds nothing.
        transient:
            M >= 0: stages 1..M use the transient estimation tubes St_1 = X0_err (inflated)
            ⊆ St_2 ⊆ ... (the error has not grown to St yet), so their sets D_i are larger;
            N = M + n + 1 stages in all. None (default): chosen by the synthesis (the
            smallest M beyond which D_1 grows by less than 1 %).
        safe_input:
            The input returned on a non-ok step (default 0).
        starts:
            (n,) or (k, n) estimates xhat_0 the synthesis aims to make feasible starts (first
            objective; ``info["start_feasible"]`` records whether it did).
        progress:
            Called with one line of text per candidate of the synthesis.
        diagnose:
            On a failed synthesis, find the largest noise scale that certifies (bisection).

        Raises
        ------
        InfeasibleDesignError
            When a set is empty (condition named) or a certificate margin is below
            CERTIFICATE_MARGIN; from the synthesis, with ``feasible_scale`` (the largest
            factor on W and V for which it certifies, None if none).
        """
        t0 = time.perf_counter()
        Q, R = _weights(Q, R, system)
        if not isinstance(initial_error, Polytope) or initial_error.dim != system.nx \
                or initial_error.is_empty:
            raise DimensionError(f"initial_error must be a non-empty Polytope in R^{system.nx}")
        if not isinstance(horizon, (int, np.integer)) or horizon < 0:
            raise DimensionError(f"horizon must be an integer >= 0; got {horizon!r}")
        _common(system.B, "B")
        if transient is not None and (not isinstance(transient, (int, np.integer))
                                      or isinstance(transient, bool) or transient < 0):
            raise DimensionError(f"transient must be an integer >= 0 or None; got "
                                 f"{transient!r}")
        if progress is not None and not callable(progress):
            raise DimensionError(f"progress must be callable or None; got "
                                 f"{type(progress).__name__}")
        X = compact_state_region(system, state_bounds)
        if observer_gains is None or transient is None or starts is not None:
            from tubempc.scheduled.search import search_scheduled

            return search_scheduled(
                system, Q, R, initial_error, X,
                observer_gains=None if observer_gains is None else
                _observer_gains(system, observer_gains),
                terminal_region=terminal_region, horizon=int(horizon), transient=transient,
                safe_input=safe_input, starts=starts, progress=progress, diagnose=diagnose)
        L = _observer_gains(system, observer_gains)
        built = scheduled_sets(system, L, initial_error, X, terminal_region, int(horizon),
                               int(transient))
        return design_from_sets(system, Q, R, initial_error, L, built, int(horizon),
                                safe_input, info={"seconds": time.perf_counter() - t0,
                                                  "observer": "given"})
