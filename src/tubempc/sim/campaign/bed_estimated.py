"""Monte Carlo campaign of the bed's ``estimated`` design on the nonlinear twin, vectorised.

The offset-free design of docs/theory.md, "Bed without the oracle"
(:func:`tubempc.cases.case_3.estimated_designs`) is a linear law on the augmented estimate
``zhat = (xhat, dhat)``: observer ``zhat+ = Aa zhat + Ba u + L (y - zhat_T)``, target
``(x_t, u_t) = (a, b) dhat``, ``u = u_t + K (xhat - x_t)``; its certificate is a sequence of sets
(transient Z_k, Xi_k, T_bounds[k] until the hand-over, then St_N, Sb_N and the stationary bound)
and the regions the error bound g was proven on.  It is not a
:class:`~tubempc.control.Design`, so :mod:`tubempc.sim.campaign.runner` cannot run it; this
module does, every run of a chunk at once (one numpy row a run): the twin's batched RK4
(:func:`tubempc.plants.fluidized_bed._rk4_batch`, the scalar plant's own integrator), the
observer and the law as matrix products, and every flag of the certificate as a batched
margin.  The tests replay runs through the scalar loop
(:func:`tubempc.plants.bed_offset_free_loop.simulate_offset_free`) step by step.

Flags counted at every sample (a violation is a failed flag; docs/campaigns.md):
``estimation_set`` (x - xhat, d - dhat) in Z_k / St_N; ``control_set`` xhat - a dhat in Xi_k /
Sb_N; ``setpoint_bound`` |T_k - 70 C| <= the certified bound of sample k; ``setpoint_30min``
the same against the single bound claimed from SETTLE_STEPS on; ``x_region`` / ``u_region``
the state and |u + w| inside the region whose proven g bound the certificate used at that
sample; ``x_phys`` / ``u_phys`` bed T in [25, 85] C and inlet in [25, 90] C.  The scenario's
own assumptions (theta in the box, drift of d at most ``drift_K`` per sample, |w|, |v| within
their bounds) are counted apart as ``outside_assumptions`` runs: a control experiment that
leaves them (k_p x 1.5) must then show violations, which the tests check.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.plants.fluidized_bed import DEFAULT_FLUIDIZED_BED, _rk4_batch
from tubempc.tolerances import CONTAINS_TOL, SIM_FLAG_TOL

__all__ = ["ESTIMATED_CASES", "FAMILIES", "FLAGS", "EstimatedCampaign", "load_estimated",
           "d_of_theta_batch", "sample_scenarios", "simulate_estimated_batch",
           "run_estimated_campaign", "run_cli"]

#: campaign case name -> key of tubempc.cases.case_3.ESTIMATED.
ESTIMATED_CASES: dict[str, str] = {"case-3.1-estimated": "3.1", "case-3.2-estimated": "3.2"}
#: Scenario families: theta constant (uniform in the box, or at its two ends) or time-varying
#: (a drifting walk that reverses at random and at the box's edges; a sinusoid), with the
#: inlet disturbance w and the noise v uniform in their bounds or at their vertices.
FAMILIES: tuple[str, ...] = ("constant-uniform", "constant-vertex", "ends-vertex",
                             "walk-vertex", "sine-uniform")
FLAGS: tuple[str, ...] = ("estimation_set", "control_set", "setpoint_bound", "setpoint_30min",
                          "x_region", "u_region", "x_phys", "u_phys")
#: The drifting families move theta at this fraction of the largest rate the certified drift
#: of d allows (d is nonlinear in theta: the rate uses its largest slope over the box).
_DRIFT_USE = 0.95
#: How many samples a walk keeps its direction on average before reversing.
_WALK_HOLD = 15


@dataclass(frozen=True)
class EstimatedCampaign:
    """A certified estimated design ready for batched runs (:func:`load_estimated`).

    ``model``, ``st`` (StationaryOffsetFree), ``tc`` (TransientCertificate or None),
    ``regions``: the (x_M, x_T, |u + w|) half-widths of the g bounds, index 0 the stationary
    one (the transient's ``levels`` index into it); ``col``: the varied factor (0 k_p, 1 dH);
    ``bound_30``: the |T - 70 C| bound claimed from SETTLE_STEPS on.
    """

    name: str
    model: Any
    st: Any
    tc: Any
    regions: tuple[tuple[float, float, float], ...]
    col: int
    bound_30: float


def load_estimated(case: str, designs_: dict[str, tuple] | None = None) -> EstimatedCampaign:
    """The certified design of ``case`` (a key of :data:`ESTIMATED_CASES` or ``"3.1"``,
    ``"3.2"``); ``designs_``: :func:`~tubempc.cases.case_3.estimated_designs`'s result, to
    reuse one already computed.  DimensionError on an unknown case."""
    from tubempc.cases.case_3 import ESTIMATED, estimated_bound, estimated_designs

    key = ESTIMATED_CASES.get(case, case)
    if key not in ESTIMATED:
        raise DimensionError(f"unknown estimated case {case!r}; choose from "
                             f"{', '.join(sorted(ESTIMATED_CASES))}")
    designs_ = estimated_designs() if designs_ is None else designs_
    m, st, tc = designs_[key]
    levels = ESTIMATED[key][4]
    regions = [(st.x_region[0], st.x_region[1], st.u_region)]
    regions += sorted(tuple(float(q) for q in row) for row in np.atleast_2d(levels)) \
        if levels is not None else []
    return EstimatedCampaign(name=key, model=m, st=st, tc=tc, regions=tuple(regions),
                             col=ESTIMATED[key][3], bound_30=estimated_bound(st, tc))


def d_of_theta_batch(model: Any, E: np.ndarray, fk: Any, fh: Any) -> np.ndarray:
    """``d(theta)`` of :func:`tubempc.plants.bed_offset_free.equilibrium_defect` in floating
    point, for arrays of factors (the equilibrium of bed_enclosure.bed_equilibrium)."""
    p = DEFAULT_FLUIDIZED_BED
    from tubempc.plants.fluidized_bed import GAS_CONSTANT

    fk, fh = np.asarray(fk, dtype=float), np.asarray(fh, dtype=float)
    T = p.operating_temperature_K
    k_arr = p.k_p_m3_mol_s * p.site_concentration_mol_m3 * np.exp(
        -(p.activation_energy_J_mol / GAS_CONSTANT) / T)
    rate = fk * k_arr
    M = p.monomer_feed_mol_m3 / (1.0 + rate * (p.bed_volume_m3 / p.gas_inventory_m3
                                               * p.monomer_residence_s))
    q = rate * M * fh * p.heat_of_reaction_J_mol * p.bed_volume_m3
    t_in = T - (q - p.loss_conductance_W_K * (T - p.ambient_K)) / p.gas_conductance_W_K
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)[:, 0]
    I_A = np.eye(2) - Ab
    xm, uff = M - float(model.x_s[0]), t_in - model.u_s
    scale = E / float(E @ E)
    return ((xm * I_A[0, 0] - uff * Bb[0]) * scale[0]
            + (xm * I_A[1, 0] - uff * Bb[1]) * scale[1])


def _largest_slope(ec: EstimatedCampaign) -> float:
    """max |dd/df| of the varied factor over the box (fine grid, finite differences)."""
    lo, hi = ec.model.box.lower[ec.col], ec.model.box.upper[ec.col]
    f = np.linspace(lo, hi, 2001)
    th = np.ones((f.size, 2))
    th[:, ec.col] = f
    d = d_of_theta_batch(ec.model, ec.st.E, th[:, 0], th[:, 1])
    return float(np.max(np.abs(np.diff(d) / np.diff(f))))


def _vertex_points(rng: np.random.Generator, V: np.ndarray, n: int, vertex: np.ndarray
                   ) -> np.ndarray:
    """n points of conv(V): a random vertex where ``vertex`` else a Dirichlet(1) mixture."""
    mix = rng.dirichlet(np.ones(len(V)), size=n) @ V
    pick = V[rng.integers(len(V), size=n)]
    return np.where(vertex[:, None], pick, mix)


def sample_scenarios(ec: EstimatedCampaign, runs: int, steps: int, rng: np.random.Generator,
                     families: tuple[str, ...] = FAMILIES, *, inlet_K: float | None = None,
                     noise_K: float | None = None, factor_scale: Any = (1.0, 1.0)
                     ) -> dict[str, np.ndarray]:
    """Draw ``runs`` scenarios (run r of family ``families[r % F]``): factors (R, steps+1, 2),
    w, v (R, steps), the start x0 (R, 2) and zhat0 (R, 3), the family index (R,).

    Starts: with a certified transient, the estimate at its xhat0, dhat0 and the true state
    off it by a point of the certified initial-error box (a vertex in the vertex families);
    without, zt0 in St_N and xi0 in Sb_N (points of the sets, vertices in the vertex families).
    ``inlet_K``, ``noise_K`` default to the design's; ``factor_scale`` multiplies the plant's
    factors (a control experiment outside the box: (1.5, 1) is k_p x 1.5).
    """
    from tubempc.cases.case_3 import _INITIAL_ERROR_SLACK, INITIAL_ERROR

    unknown = [f for f in families if f not in FAMILIES]
    if unknown or not families:
        raise DimensionError(f"unknown families {unknown}; choose from {', '.join(FAMILIES)}")
    st, m, col = ec.st, ec.model, ec.col
    inlet_K = st.inlet_K if inlet_K is None else float(inlet_K)
    noise_K = st.noise_K if noise_K is None else float(noise_K)
    R, S = int(runs), int(steps)
    fam = np.arange(R) % len(families)
    names = np.array(families)[fam]
    vertex = np.char.find(names.astype(str), "vertex") >= 0
    lo, hi = float(m.box.lower[col]), float(m.box.upper[col])
    rate = _DRIFT_USE * st.drift_K / _largest_slope(ec)
    f0 = rng.uniform(lo, hi, R)
    ends = names == "ends-vertex"
    f0[ends] = np.where(rng.random(int(ends.sum())) < 0.5, lo, hi)
    path = np.repeat(f0[:, None], S + 1, axis=1)
    walk = names == "walk-vertex"
    if walk.any():
        n = int(walk.sum())
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        flips = rng.random((n, S)) < 1.0 / _WALK_HOLD
        f = f0[walk].copy()
        for k in range(S):
            sign = np.where(flips[:, k], -sign, sign)
            nxt = f + sign * rate
            out = (nxt < lo) | (nxt > hi)
            sign = np.where(out, -sign, sign)
            f = np.clip(np.where(out, f + sign * rate, nxt), lo, hi)
            path[np.flatnonzero(walk), k + 1] = f
    sine = names == "sine-uniform"
    if sine.any():
        n = int(sine.sum())
        amp = rng.uniform(0.0, 0.5 * (hi - lo), n)
        centre = rng.uniform(lo + amp, hi - amp)
        # |d f / dk| <= amp omega <= rate (amp = 0: a constant, any omega)
        omega = np.minimum(rng.uniform(0.02, 0.3, n),
                           np.divide(rate, amp, out=np.full(n, np.inf), where=amp > 0))
        phase = rng.uniform(0.0, 2 * np.pi, n)
        k = np.arange(S + 1)
        path[sine] = centre[:, None] + amp[:, None] * np.sin(omega[:, None] * k + phase[:, None])
    factors = np.ones((R, S + 1, 2))
    factors[:, :, col] = path
    factors = factors * np.asarray(factor_scale, dtype=float)
    signs = lambda shape: np.where(rng.random(shape) < 0.5, -1.0, 1.0)  # noqa: E731
    w = np.where(vertex[:, None], signs((R, S)), rng.uniform(-1.0, 1.0, (R, S))) * inlet_K
    v = np.where(vertex[:, None], signs((R, S)), rng.uniform(-1.0, 1.0, (R, S))) * noise_K
    d0 = d_of_theta_batch(m, st.E, factors[:, 0, 0], factors[:, 0, 1])
    if ec.tc is not None:
        box = np.abs(INITIAL_ERROR) + _INITIAL_ERROR_SLACK
        e0 = np.where(vertex[:, None], signs((R, 2)), rng.uniform(-1.0, 1.0, (R, 2))) * box
        zhat0 = np.tile(np.r_[ec.tc.xhat0, ec.tc.dhat0], (R, 1))
        x0 = zhat0[:, :2] + e0
    else:
        zt = _vertex_points(rng, st.St.vertices, R, vertex)
        xi = _vertex_points(rng, st.Sb.vertices, R, vertex)
        x0 = xi + np.outer(d0 - zt[:, 2], st.a) + zt[:, :2]
        zhat0 = np.column_stack([x0 - zt[:, :2], d0 - zt[:, 2]])
    return {"factors": factors, "w": w, "v": v, "x0": x0, "zhat0": zhat0, "family": fam}


def _set_margin(P: Any, Z: np.ndarray) -> np.ndarray:
    """-(max over P's normalised rows of a'z - b) per row of Z: >= -CONTAINS_TOL inside
    (the test of Polytope.contains_points)."""
    n = np.linalg.norm(P.A, axis=1)
    return -np.max(Z @ (P.A / n[:, None]).T - (P.b / n)[None, :], axis=1)


def simulate_estimated_batch(ec: EstimatedCampaign, scen: dict[str, np.ndarray],
                             record: bool = False) -> dict[str, Any]:
    """Run every scenario of ``scen`` (:func:`sample_scenarios`) at once on the twin.

    Returns per-run arrays: ``violations`` (R, len(FLAGS)) samples at which each flag failed,
    ``worst`` (R, len(FLAGS)) the smallest margin of each flag (>= 0 holds; sets: LP-free row
    margins in their units), ``settled`` (R,) max |T - 70 C| from SETTLE_STEPS on,
    ``outside`` (R,) whether the scenario left the design's assumptions; with ``record`` also
    the trajectories ``x`` (R, S+1, 2), ``u`` (R, S), ``zhat`` (R, S+1, 3), ``d`` (R, S+1)
    and ``held`` (R, S+1), the scalar loop's per-sample flag (both sets and the T bound).
    """
    from tubempc.cases.case_3 import SETTLE_STEPS

    st, tc, m = ec.st, ec.tc, ec.model
    p = DEFAULT_FLUIDIZED_BED
    factors, w, v = scen["factors"], scen["w"], scen["v"]
    R, S = w.shape
    Ab, Bb = m.A.mean(axis=0), m.B.mean(axis=0)
    Aa = np.block([[Ab, st.E[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    Ba, L, K, a, b = np.r_[Bb[:, 0], 0.0], st.L[:, 0], st.K[0], st.a, st.b
    d = d_of_theta_batch(m, st.E, factors[..., 0], factors[..., 1])
    box_lo, box_hi = m.box.lower, m.box.upper
    # the scenario's own assumptions, with the simulator's admissibility slack
    outside = (np.any(factors < box_lo - SIM_FLAG_TOL, axis=(1, 2))
               | np.any(factors > box_hi + SIM_FLAG_TOL, axis=(1, 2))
               | np.any(np.abs(np.diff(d, axis=1)) > st.drift_K, axis=1)
               | np.any(np.abs(w) > st.inlet_K + SIM_FLAG_TOL, axis=1)
               | np.any(np.abs(v) > st.noise_K + SIM_FLAG_TOL, axis=1))
    x, zhat = scen["x0"].astype(float).copy(), scen["zhat0"].astype(float).copy()
    worst = np.full((R, len(FLAGS)), np.inf)
    viol = np.zeros((R, len(FLAGS)), dtype=np.int64)
    settled = np.zeros(R)
    T_lo, T_hi = p.ambient_K - m.x_s[1], p.bed_safe_limit_K - m.x_s[1]
    U_lo, U_hi = p.ambient_K - m.u_s, p.inlet_max_K - m.u_s
    rec: dict[str, list] | None = ({"x": [x.copy()], "u": [], "zhat": [zhat.copy()],
                                    "held": []} if record else None)

    def flag(j: int, margin: np.ndarray, tol: float = 0.0) -> None:
        np.minimum(worst[:, j], margin, out=worst[:, j])
        viol[:, j] += margin < -tol

    for k in range(S + 1):
        transient = tc is not None and k < tc.steps
        Zk, Xk = (tc.Z[k], tc.Xi[k]) if transient else (st.St, st.Sb)
        Tk = tc.T_bounds[k] if transient else st.setpoint_bound
        rm, rt, ru = ec.regions[tc.levels[k]] if transient else ec.regions[0]
        zt = np.column_stack([x - zhat[:, :2], d[:, k] - zhat[:, 2]])
        xi = zhat[:, :2] - np.outer(zhat[:, 2], a)
        flag(0, _set_margin(Zk, zt), CONTAINS_TOL)
        flag(1, _set_margin(Xk, xi), CONTAINS_TOL)
        flag(2, Tk - np.abs(x[:, 1]))
        if rec is not None:  # the scalar loop's `held`: the two sets and the T bound
            rec["held"].append((_set_margin(Zk, zt) >= -CONTAINS_TOL)
                               & (_set_margin(Xk, xi) >= -CONTAINS_TOL)
                               & (np.abs(x[:, 1]) <= Tk))
        if k >= SETTLE_STEPS:
            flag(3, ec.bound_30 - np.abs(x[:, 1]))
            np.maximum(settled, np.abs(x[:, 1]), out=settled)
        flag(4, np.minimum(rm - np.abs(x[:, 0] - st.c_M), rt - np.abs(x[:, 1])))
        flag(6, np.minimum(T_hi - x[:, 1], x[:, 1] - T_lo))
        if k == S:
            break
        u = b * zhat[:, 2] + (zhat[:, :2] - np.outer(zhat[:, 2], a)) @ K
        flag(5, ru - np.abs(u + w[:, k]))
        flag(7, np.minimum(U_hi - (u + w[:, k]), (u + w[:, k]) - U_lo))
        nu = x[:, 1] + v[:, k] - zhat[:, 1]
        x = _rk4_batch(p, factors[:, k, 0], factors[:, k, 1], m.x_s + x,
                       (m.u_s + u) + w[:, k], m.dt_s) - m.x_s
        zhat = zhat @ Aa.T + np.outer(u, Ba) + np.outer(nu, L)
        if rec is not None:
            rec["u"].append(u)
            rec["x"].append(x.copy())
            rec["zhat"].append(zhat.copy())
    out: dict[str, Any] = {"violations": viol, "worst": worst, "settled": settled,
                           "outside": outside}
    if rec is not None:
        out.update(x=np.stack(rec["x"], axis=1), u=np.stack(rec["u"], axis=1),
                   zhat=np.stack(rec["zhat"], axis=1), d=d,
                   held=np.stack(rec["held"], axis=1))
    return out


def run_estimated_campaign(case: str, out: str | Path, runs: int, steps: int, *,
                           chunk_size: int = 10_000, families: tuple[str, ...] = FAMILIES,
                           seed: int = 0, progress: Callable[[int, int], None] | None = None,
                           factor_scale: Any = (1.0, 1.0), designs_: dict | None = None
                           ) -> dict[str, Any]:
    """Run ``runs`` scenarios of ``case`` in chunks of ``chunk_size`` (chunk c drawn from the
    generator seeded (seed, c): the same command gives the same numbers) and write
    ``summary.json`` and ``runs.csv`` (one line a run) to ``out``; return the summary."""
    if runs < 1 or steps < 1 or chunk_size < 1:
        raise DimensionError(f"runs, steps and chunk_size must be >= 1; got {runs}, {steps}, "
                             f"{chunk_size}")
    unknown = [f for f in families if f not in FAMILIES]
    if unknown or not families:
        raise DimensionError(f"unknown families {unknown}; choose from {', '.join(FAMILIES)}")
    from tubempc.cases.case_3 import SETTLE_STEPS

    ec = load_estimated(case, designs_)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_chunks = -(-int(runs) // int(chunk_size))
    viol = np.zeros(len(FLAGS), dtype=np.int64)
    runs_viol = np.zeros(len(FLAGS), dtype=np.int64)
    worst = np.full(len(FLAGS), np.inf)
    fam_viol = np.zeros(len(families), dtype=np.int64)
    n_outside, max_settled, bad_runs = 0, 0.0, 0
    t0 = time.perf_counter()
    with open(out / "runs.csv", "w") as fh:
        fh.write("run,family,factor_start,factor_end,max_abs_T_after_30min_K,violations,"
                 "outside_assumptions\n")
        for c in range(n_chunks):
            n = min(int(chunk_size), int(runs) - c * int(chunk_size))
            rng = np.random.default_rng([int(seed), c])
            scen = sample_scenarios(ec, n, steps, rng, families, factor_scale=factor_scale)
            res = simulate_estimated_batch(ec, scen)
            v = res["violations"]
            viol += v.sum(axis=0)
            runs_viol += (v > 0).sum(axis=0)
            worst = np.minimum(worst, res["worst"].min(axis=0))
            per_run = v.sum(axis=1)
            bad_runs += int(np.count_nonzero(per_run))
            np.add.at(fam_viol, scen["family"], per_run)
            n_outside += int(res["outside"].sum())
            if steps >= SETTLE_STEPS:
                max_settled = max(max_settled, float(res["settled"].max()))
            f = scen["factors"][:, :, ec.col]
            for i in range(n):
                fh.write(f"{c * int(chunk_size) + i},{families[scen['family'][i]]},"
                         f"{f[i, 0]:.6f},{f[i, -1]:.6f},{res['settled'][i]:.6g},"
                         f"{per_run[i]},{int(res['outside'][i])}\n")
            if progress is not None:
                progress(c + 1, n_chunks)
    seconds = time.perf_counter() - t0
    summary = {
        "case": case, "design": ec.name, "runs": int(runs), "steps": int(steps),
        "families": list(families), "seed": int(seed), "chunk_size": int(chunk_size),
        "violations": int(viol.sum()), "runs_with_violations": bad_runs,
        "violations_by_condition": {f: int(q) for f, q in zip(FLAGS, viol, strict=True)},
        "runs_with_violations_by_condition": {f: int(q) for f, q in
                                              zip(FLAGS, runs_viol, strict=True)},
        "violations_by_family": {f: int(q) for f, q in zip(families, fam_viol, strict=True)},
        "worst_margin": {f: float(q) for f, q in zip(FLAGS, worst, strict=True)},
        "margin_convention": "smallest margin of each flag over all runs and samples; >= 0 "
                             "holds (sets: normalised row margins, in their units; bounds: K)",
        "runs_outside_assumptions": n_outside,
        "max_abs_T_after_30min_K": max_settled if steps >= SETTLE_STEPS else None,
        "setpoint_bound_after_30min_K": ec.bound_30,
        "stationary_setpoint_bound_K": float(ec.st.setpoint_bound),
        "transient_steps": None if ec.tc is None else int(ec.tc.steps),
        "noise_K": float(ec.st.noise_K), "inlet_K": float(ec.st.inlet_K),
        "drift_K_per_sample": float(ec.st.drift_K),
        "factor_box": [ec.model.box.lower.tolist(), ec.model.box.upper.tolist()],
        "factor_scale": [float(q) for q in np.broadcast_to(factor_scale, (2,))],
        "seconds": seconds, "steps_per_second": int(runs) * int(steps) / max(seconds, 1e-9),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def run_cli(args: Any) -> int:
    """``tubempc campaign case-3.x-estimated ...``: the CLI's arguments, this campaign's rules
    (in-process and vectorised: no --design, --scheduler, --controller other than proposed;
    --families from :data:`FAMILIES`, the CLI's default meaning all of them)."""
    from tubempc._files import check_output_dir
    from tubempc._json import dumps
    from tubempc._progress import Progress
    from tubempc.exitcodes import EXIT_OK, EXIT_VIOLATION
    from tubempc.sim.campaign.families import FAMILIES as LPV_FAMILIES

    if args.design is not None or args.scheduler is not None or args.controller != "proposed":
        raise DimensionError(f"{args.case} runs in-process (vectorised) with its own design: "
                             "--design, --scheduler and --controller are not for it")
    given = [flag for flag, attr in (("--reference-period", "reference_period"),
                                     ("--settle-steps", "settle_steps"),
                                     ("--unreachable-fraction", "unreachable_fraction"))
             if getattr(args, attr, None) is not None]
    if given:  # a regulation design: a reference option would be silently ignored
        raise DimensionError(f"{', '.join(given)}: reference options are for tracking "
                             f"designs; {args.case} regulates the bed at 70 C")
    fams = str(args.families).replace(" ", "")
    families = FAMILIES if fams == ",".join(LPV_FAMILIES) else tuple(
        f for f in fams.split(",") if f)
    check_output_dir(args.out)
    bar = Progress("campaign")
    summary = run_estimated_campaign(args.case, args.out, args.runs, args.steps,
                                     chunk_size=args.chunk_size, families=families,
                                     seed=args.seed,
                                     progress=lambda d, t: bar(f"{d}/{t} chunks"))
    bar.done()
    keys = ("runs", "steps", "violations", "violations_by_condition",
            "runs_outside_assumptions", "max_abs_T_after_30min_K",
            "setpoint_bound_after_30min_K", "worst_margin", "steps_per_second")
    print(dumps({k: summary[k] for k in keys}))
    print(f"summary written to {args.out / 'summary.json'}")
    return EXIT_OK if summary["violations"] == 0 else EXIT_VIOLATION
