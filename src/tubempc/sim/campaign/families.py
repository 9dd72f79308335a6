"""Scenario families for campaigns: batch samplers of (lam, w, v) and initial conditions.

Each family is a :class:`~tubempc.sim.campaign.vectorized.BatchSampler` for many runs at once:

- ``uniform``: lam ~ Dirichlet(1, ..., 1), w, v uniform in W, V (as
  :class:`tubempc.sim.RandomUniform`);
- ``vertex``: lam, w, v at random vertices, redrawn every step (quickly varying; as
  :class:`tubempc.sim.VertexSwitching` with period 1); ``vertex-hold``: held for 10 steps;
- ``slow``: lam drifts, lam+ = lam + rate (d - lam) with d ~ Dirichlet(1) (|lam+ - lam| <= rate),
  w, v uniform; ``fast``: lam alternates between the simplex vertices every step (random
  phase), w and v at random vertices;
- ``adversarial``: the worst vertex combination of docs/theory.md's one-step adversary, vectorised
  (:class:`BatchAdversarial`; it agrees with :class:`tubempc.sim.Adversarial`).

Initial conditions (:func:`sample_initial`): xhat0 uniform over the domain of attraction (the
stage-1 feasible set, by rejection from the law's parameter box) and x0 - xhat0 uniform in the
initial error set X0_err (or at its vertices, the extreme starts), as Theorem 1 assumes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from tubempc.errors import DimensionError, NotConvergedError
from tubempc.sim._sets import HRep, hrep, vertices_of
from tubempc.sim.campaign.model import BatchModel, evaluate_law
from tubempc.sim.campaign.scheduled import KIND as KIND_SCHEDULED
from tubempc.sim.campaign.scheduled import scheduled_adversary_choice
from tubempc.sim.campaign.vectorized import BatchStep
from tubempc.tolerances import SIM_DEGENERATE_WIDTH

__all__ = ["FAMILIES", "make_sampler", "sample_initial", "uniform_in", "BatchUniform",
           "BatchVertex", "BatchSlow", "BatchFast", "BatchAdversarial", "Replay"]

#: Rejection rounds before sampling gives up (each round draws as many points as are missing,
#: at least 64): a set whose acceptance rate is below ~1e-3 of its box is not sampled this way.
_MAX_ROUNDS = 1000


def sample_by_rejection(lo: np.ndarray, hi: np.ndarray, k: int, rng: np.random.Generator,
                        keep: Callable[[np.ndarray], np.ndarray],
                        failure: Callable[[int, int], str]) -> np.ndarray:
    """k points uniform in the box [lo, hi] among those that ``keep`` accepts.

    Each round draws as many candidates as are missing, twice over and at least 64, and keeps
    the first accepted ones, for at most ``_MAX_ROUNDS`` rounds.

    Parameters
    ----------
    lo, hi:
        The box's corners ``(d,)``.
    k:
        How many points.
    rng:
        The generator.
    keep:
        ``keep(Z (c, d))``: the accepted rows of the candidates, in their order.
    failure:
        ``failure(accepted, rounds)``: the message when too few were accepted.

    Returns
    -------
    numpy.ndarray
        ``(k, d)``.

    Raises
    ------
    NotConvergedError
        Fewer than k accepted in ``_MAX_ROUNDS`` rounds.
    """
    out = np.empty((k, lo.size))
    got = 0
    for _ in range(_MAX_ROUNDS):
        if got >= k:
            return out
        Z = rng.uniform(lo, hi, size=(max(64, 2 * (k - got)), lo.size))
        Z = keep(Z)[:k - got]
        out[got:got + Z.shape[0]] = Z
        got += Z.shape[0]
    if got >= k:
        return out
    raise NotConvergedError(failure(got, _MAX_ROUNDS), iterations=_MAX_ROUNDS)


def uniform_in(H: HRep, vertices: np.ndarray, k: int, rng: np.random.Generator,
               name: str) -> np.ndarray:
    """k points uniform in the compact set {z : H z <= h} with the given vertices (rejection
    from their bounding box); a lower-dimensional set (a box side thinner than
    ``SIM_DEGENERATE_WIDTH`` relative) is sampled by Dirichlet combinations of its vertices."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    width = hi - lo
    if np.any(width <= SIM_DEGENERATE_WIDTH * max(1.0, float(width.max()))):
        return rng.dirichlet(np.ones(vertices.shape[0]), size=k) @ vertices
    return sample_by_rejection(
        lo, hi, k, rng, lambda Z: Z[H.margins(Z) <= 0.0],
        lambda got, rounds: f"rejection sampling of {name} accepted {got} of {k} points in "
                            f"{rounds} rounds")


