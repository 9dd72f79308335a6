"""Uncertainty scenarios: how the scheduling weights lam, the disturbance w and the noise v
are chosen at each step of a closed-loop run.

A scenario is any object with ``sample(k, info, rng) -> (lam, w, v)``; ``info`` is a
:class:`StepInfo` with what an adversary may look at (the plant state, the estimate, the
controller's last record, the stage sets, the plant's vertex matrices). Every scenario here is
deterministic given the generator ``rng``: the same seed gives the same run.

Admissible sequences (docs/theory.md, Theorem 1): lam in the unit simplex, w in W, v in V.
:class:`Constant` and :class:`RandomUniform` sample the interior, :class:`VertexSwitching` the
vertices and :class:`Adversarial` the vertex combination that pushes the tubes outward most.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from tubempc._validation import as_matrix, as_vector
from tubempc._validation import readonly as _frozen
from tubempc.errors import DimensionError, NotConvergedError
from tubempc.sim._sets import HRep, hrep, vertices_of
from tubempc.sim.plants import check_weights
from tubempc.tolerances import SIM_DEGENERATE_WIDTH

__all__ = ["Scenario", "StepInfo", "Constant", "RandomUniform", "VertexSwitching",
           "Adversarial", "AdversarialChoice", "rotating_direction", "SCENARIO_NAMES",
           "scenario_for"]

Sample = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class StepInfo:
    """What a scenario may look at when it chooses (lam_k, w_k, v_k).

    Attributes
    ----------
    k:
        The time step.
    x, xhat:
        The plant state x_k and the estimate xhat_k the controller is about to use.
    last:
        The controller's record of step k - 1 (``None`` at k = 0).
    previous:
        The scenario's own (lam, w, v) of step k - 1 (``None`` at k = 0).
    plant:
        The plant (for ``vertex_matrices``, ``nominal_matrices``, ``n_vertices``).
    tubes:
        The controller's stage sets (``.stages[i-1].estimation_tube`` ...) or ``None``.
    preview:
        ``preview()`` returns what the controller will do at step k (a record with ``xbar0``,
        ``ubar0``, ``u``, ``status``) without changing it, or ``None`` if unavailable. By the
        controller protocol these depend on xhat_k only, not on (y_k, lam_k).
    """

    k: int
    x: np.ndarray
    xhat: np.ndarray
    last: Any
    previous: Sample | None
    plant: Any
    tubes: Any
    preview: Callable[[], Any] | None


class Scenario(Protocol):
    """What :func:`tubempc.sim.simulate` needs of a scenario."""

    def sample(self, k: int, info: StepInfo, rng: np.random.Generator) -> Sample: ...


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise DimensionError(f"{name} must be a positive integer; got {value!r}")
    return int(value)


class _UncertaintySets:
    """The sets lam, w, v live in: the simplex of ``n_vertices`` weights, W and V."""

    def __init__(self, n_vertices: Any, W: Any = None, V: Any = None) -> None:
        if not isinstance(n_vertices, (int, np.integer)) and hasattr(n_vertices, "n_vertices"):
            # a plant or LPVSystem: its own sets unless W, V are given
            source = n_vertices
            n_vertices = source.n_vertices
            W = getattr(source, "W", None) if W is None else W
            V = getattr(source, "V", None) if V is None else V
            for nm, val in (("n_vertices", n_vertices), ("W", W), ("V", V)):
                if val is None:
                    raise DimensionError(f"plant has no .{nm}; pass n_vertices, W and V "
                                         "explicitly")
        elif W is None or V is None:
            raise DimensionError("pass W and V with n_vertices (or a plant/LPVSystem)")
        self.n_vertices = _count(n_vertices, "n_vertices")
        self.W_vertices = vertices_of(W, "W")
        self.V_vertices = vertices_of(V, "V")
        self.W = hrep(W, "W", self.W_vertices.shape[1])
        self.V = hrep(V, "V", self.V_vertices.shape[1])

    @property
    def nx(self) -> int:
        return int(self.W_vertices.shape[1])

    @property
    def ny(self) -> int:
        return int(self.V_vertices.shape[1])

    @classmethod
    def from_plant(cls, plant: Any, **options: Any) -> Any:
        """Build the scenario from a plant's (or LPVSystem's) ``n_vertices``, ``W`` and ``V``
        (the same as passing the plant in place of ``n_vertices``)."""
        return cls(plant, **options)

    for_system = from_plant


class Constant:
    """The same (lam, w, v) at every step (e.g. the nominal model, or one fixed vertex).

    Parameters
    ----------
    lam:
        Weights on the unit simplex, ``(J,)``; or a plant/LPVSystem, for its nominal weights
        (the centre if it names none) with w = 0 and v = 0 unless given.
    w, v:
        Disturbance ``(nx,)`` and noise ``(ny,)``.
    """

    def __init__(self, lam: Any, w: Any = None, v: Any = None) -> None:
        if hasattr(lam, "n_vertices"):  # a plant or LPVSystem: its nominal model, no w, v
            source = lam
            J = int(source.n_vertices)
            lam = getattr(source, "nominal_weights", None)
            lam = np.full(J, 1.0 / J) if lam is None else lam
            w = np.zeros(int(source.nx)) if w is None else w
            v = np.zeros(int(source.ny)) if v is None else v
        if w is None or v is None:
            raise DimensionError("Constant needs lam, w and v (or a plant/LPVSystem)")
        self.lam = _frozen(check_weights(lam, "lam", None))
        self.w = _frozen(as_vector(w, "w"))
        self.v = _frozen(as_vector(v, "v"))

    @classmethod
    def for_system(cls, system: Any) -> Constant:
        """The nominal weights (the centre if the system names none) with w = 0, v = 0."""
        return cls(system)

    from_plant = for_system

    def sample(self, k: int, info: StepInfo | None, rng: np.random.Generator) -> Sample:
        return self.lam.copy(), self.w.copy(), self.v.copy()


class RandomUniform(_UncertaintySets):
    """lam uniform on the simplex (Dirichlet(1, ..., 1)), w and v uniform in W and V.

    W and V are sampled by rejection from their bounding boxes (exactly uniform). A set that
    is lower-dimensional (a box side thinner than ``SIM_DEGENERATE_WIDTH`` relative), or every
    set when ``method="vertices"``, is sampled as a Dirichlet(1) combination of its vertices:
    inside the set, but not uniform.

    Parameters
    ----------
    n_vertices, W, V:
        The number of LPV vertices and the uncertainty sets (with ``.A``, ``.b``, ``.vertices``);
        or a plant/LPVSystem in place of ``n_vertices``, for its own ``n_vertices``, W and V.
    method:
        ``"auto"`` (rejection where possible) or ``"vertices"``.
    max_tries:
        Rejection attempts before :class:`~tubempc.errors.NotConvergedError`.
    """

    def __init__(self, n_vertices: Any, W: Any = None, V: Any = None, *, method: str = "auto",
                 max_tries: int = 100_000) -> None:
        super().__init__(n_vertices, W, V)
        if method not in ("auto", "vertices"):
            raise DimensionError(f"method must be 'auto' or 'vertices'; got {method!r}")
        self.method = method
        self.max_tries = _count(max_tries, "max_tries")

    def _uniform(self, verts: np.ndarray, H: HRep, name: str,
                 rng: np.random.Generator) -> np.ndarray:
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        width = hi - lo
        degenerate = bool(np.any(width <= SIM_DEGENERATE_WIDTH * max(1.0, float(width.max()))))
        if self.method == "vertices" or degenerate:
            return rng.dirichlet(np.ones(verts.shape[0])) @ verts
        for _ in range(self.max_tries):
            z = rng.uniform(lo, hi)
            if H.margin(z) <= 0.0:
                return z
        raise NotConvergedError(f"rejection sampling of {name} accepted no point in "
                                f"{self.max_tries} tries (box {lo.tolist()}..{hi.tolist()})",
                                iterations=self.max_tries)

    def sample(self, k: int, info: StepInfo | None, rng: np.random.Generator) -> Sample:
        lam = rng.dirichlet(np.ones(self.n_vertices))
        w = self._uniform(self.W_vertices, self.W, "W", rng)
        v = self._uniform(self.V_vertices, self.V, "V", rng)
        return lam, w, v


class VertexSwitching(_UncertaintySets):
    """lam, w and v at independent random vertices (of the simplex, W and V), held for
    ``period`` steps and then drawn again (``period=1``: a new vertex every step).

    Vertex sequences are the extreme admissible sequences: by convexity the tube conditions are
    certified on them (docs/theory.md, "Stages").
    """

    def __init__(self, n_vertices: Any, W: Any = None, V: Any = None, *, period: int = 1) -> None:
        super().__init__(n_vertices, W, V)
        self.period = _count(period, "period")

    def sample(self, k: int, info: StepInfo | None, rng: np.random.Generator) -> Sample:
        previous = None if info is None else info.previous
        if previous is not None and k % self.period != 0:
            return tuple(np.array(a, dtype=float) for a in previous)  # type: ignore[return-value]
        lam = np.zeros(self.n_vertices)
        lam[rng.integers(self.n_vertices)] = 1.0
        w = self.W_vertices[rng.integers(self.W_vertices.shape[0])].copy()
        v = self.V_vertices[rng.integers(self.V_vertices.shape[0])].copy()
        return lam, w, v


def rotating_direction(k: int, n: int, period: int) -> np.ndarray:
    """Unit direction turning by 2 pi / ``period`` per step in the coordinate plane
    (q, q + 1 mod n), q advancing by one each full turn; in 1-D it flips sign every half turn."""
    theta = 2.0 * np.pi * k / period
    d = np.zeros(n)
    if n == 1:
        d[0] = 1.0 if np.cos(theta) >= 0.0 else -1.0
        return d
    q = (k // period) % n
    d[q] += np.cos(theta)
    d[(q + 1) % n] += np.sin(theta)
    return d / np.linalg.norm(d)


@dataclass(frozen=True)
class AdversarialChoice:
    """The adversary's pick at one step and its value (``criterion`` says which rule)."""

    lam: np.ndarray
    w: np.ndarray
    v: np.ndarray
    value: float
    criterion: str


