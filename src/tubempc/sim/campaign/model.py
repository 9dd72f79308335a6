"""The arrays of a :class:`~tubempc.control.Design` that the vectorised loop needs, read once.

The campaign simulates many closed-loop runs at once (numpy over runs), so it works on the
design's vertex stacks, gains and normalised H-representations directly instead of on one
:class:`~tubempc.control.online.TubeMPCController` per run. :func:`evaluate_law` evaluates a
stage law for a whole batch of estimates: explicit laws through the vectorised point location
of their :class:`~tubempc.mpqp.PWASolution` (all runs share the stage at a given k), on-line
QP laws (the Mayne et al. 2006 baseline) one run at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.sim._sets import HRep, hrep, vertices_of

__all__ = ["BatchModel", "StageArrays", "batch_model", "evaluate_law", "is_explicit"]


def _ro(a: Any) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class _StageClock:
    """The sizes and the stage clock every batch model shares (a mixin of the frozen model
    dataclasses; it adds no fields): ``A (J, n, n)``, ``C (J, p, n)`` and ``stages``. The input
    size is each model's own (per-vertex ``B`` or a common one)."""

    A: np.ndarray
    C: np.ndarray
    stages: tuple[Any, ...]

    @property
    def nx(self) -> int:
        return int(self.A.shape[1])

    @property
    def ny(self) -> int:
        return int(self.C.shape[1])

    @property
    def J(self) -> int:
        return int(self.A.shape[0])

    @property
    def N(self) -> int:
        return len(self.stages)

    def stage(self, k: int) -> int:
        """The 1-based stage i_k = min(k + 1, N) of step k (docs/theory.md: the stage index is
        time)."""
        return min(k + 1, self.N)


def _require(design: Any, attrs: tuple[str, ...], what: str) -> None:
    for attr in attrs:
        if not hasattr(design, attr):
            raise DimensionError(f"design must be a {what}; {type(design).__name__} "
                                 f"has no .{attr}")


def _shared_arrays(design: Any, n: int, m: int, p: int) -> dict[str, Any]:
    """The fields every batch model reads the same way: the normalised X, U, W, V, the vertices
    of W and V, the safe input, Q, R, the initial error set and the design itself (its stages
    checked non-empty)."""
    sysm = design.system
    if not design.stages:
        raise DimensionError("design.stages is empty: a design has at least one stage")
    safe = _ro(np.asarray(design.safe_input, dtype=float).reshape(-1))
    if safe.shape != (m,):
        raise DimensionError(f"design.safe_input must have shape ({m},); got {safe.shape}")
    return dict(X=hrep(sysm.X, "system.X", n), U=hrep(sysm.U, "system.U", m),
                W=hrep(sysm.W, "system.W", n), V=hrep(sysm.V, "system.V", p),
                W_vertices=vertices_of(sysm.W, "system.W", n),
                V_vertices=vertices_of(sysm.V, "system.V", p), safe=safe, Q=_ro(design.Q),
                R=_ro(np.atleast_2d(design.R)), initial_error=design.initial_error,
                design=design)


@dataclass(frozen=True)
class StageArrays:
    """Stage i of the design: gains, normalised tubes and its law (docs/theory.md, "Stages")."""

    L: np.ndarray
    K: np.ndarray
    St: HRep
    Sb: HRep
    law: Any