def _vertex_rows(V: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    return V[rng.integers(V.shape[0], size=k)]


def with_initial_error(model: Any, xhat0: np.ndarray, rng: np.random.Generator,
                       error: str) -> tuple[np.ndarray, np.ndarray]:
    """``(x0, xhat0)``: the estimates ``xhat0 (runs, n)`` and x0 = xhat0 + e, e in the model's
    initial error set X0_err.

    Parameters
    ----------
    model:
        A batch model (``nx``, ``initial_error``).
    xhat0:
        The initial estimates ``(runs, n)``.
    rng:
        The generator.
    error:
        ``"uniform"``: e uniform in X0_err; else (``"vertices"``) at its vertices.

    Returns
    -------
    tuple of numpy.ndarray
        ``(x0, xhat0)``, each ``(runs, n)``.
    """
    n, runs = model.nx, xhat0.shape[0]
    E0 = model.initial_error
    Hs, Vs = hrep(E0, "initial_error", n), vertices_of(E0, "initial_error", n)
    err = uniform_in(Hs, Vs, runs, rng, "initial_error") if error == "uniform" \
        else _vertex_rows(Vs, runs, rng)
    return xhat0 + err, xhat0


def _one_hot(j: np.ndarray, J: int) -> np.ndarray:
    lam = np.zeros((j.size, J))
    lam[np.arange(j.size), j] = 1.0
    return lam


class BatchUniform:
    """lam ~ Dirichlet(1), w, v uniform in W, V."""

    name = "uniform"

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator):
        m, R = step.model, step.x.shape[0]
        lam = rng.dirichlet(np.ones(m.J), size=R)
        w = uniform_in(m.W, m.W_vertices, R, rng, "W")
        v = uniform_in(m.V, m.V_vertices, R, rng, "V")
        return lam, w, v


class BatchVertex:
    """lam, w, v at independent random vertices, held for ``period`` steps."""

    def __init__(self, period: int = 1) -> None:
        if isinstance(period, bool) or not isinstance(period, (int, np.integer)) or period < 1:
            raise DimensionError(f"period must be a positive integer; got {period!r}")
        self.period = int(period)
        self.name = "vertex" if period == 1 else "vertex-hold"

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator):
        if step.previous is not None and k % self.period != 0:
            return tuple(a.copy() for a in step.previous)
        m, R = step.model, step.x.shape[0]
        lam = _one_hot(rng.integers(m.J, size=R), m.J)
        return lam, _vertex_rows(m.W_vertices, R, rng), _vertex_rows(m.V_vertices, R, rng)


class BatchSlow:
    """Slowly varying lam: lam+ = lam + rate (d - lam), d ~ Dirichlet(1); w, v uniform."""

    def __init__(self, rate: float = 0.05) -> None:
        rate = float(rate)
        if not 0.0 < rate <= 1.0:
            raise DimensionError(f"rate must be in (0, 1]; got {rate}")
        self.rate = rate
        self.name = "slow"

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator):
        m, R = step.model, step.x.shape[0]
        d = rng.dirichlet(np.ones(m.J), size=R)
        lam = d if step.previous is None else step.previous[0] + self.rate * (
            d - step.previous[0])
        lam = lam / lam.sum(axis=1, keepdims=True)  # keep the sum at 1 against rounding drift
        w = uniform_in(m.W, m.W_vertices, R, rng, "W")
        v = uniform_in(m.V, m.V_vertices, R, rng, "V")
        return lam, w, v


class BatchFast:
    """Quickly varying lam: the vertices in turn, a new one every step (random phase per run);
    w, v at random vertices."""

    name = "fast"

    def __init__(self) -> None:
        self._phase: np.ndarray | None = None

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator):
        m, R = step.model, step.x.shape[0]
        if k == 0 or self._phase is None or self._phase.size != R:
            self._phase = rng.integers(m.J, size=R)
        lam = _one_hot((self._phase + k) % m.J, m.J)
        return lam, _vertex_rows(m.W_vertices, R, rng), _vertex_rows(m.V_vertices, R, rng)


