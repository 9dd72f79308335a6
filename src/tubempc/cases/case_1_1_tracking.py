"""Tracking on case 1.1 (report eq. 4.1): reference on x1, the certified regulation tubes of
``tubempc.cases.designs.case_1_1_tubes`` reused as they are.

``python -m tubempc.cases.case_1_1_tracking [--out DIR] [--runs R]`` designs the tracking law,
prints the time of each stage's mpQP, cross-checks the laws against the on-line QP, runs the
closed loop -10 -> 3 (unreachable) -> -25 -> 0 from (-3, -8) and ``R`` random-jump runs, counts
theorem violations and writes ``DIR/tracking-case-1-1.png``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.cases import designs
from tubempc.sets import Polytope

__all__ = ["REFERENCE_RANGE", "OFFSET_WEIGHT", "LEVELS", "build", "closed_loop", "main"]

#: References on x1 the law is solved for: X allows x1 in [-50, 3]; the admissible steady
#: states end at about 0.96 (Delta = 0.5 Xf must fit below x1 <= 3 minus the tubes), so the top
#: of the range is unreachable on purpose.
REFERENCE_RANGE = (-30.0, 3.0)
#: T of the offset cost |theta - r|_T^2.
OFFSET_WEIGHT = 10.0
#: The closed loop's reference levels (40 steps each); 3 is unreachable.
LEVELS = (-10.0, 3.0, -25.0, 0.0)
SEGMENT = 40
START = np.array([-3.0, -8.0])
INITIAL_ERROR = np.array([0.4, -0.4])


def build(progress: Any = None) -> Any:
    """The tracking design of case 1.1 (tubes of the regulation design, horizon 10)."""
    from tubempc.tracking import TrackingTubeMPC

    tubes = designs.case_1_1_tubes()
    return TrackingTubeMPC.design(tubes.system, np.eye(2), [[0.01]],
                                  reference_range=Polytope.box([REFERENCE_RANGE[0]],
                                                               [REFERENCE_RANGE[1]]),
                                  offset_weight=[[OFFSET_WEIGHT]], tracked=[[1.0, 0.0]],
                                  tubes=tubes, horizon=10, progress=progress)


def closed_loop(design: Any, xhat0: np.ndarray, error: np.ndarray, reference: np.ndarray,
                scenario: Any, rng: Any) -> tuple[Any, Any, int]:
    """Simulate; return (result, loop, number of steps with any theorem condition false)."""
    from tubempc.sim import LPVPlant
    from tubempc.tracking import simulate_tracking

    res, loop = simulate_tracking(LPVPlant(design.system), design, xhat0 + error, xhat0,
                                  len(reference), scenario, reference, rng=rng,
                                  stop_on_failure=False)
    bad = ~(res.x_in_X[:-1] & res.u_in_U & res.estimation_error_in_tube
            & res.control_error_in_tube & res.feasible)
    return res, loop, int(np.sum(bad))


def _figure(design: Any, res: Any, loop: Any, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(len(res.u))
    refs = np.array(loop.references)[:, 0]
    thetas = np.array(loop.thetas)[:, 0]
    Sb, St = design.stages[-1].control_tube, design.stages[-1].estimation_tube
    half = Sb.support(np.array([[1.0, 0.0]]))[0] + St.support(np.array([[1.0, 0.0]]))[0]
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    ax[0].step(k, refs, where="post", color="0.5", ls="--", label="reference r")
    ax[0].plot(k, thetas, color="C1", label=r"artificial steady state $\theta$")
    ax[0].fill_between(k, thetas - half, thetas + half, color="C1", alpha=0.15,
                       label=r"$\theta \pm$ (Sb$_N$ + St$_N$) in $x_1$")
    ax[0].plot(k, res.x[:-1, 0], color="C0", label="$x_1$")
    ax[0].axhline(3.0, color="k", lw=0.8)
    ax[0].set_ylabel("$x_1$")
    ax[0].legend(fontsize=7, loc="lower left")
    ax[1].plot(k, res.x[:-1, 1], color="C0", label="$x_2$")
    ax[1].plot(k, res.xbar[:, 1], color="C2", ls=":", label=r"$\bar x_{0,2}$")
    ax[1].set_ylabel("$x_2$")
    ax[1].legend(fontsize=7)
    ax[2].step(k, res.u[:, 0], where="post", color="C3", label="u")
    for b in (-3.0, 3.0):
        ax[2].axhline(b, color="k", lw=0.8)
    ax[2].set_ylabel("u")
    ax[2].set_xlabel("k")
    ax[0].set_title("Case 1.1, tube MPC for tracking: r = -10, 3 (unreachable), -25, 0")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    from tubempc.sim.scenarios import RandomUniform, VertexSwitching

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/tracking-case-1-1")
    ap.add_argument("--runs", type=int, default=200)
    args = ap.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()

    def progress(stage: int, regions: int, pending: int) -> None:
        if regions % 100 == 0:
            print(f"  stage {stage}: {regions} regions, {pending} pending", flush=True)

    d = build(progress)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"design: {wall:.1f} s wall, {cpu:.1f} s CPU (tubes {d.info['tube_seconds']:.1f} s); "
          f"mpQP per stage {[round(s, 2) for s in d.info['law_seconds']]} s, "
          f"regions {d.info['regions']}")
    lo, hi = d.theta_set.vertices.min(), d.theta_set.vertices.max()
    print(f"admissible steady states: x1 in [{lo:.4f}, {hi:.4f}], x2 = 0, u = 0; min "
          f"certificate margin {d.min_margin:.3e}; TR: " + ", ".join(
              f"{c.name}{'' if c.vertex is None else c.vertex}={c.margin:.3g}"
              for c in d.certificate if c.name.startswith("TR")))
    print("largest LPV mismatch of the nominal at rest, per vertex: "
          f"{d.info['steady_state_mismatch']}")
    worst = 0.0
    for i, st in enumerate(d.stages, start=1):
        rep = st.law.solution.verify(1000, rng=i, lp_check=False)
        worst = max(worst, rep.max_error_z)
        print(f"stage {i}: law vs on-line QP at {rep.n_samples} samples ({rep.n_feasible} "
              f"feasible): max |dz| {rep.max_error_z:.2e}, misses {rep.misses}, false "
              f"positives {rep.false_positives}")
    ref = np.repeat(np.asarray(LEVELS), SEGMENT)[:, None]
    res, loop, bad = closed_loop(d, START, INITIAL_ERROR, ref, RandomUniform(d.system), 7)
    th = np.array(loop.thetas)[:, 0]
    for j, r in enumerate(LEVELS):
        k = (j + 1) * SEGMENT - 1
        print(f"r = {r:6.1f}: theta at k={k} is {th[k]:.6f} (closest admissible "
              f"{d.closest_admissible([r])[0]:.6f}), x = {np.round(res.x[k], 4).tolist()}")
    print(f"closed loop from {START.tolist()}: {bad} steps with a violated condition")
    rng = np.random.default_rng(2026)
    total_bad = steps = 0
    for n in range(args.runs):
        while True:
            x = rng.uniform([-20.0, -8.0], [2.0, 2.0])
            if d.stages[0].law.evaluate(np.r_[x, 0.0]) is not None:
                break
        jumps = np.repeat(rng.uniform(*REFERENCE_RANGE, size=(8, 1)), 10, axis=0)
        scenario = (RandomUniform, VertexSwitching)[n % 2](d.system)
        _, _, b = closed_loop(d, x, rng.uniform(-0.5, 0.5, 2), jumps, scenario, rng)
        total_bad += b
        steps += len(jumps)
    print(f"{args.runs} runs x 80 steps with 8 random reference levels each (random lam / "
          f"vertex switching): {total_bad} violations in {steps} steps")
    path = _figure(d, res, loop, Path(args.out) / "tracking-case-1-1.png")
    print(f"figure: {path}")
    return 0 if total_bad == 0 and bad == 0 and worst <= 1e-6 else 1


if __name__ == "__main__":
    raise SystemExit(main())