@dataclass(frozen=True)
class BatchModel(_StageClock):
    """Everything the vectorised closed loop reads from a design (all arrays read-only).

    ``A (J, n, n)``, ``B (J, n, m)``, ``C (J, p, n)`` are the LPV vertices; ``Abar``, ``Bbar``
    the nominal model; ``X``, ``U``, ``W``, ``V`` normalised H-representations with the vertex
    lists of W and V; ``stages`` one :class:`StageArrays` per stage; ``safe`` the input applied
    on a non-ok step; ``Q``, ``R`` the cost weights.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Abar: np.ndarray
    Bbar: np.ndarray
    X: HRep
    U: HRep
    W: HRep
    V: HRep
    W_vertices: np.ndarray
    V_vertices: np.ndarray
    stages: tuple[StageArrays, ...]
    safe: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    initial_error: Any
    design: Any

    @property
    def nu(self) -> int:
        return int(self.B.shape[2])


def batch_model(design: Any) -> Any:
    """Read the arrays of ``design`` (a :class:`~tubempc.control.Design`).

    A scheduled design (kind ``"scheduled-tube"``) gets its own model,
    :class:`~tubempc.sim.campaign.scheduled.ScheduledBatchModel` (per-vertex gains, no K), a
    tracking design (``"tracking-tube"``)
    :class:`~tubempc.sim.campaign.tracking.TrackingBatchModel` (laws in (xhat, r)).

    Raises
    ------
    DimensionError
        If ``design`` lacks a system, stages or laws, or their shapes do not fit.
    """
    family = _FAMILY_MODELS.get(str(getattr(design, "kind", "")))
    if family is not None:
        return family(design)
    _require(design, ("system", "stages", "safe_input", "Q", "R", "initial_error"),
             "tubempc Design")
    sysm = design.system
    A, B, C = (_ro(getattr(sysm, m)) for m in ("A", "B", "C"))
    if A.ndim != 3 or B.ndim != 3 or C.ndim != 3:
        raise DimensionError(f"design.system vertex stacks must be 3-D; got A {A.shape}, "
                             f"B {B.shape}, C {C.shape}")
    n, m, p = A.shape[1], B.shape[2], C.shape[1]
    shared = _shared_arrays(design, n, m, p)
    stages = []
    for i, st in enumerate(design.stages):
        L = _ro(st.L).reshape(n, p) if np.size(st.L) == n * p else None
        K = _ro(st.K).reshape(m, n) if np.size(st.K) == m * n else None
        if L is None or K is None:
            raise DimensionError(f"design.stages[{i}]: L must be ({n}, {p}) and K ({m}, {n}); "
                                 f"got {np.shape(st.L)}, {np.shape(st.K)}")
        if not hasattr(st.law, "evaluate"):
            raise DimensionError(f"design.stages[{i}].law has no evaluate()")
        stages.append(StageArrays(L=_ro(L), K=_ro(K),
                                  St=hrep(st.estimation_tube, f"stages[{i}].estimation_tube", n),
                                  Sb=hrep(st.control_tube, f"stages[{i}].control_tube", n),
                                  law=st.law))
    return BatchModel(A=A, B=B, C=C, Abar=_ro(sysm.A_nominal), Bbar=_ro(sysm.B_nominal),
                      stages=tuple(stages), **shared)


def _scheduled_model(design: Any) -> Any:
    from tubempc.sim.campaign.scheduled import scheduled_batch_model

    return scheduled_batch_model(design)


def _tracking_model(design: Any) -> Any:
    from tubempc.sim.campaign.tracking import tracking_batch_model

    return tracking_batch_model(design)


#: design kind -> the batch model of that family (default: the tube family's BatchModel).
_FAMILY_MODELS = {"scheduled-tube": _scheduled_model, "tracking-tube": _tracking_model}


def is_explicit(law: Any) -> bool:
    """Whether ``law`` has a vectorised evaluator (an explicit PWA law)."""
    return callable(getattr(getattr(law, "solution", None), "evaluate_many", None))


def evaluate_law(law: Any, xhat: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """The stage law at every row of ``xhat (R, n)``: ``(Z (R, width) NaN where infeasible,
    feasible (R,))``. Explicit laws are evaluated in one vectorised point location; any other
    law (the baseline's on-line QP) run by run, which is why its throughput is reported apart.
    """
    if is_explicit(law):
        Z, feas = law.solution.evaluate_many(xhat)
        return Z[:, :width], feas
    R = xhat.shape[0]
    Z = np.full((R, width), np.nan)
    feas = np.zeros(R, dtype=bool)
    for r in range(R):
        out = law.evaluate(xhat[r])
        if out is not None:
            Z[r] = np.asarray(out, dtype=float)[:width]
            feas[r] = True
    return Z, feas