class BatchAdversarial:
    """docs/theory.md's one-step adversary for every run at once (the rule of
    :class:`tubempc.sim.Adversarial` with the stage sets and vertex matrices known).

    Over every vertex combination (simplex vertex j, W vertex, V vertex) predict the next
    estimation error xt+ = (A_j - L_i C_j) xt + w - L_i v and, where the step is feasible, the
    next control error e+ = A_j xhat + B_j u + L_i (C_j xt + v) - (Abar xbar_0 + Bbar ubar_0),
    and pick the combination with the largest margin in St_{i'} or Sb_{i'}, i' = min(k + 2, N).
    The margin is convex in (lam, w, v), so a vertex combination attains the one-step maximum.
    Ties go to the first combination in (j, W vertex, V vertex) order, as the scalar rule.
    For a scheduled design the rule is that of
    :class:`tubempc.scheduled.adversary.ScheduledAdversary`
    (:func:`~tubempc.sim.campaign.scheduled.scheduled_adversary_choice`).
    """

    name = "adversarial"

    def choose(self, k: int, step: BatchStep) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                         np.ndarray]:
        """The picks ``(lam (R, J), w (R, n), v (R, p), value (R,))`` of step ``k``.

        The maximum over (j, w, v) of a max over tube rows q is the maximum over (j, q) of
        the row's value at its own best w and v, since w and v enter each row additively:
        max_{w,v} a_q'(z_j + w - L v) = a_q' z_j + h_W(a_q) + h_{-L V}(a_q). So the adversary
        costs J x rows per run instead of J x |W vertices| x |V vertices| x rows, with the same
        value; among equal values the pick may differ from the scalar rule's tie order.
        """
        m = step.model
        if getattr(m, "kind", None) == KIND_SCHEDULED:
            # the scheduled family's rule: it probes the law at every vertex (module scheduled)
            return scheduled_adversary_choice(k, step)
        i, i_next = m.stage(k), m.stage(k + 1)
        L = m.stages[i - 1].L
        St, Sb = m.stages[i_next - 1].St, m.stages[i_next - 1].Sb
        R = step.x.shape[0]
        xt = step.x - step.xhat
        LV = m.V_vertices @ L.T                                          # (nV, n)
        Cxt = np.einsum("jpb,rb->rjp", m.C, xt)                          # (R, J, p)
        est = np.einsum("jab,rb->rja", m.A, xt) - Cxt @ L.T              # (R, J, n)
        WA, LVA = m.W_vertices @ St.A.T, -(LV @ St.A.T)                  # (nW, q), (nV, q)
        w_row, v_row = np.argmax(WA, axis=0), np.argmax(LVA, axis=0)     # best vertex a row
        value = est @ St.A.T - St.b + WA.max(axis=0) + LVA.max(axis=0)   # (R, J, q)
        q = value.shape[2]
        v_rows = v_row
        feas = step.feasible
        if np.any(feas):
            xbar_next = step.xbar0 @ m.Abar.T + step.ubar0 @ m.Bbar.T     # (R, n)
            xhat_next = (np.einsum("jab,rb->rja", m.A, step.xhat)
                         + np.einsum("jab,rb->rja", m.B, step.u) + Cxt @ L.T)
            LVc = LV @ Sb.A.T                                            # (nV, q2)
            ctrl = ((xhat_next - xbar_next[:, None, :]) @ Sb.A.T - Sb.b
                    + LVc.max(axis=0))                                   # (R, J, q2)
            ctrl = np.where(feas[:, None, None], ctrl, -np.inf)
            value = np.concatenate([value, ctrl], axis=2)
            v_rows = np.concatenate([v_row, np.argmax(LVc, axis=0)])
        J, width = value.shape[1], value.shape[2]
        flat = value.reshape(R, -1)
        best = np.argmax(flat, axis=1)
        j, row = np.unravel_index(best, (J, width))
        # a control-tube row does not depend on w: the first W vertex, as in the scalar order
        a = np.where(row < q, w_row[np.minimum(row, q - 1)], 0)
        b = v_rows[row]
        return (_one_hot(j, J), m.W_vertices[a].copy(), m.V_vertices[b].copy(),
                flat[np.arange(R), best])

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator):
        lam, w, v, _ = self.choose(k, step)
        return lam, w, v