class Adversarial(_UncertaintySets):
    """Worst-case vertex combination, chosen each step to push the tubes outward.

    Rule (with the controller's stage sets exposed and the plant's vertex matrices known):
    at step k with stage i = min(k + 1, N) and next stage i' = min(k + 2, N), over every
    combination of a simplex vertex j (lam = e_j), a vertex of W and a vertex of V, predict

    - the next estimation error xt+ = (A_j - L_i C_j) xt_k + w - L_i v (exact: it does not
      depend on u), and
    - the next control error e+ = xhat+ - (Abar xbar_0 + Bbar ubar_0), with
      xhat+ = A_j xhat_k + B_j u_k + L_i (C_j xt_k + v) (docs/theory.md's e+; it needs the step's
      xbar_0, ubar_0, u_k, taken from ``info.preview()``; without a preview, xt+ only),

    and pick the combination with the largest normalised margin max_r (a_r'z - b_r) of xt+ in
    St_{i'} or e+ in Sb_{i'} (how close either error gets to leaving its next tube). Both are
    affine in (lam, w, v), so the margin is convex and its maximum over the whole admissible set
    simplex x W x V is attained at such a vertex combination: the pick is the exact one-step
    worst case. Ties go to the first combination in (j, W vertex, V vertex) order.

    Without stage sets (or without vertex matrices), the pick maximises the support
    d_k' x+ of the next plant state x+ = A_j x + B_j u + w (u from the preview, else the last
    input, else 0) in the :func:`rotating_direction` d_k, and v maximises the rotating
    direction of the output space; lam cycles through the vertices if the matrices are unknown.

    Parameters
    ----------
    n_vertices, W, V:
        As for :class:`RandomUniform` (a plant/LPVSystem may stand for all three).
    period:
        Steps per full turn of the rotating direction.
    """

    def __init__(self, n_vertices: Any, W: Any = None, V: Any = None, *, period: int = 8) -> None:
        super().__init__(n_vertices, W, V)
        self.period = _count(period, "period")
        self._hreps: dict[tuple[int, int, str], HRep] = {}

    def sample(self, k: int, info: StepInfo, rng: np.random.Generator) -> Sample:
        c = self.worst_case(k, info)
        return c.lam.copy(), c.w.copy(), c.v.copy()

    # -- helpers --------------------------------------------------------------------------
    def _tube(self, tubes: Any, stage: int, attr: str) -> HRep:
        key = (id(tubes), stage, attr)
        if key not in self._hreps:
            self._hreps[key] = hrep(getattr(tubes.stages[stage - 1], attr),
                                    f"tubes.stages[{stage - 1}].{attr}", self.nx)
        return self._hreps[key]

    def _vertex(self, j: int) -> np.ndarray:
        lam = np.zeros(self.n_vertices)
        lam[j] = 1.0
        return lam

    @staticmethod
    def _ok_preview(info: StepInfo) -> Any:
        if info.preview is None:
            return None
        rec = info.preview()
        if rec is None or getattr(rec, "status", "ok") != "ok":
            return None
        if not (np.all(np.isfinite(rec.xbar0)) and np.all(np.isfinite(rec.ubar0))):
            return None
        return rec

    def _matrices(self, info: StepInfo) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        vm = getattr(info.plant, "vertex_matrices", None)
        if vm is None:
            return None
        A, B, C = (np.asarray(m, dtype=float) for m in vm)
        if A.shape[0] != self.n_vertices or A.shape[1] != self.nx or C.shape[1] != self.ny:
            raise DimensionError(f"plant.vertex_matrices have A {A.shape}, C {C.shape}; the "
                                 f"scenario has n_vertices {self.n_vertices}, W in R^{self.nx}, "
                                 f"V in R^{self.ny}")
        return A, B, C

    # -- the rule -------------------------------------------------------------------------
    def worst_case(self, k: int, info: StepInfo) -> AdversarialChoice:
        """The pick of step ``k`` (see the class docstring) with its value."""
        mats = self._matrices(info)
        tubes = info.tubes
        if tubes is None or mats is None or not getattr(tubes, "stages", None):
            return self._rotating(k, info, mats)
        A, B, C = mats
        x = as_vector(info.x, "info.x", self.nx)
        xhat = as_vector(info.xhat, "info.xhat", self.nx)
        N = len(tubes.stages)
        i, i_next = min(k + 1, N), min(k + 2, N)
        L = as_matrix(tubes.stages[i - 1].L, f"tubes.stages[{i - 1}].L", (self.nx, self.ny))
        xt = x - xhat
        LV = self.V_vertices @ L.T                                     # (nV, n)
        Cxt = np.einsum("jpb,b->jp", C, xt)                             # (J, p)
        est = np.einsum("jab,b->ja", A, xt) - Cxt @ L.T                 # (A_j - L C_j) xt
        Z = est[:, None, None, :] + self.W_vertices[None, :, None, :] - LV[None, None, :, :]
        value = self._tube(tubes, i_next, "estimation_tube").margins(Z)  # (J, nW, nV)
        criterion = "estimation"
        rec = self._ok_preview(info)
        if rec is not None:
            Abar, Bbar = self._nominal(info, A, B)
            u = as_vector(rec.u, "preview().u", B.shape[2])
            xbar_next = Abar @ np.asarray(rec.xbar0, float) + Bbar @ np.asarray(rec.ubar0, float)
            xhat_next = (np.einsum("jab,b->ja", A, xhat) + np.einsum("jab,b->ja", B, u)
                         + Cxt @ L.T)                                    # (J, n), v added below
            E = xhat_next[:, None, None, :] + LV[None, None, :, :] - xbar_next
            ctrl = self._tube(tubes, i_next, "control_tube").margins(E)  # (J, 1, nV)
            value = np.maximum(value, ctrl)
            criterion = "tubes"
        j, a, b = np.unravel_index(int(np.argmax(value)), value.shape)
        return AdversarialChoice(self._vertex(int(j)), self.W_vertices[a].copy(),
                                 self.V_vertices[b].copy(), float(value[j, a, b]), criterion)

    def _nominal(self, info: StepInfo, A: np.ndarray,
                 B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nom = getattr(info.plant, "nominal_matrices", None)
        if nom is not None:
            return np.asarray(nom[0], dtype=float), np.asarray(nom[1], dtype=float)
        return A.mean(axis=0), B.mean(axis=0)  # docs/theory.md's default nominal: the centre

    def _rotating(self, k: int, info: StepInfo, mats: Any) -> AdversarialChoice:
        d = rotating_direction(k, self.nx, self.period)
        dy = rotating_direction(k, self.ny, self.period)
        b = int(np.argmax(self.V_vertices @ dy))
        wsup = self.W_vertices @ d
        if mats is None:
            j, a = k % self.n_vertices, int(np.argmax(wsup))
            value = float(wsup[a])
        else:
            A, B, _ = mats
            rec = self._ok_preview(info)
            if rec is not None:
                u = np.asarray(rec.u, dtype=float)
            elif info.last is not None:
                u = np.asarray(info.last.u, dtype=float)
            else:
                u = np.zeros(B.shape[2])
            x = as_vector(info.x, "info.x", self.nx)
            drift = (np.einsum("jab,b->ja", A, x) + np.einsum("jab,b->ja", B, u)) @ d  # (J,)
            total = drift[:, None] + wsup[None, :]
            j, a = np.unravel_index(int(np.argmax(total)), total.shape)
            value = float(total[j, a])
        return AdversarialChoice(self._vertex(int(j)), self.W_vertices[int(a)].copy(),
                                 self.V_vertices[b].copy(), value, "rotating")


#: The scenarios the command line offers (``--scenario``), each for any design family.
SCENARIO_NAMES = ("constant", "random", "vertex", "adversarial")


def _scheduled_adversary(design: Any, controller: Any) -> Any:
    from tubempc.scheduled.adversary import ScheduledAdversary

    return ScheduledAdversary(design, controller)


#: design kind -> the adversary of that family (default :class:`Adversarial`, which predicts
#: the nominal trajectory of the tube family; the scheduled family has none, and its adversary
#: probes the controller itself).
_ADVERSARIES: dict[str, Callable[[Any, Any], Any]] = {"scheduled-tube": _scheduled_adversary}


def scenario_for(name: str, design: Any, controller: Any) -> Any:
    """The scenario ``name`` (one of :data:`SCENARIO_NAMES`) for a closed loop of ``design``
    run by ``controller``: the nominal weights (``constant``), uniform (``random``), vertex
    switching (``vertex``) or the design family's one-step adversary (``adversarial``).

    Raises
    ------
    DimensionError
        On an unknown name.
    """
    system = design.system
    if name == "constant":
        return Constant.for_system(system)
    if name == "random":
        return RandomUniform(system)
    if name == "vertex":
        return VertexSwitching(system)
    if name == "adversarial":
        make = _ADVERSARIES.get(str(getattr(design, "kind", "")))
        return Adversarial(system) if make is None else make(design, controller)
    raise DimensionError(f"scenario must be one of {', '.join(SCENARIO_NAMES)}; got {name!r}")
