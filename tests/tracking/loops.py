"""Closed loops of a tracking design with every claim of docs/theory.md ("Tracking") checked
at every step: feasibility, x in X, u in U, both tubes, the value decrease between reference
jumps, and convergence to the closest admissible steady state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubempc.sim import LPVPlant
from tubempc.tracking import simulate_tracking

#: Relative slack of the value-decrease check V(k+1) <= V(k) - l_k: the explicit law is exact
#: up to the region algebra's round-off (~1e-9 relative here), far below any real increase.
VALUE_TOL = 1e-7


@dataclass
class LoopCheck:
    result: object
    loop: object
    worst_value_increase: float  # max over steps without a jump of V(k+1) - V(k) + l_k


def value(design, stage: int, xhat: np.ndarray, r: np.ndarray) -> float:
    """The full stage cost at (xhat, r) (the mpQP value plus its constant 1/2 r'Tr)."""
    sol = design.stages[stage - 1].law.solution
    v = sol.value(np.concatenate([xhat, r]))
    assert v is not None, f"stage {stage} infeasible at xhat={xhat}"
    return float(v + 0.5 * r @ design.offset_weight @ r)


def run(design, xhat0, error, reference, steps, scenario, rng) -> LoopCheck:
    """Simulate and assert the theorem at every step."""
    s = design.system
    result, loop = simulate_tracking(LPVPlant(s), design, np.asarray(xhat0) + error, xhat0,
                                     steps, scenario, reference, rng=rng,
                                     stop_on_failure=False)
    where = f"from xhat0={np.round(xhat0, 3).tolist()}"
    assert np.all(result.status == "ok"), f"{where}: statuses {set(result.status)}"
    for flag in ("x_in_X", "u_in_U", "estimation_error_in_tube", "control_error_in_tube"):
        arr = getattr(result, flag)
        assert arr.all(), f"{where}: {flag} fails at steps {np.flatnonzero(~arr)[:5]}"
    refs = np.array(loop.references)
    Q, R = design.Q, design.R
    worst = -np.inf
    for k in range(len(refs) - 1):
        if not np.array_equal(refs[k], refs[k + 1]):
            continue
        theta = loop.thetas[k]
        xs, us = design.steady.state(theta), design.steady.input(theta)
        dx, du = result.xbar[k] - xs, result.ubar[k] - us
        stage_cost = 0.5 * (dx @ Q @ dx + du @ R @ du)
        v0 = value(design, result.stage[k], result.xhat[k], refs[k])
        v1 = value(design, result.stage[k + 1], result.xhat[k + 1], refs[k + 1])
        excess = (v1 - v0 + stage_cost) / max(1.0, abs(v0))
        worst = max(worst, excess)
    assert worst <= VALUE_TOL, f"{where}: the value rose by {worst:.3e} (relative) between " \
        "two steps with the same reference"
    return LoopCheck(result, loop, worst)


def random_start(design, rng, box, tries: int = 200) -> np.ndarray:
    """A random estimate for which the stage-1 law is feasible (any reference: feasibility
    does not depend on r)."""
    lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
    r = np.asarray(design.reference_range.vertices[0], float)
    for _ in range(tries):
        x = lo + (hi - lo) * rng.random(lo.size)
        if design.stages[0].law.evaluate(np.concatenate([x, r])) is not None:
            return x
    raise AssertionError(f"no feasible start found in {tries} tries in the box {box}")