class Replay:
    """Given sequences ``lam (T, R, J)``, ``w (T, R, n)``, ``v (T, R, p)`` replayed step by
    step (to compare the vectorised loop with :func:`tubempc.sim.simulate`)."""

    name = "replay"

    def __init__(self, lam: Any, w: Any, v: Any) -> None:
        self.lam, self.w, self.v = (np.asarray(a, dtype=float) for a in (lam, w, v))
        if not (self.lam.ndim == self.w.ndim == self.v.ndim == 3) or not (
                self.lam.shape[:2] == self.w.shape[:2] == self.v.shape[:2]):
            raise DimensionError(f"Replay needs lam (T, R, J), w (T, R, n), v (T, R, p) with "
                                 f"equal T, R; got {self.lam.shape}, {self.w.shape}, "
                                 f"{self.v.shape}")

    def sample(self, k: int, step: BatchStep, rng: np.random.Generator):
        if k >= self.lam.shape[0]:
            raise DimensionError(f"Replay holds {self.lam.shape[0]} steps; step {k} asked")
        return self.lam[k].copy(), self.w[k].copy(), self.v[k].copy()


#: family name -> factory of a fresh sampler (one per chunk; some keep per-run state).
FAMILIES: dict[str, Any] = {
    "uniform": BatchUniform,
    "vertex": lambda: BatchVertex(1),
    "vertex-hold": lambda: BatchVertex(10),
    "slow": lambda: BatchSlow(0.05),
    "fast": BatchFast,
    "adversarial": BatchAdversarial,
}


def make_sampler(family: str) -> Any:
    """A fresh sampler of ``family`` (a key of :data:`FAMILIES`).

    Raises
    ------
    DimensionError
        If the family is unknown.
    """
    if family not in FAMILIES:
        raise DimensionError(f"unknown scenario family {family!r}; choose from "
                             f"{', '.join(FAMILIES)}")
    return FAMILIES[family]()


def _parameter_box(law: Any) -> tuple[np.ndarray, np.ndarray]:
    problem = getattr(getattr(law, "solution", None), "problem", None)
    if problem is None:
        problem = getattr(law, "problem", None)
    Theta = getattr(problem, "Theta", None)
    if Theta is None:
        raise DimensionError("the stage-1 law has no parameter set (problem.Theta) to sample "
                             "the domain of attraction from")
    lo, hi = Theta.bounding_box()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise DimensionError("the stage-1 law's parameter set is unbounded")
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


def sample_initial(model: BatchModel, runs: int, rng: np.random.Generator, *,
                   error: str = "uniform", xhat0: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Initial conditions ``(x0, xhat0)``, each ``(runs, n)``, that satisfy Theorem 1's
    assumptions: xhat0 feasible for stage 1 (uniform over the domain of attraction, by
    rejection from the stage-1 law's parameter box; for a scheduled design uniform in D_1;
    or the given point for every run) and
    x0 - xhat0 in the initial error set X0_err (``error="uniform"``: uniform in it,
    ``"vertices"``: at its vertices).

    Raises
    ------
    DimensionError
        On a bad ``error`` or ``xhat0``.
    NotConvergedError
        If the domain of attraction is too thin in its box to be sampled by rejection.
    """
    n = model.nx
    if error not in ("uniform", "vertices"):
        raise DimensionError(f"error must be 'uniform' or 'vertices'; got {error!r}")
    law = model.stages[0].law
    start_set = getattr(model, "start_set", None)  # a scheduled design's D_1
    if xhat0 is None and start_set is not None:
        X = uniform_in(hrep(start_set, "D_1", n), vertices_of(start_set, "D_1", n), runs,
                       rng, "D_1")
    elif xhat0 is not None:
        xh = np.asarray(xhat0, dtype=float).reshape(-1)
        if xh.shape != (n,) or not np.all(np.isfinite(xh)):
            raise DimensionError(f"xhat0 must be a finite vector of shape ({n},); got "
                                 f"{np.shape(xhat0)}")
        X = np.repeat(xh[None, :], runs, axis=0)
    else:
        lo, hi = _parameter_box(law)
        X = sample_by_rejection(
            lo, hi, runs, rng, lambda cand: cand[evaluate_law(law, cand, n)[1]],
            lambda got, _: f"sampling the domain of attraction accepted {got} of {runs} points")
    return with_initial_error(model, X, rng, error)
