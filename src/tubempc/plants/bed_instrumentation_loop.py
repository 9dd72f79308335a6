"""The heat-release variant of the bed (:mod:`tubempc.plants.bed_instrumentation`) on the
nonlinear twin: one loop (:func:`simulate_heat_release`, the twin's public ``step``), a batched
campaign (:func:`heat_release_campaign`, the twin's batched RK4) and the rows of the case-3
table (:func:`engineered_variant_rows`).  Every certified set is checked at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError
from tubempc.plants.bed_instrumentation import (
    HeatReleaseDesign,
    HeatReleaseTransient,
    heat_release_design,
    heat_release_transient,
)
from tubempc.plants.fluidized_bed import DEFAULT_FLUIDIZED_BED, FluidizedBedPlant
from tubempc.plants.fluidized_bed_lpv import BedDesignModel
from tubempc.tolerances import CONTAINS_TOL

__all__ = ["HeatReleaseRun", "simulate_heat_release", "CAMPAIGN_FAMILIES",
           "HeatReleaseCampaign", "heat_release_campaign", "ENGINEERED_VARIANTS",
           "engineered_variants", "engineered_variant_rows", "variant_campaign"]


@dataclass(frozen=True)
class HeatReleaseRun:
    """A closed loop of the heat-release variant on the nonlinear twin.

    ``x`` (k+1, 2) deviation states, ``u`` (k,) inlet deviations, ``w``, ``v_T``, ``v_Q`` (k,)
    the inlet disturbance and the two sensors' noise, ``held`` (k+1,) whether e, xi, |T| and
    x_M were inside their certified sets and u inside the certified input range.
    """

    x: np.ndarray
    u: np.ndarray
    w: np.ndarray
    v_T: np.ndarray
    v_Q: np.ndarray
    held: np.ndarray

    @property
    def violations(self) -> int:
        """Samples at which a claim of the certificate failed."""
        return int(np.count_nonzero(~self.held))


def simulate_heat_release(model: BedDesignModel, design: HeatReleaseDesign, factors: Any,
                          steps: int, rng: np.random.Generator, *,
                          transient: HeatReleaseTransient | None = None, start: Any = None,
                          vertex_noise: bool = True, replay: Any = None) -> HeatReleaseRun:
    """Run the heat-release variant (estimator and law of the module notes) on the twin.

    ``factors``: (2,) constant or (steps + 1, 2) per-sample (k_p, dH) factors (any sequence in
    the box).  ``start``: the true deviation state (default: [M] at x_s, T at the transient's
    start, or 70 C); That_0 = y_T,0.  Noise and inlet at their vertices (``vertex_noise``) or
    uniform, or ``replay = (v_T0, v_T, v_Q, w)`` (the reading behind That_0, then (steps,)
    sequences: a run of :func:`heat_release_campaign` replayed).  Every certified set is
    checked at every sample.
    """
    f = np.asarray(factors, dtype=float)
    n = int(steps)
    f = np.broadcast_to(f, (n + 1, 2)) if f.ndim == 1 else f
    if f.shape != (n + 1, 2):
        raise DimensionError(f"factors must be (2,) or (steps + 1, 2) = ({n + 1}, 2); got "
                             f"{np.shape(factors)}")
    d = design
    x = np.empty((n + 1, 2))
    if start is None:
        start = (0.0, transient.start_T if transient is not None else 0.0)
    x[0] = np.asarray(start, dtype=float).reshape(2)

    def draw(bound: float) -> float:
        return float(bound * (rng.choice([-1.0, 1.0]) if vertex_noise else rng.uniform(-1, 1)))

    u, w, vT, vQ = (np.empty(n) for _ in range(4))
    if replay is not None:
        vT0 = float(replay[0])
        for dst, src in zip((vT, vQ, w), replay[1:], strict=True):
            dst[:] = np.asarray(src, dtype=float).reshape(n)
    else:
        vT0 = draw(d.noise_K)
    held = np.ones(n + 1, dtype=bool)
    That = float(x[0, 1] + vT0)
    for k in range(n + 1):
        tr = transient is not None and k < transient.steps
        Ek, Xk = (transient.E[k], transient.Xi[k]) if tr else (d.e_set, d.xi_set)
        Tk = transient.T_bounds[k] if tr else d.setpoint_bound
        e = x[k, 1] - That
        held[k] = (Ek[0] <= e <= Ek[1] and Xk[0] <= That <= Xk[1] and abs(x[k, 1]) <= Tk
                   and d.M_range[0] <= x[k, 0] <= d.M_range[1])
        if k == n:
            break
        plant = FluidizedBedPlant(k_p_factor=f[k, 0], dH_factor=f[k, 1])
        if replay is None:
            vT[k], vQ[k], w[k] = draw(d.noise_K), draw(d.power_noise_W), draw(d.inlet_K)
        yT = x[k, 1] + vT[k]
        yQ = float(plant.heat_release(model.x_s[1] + x[k, 1], model.x_s[0] + x[k, 0])) + vQ[k]
        u[k] = d.u_of(That, yQ)
        if not tr:
            held[k] &= d.u_range[0] - CONTAINS_TOL <= u[k] <= d.u_range[1] + CONTAINS_TOL
        x[k + 1] = plant.step(model.x_s + x[k], model.u_s + u[k], w[k], model.dt_s) - model.x_s
        That = d.a * That + d.b * u[k] + d.c * (yQ - d.Q_s) + d.gain_T * (yT - That)
    for arr in (x, u, w, vT, vQ, held):
        arr.setflags(write=False)
    return HeatReleaseRun(x=x, u=u, w=w, v_T=vT, v_Q=vQ, held=held)


#: Scenario families of :func:`heat_release_campaign` (cycled over the runs): the varied
#: factor constant (uniform in the box), switching between the box's ends at random samples,
#: or a sinusoid across the box; noise and inlet at their vertices or uniform.
CAMPAIGN_FAMILIES: tuple[str, ...] = ("constant-vertex", "constant-uniform", "switch-vertex",
                                      "sine-vertex")


@dataclass(frozen=True)
class HeatReleaseCampaign:
    """Batched closed loops of the heat-release variant on the twin (one row a run).

    ``violations`` (runs,) failed claims per run (the sets of :func:`simulate_heat_release`),
    ``max_error_after`` (runs,) max |T - 70 C| from ``settle`` on, ``max_error`` over the run,
    ``min_margin`` (runs,) smallest distance to the physical limits (K).  With ``record``:
    ``factors`` (runs, steps + 1, 2), ``replay`` (v_T0 (runs,), v_T, v_Q, w (runs, steps)) and
    ``x`` (runs, steps + 1, 2), for :func:`simulate_heat_release` to replay a run.
    """

    violations: np.ndarray
    max_error_after: np.ndarray
    max_error: np.ndarray
    min_margin: np.ndarray
    families: tuple[str, ...]
    settle: int
    factors: np.ndarray | None = None
    replay: tuple | None = None
    x: np.ndarray | None = None


def _factor_paths(lo: float, hi: float, fam: np.ndarray, n: int,
                  rng: np.random.Generator) -> np.ndarray:
    """(runs, n + 1) factor sequences in [lo, hi] per :data:`CAMPAIGN_FAMILIES`."""
    R = len(fam)
    f = np.empty((R, n + 1))
    const = fam < 2
    f[const] = rng.uniform(lo, hi, (int(np.sum(const)), 1))
    ends = np.where(np.cumsum(rng.random((R, n + 1)) < 0.2, axis=1) % 2 == 0, lo, hi)
    f[fam == 2] = ends[fam == 2]
    t = np.arange(n + 1)[None, :]
    per, ph = rng.uniform(5, 60, (R, 1)), rng.uniform(0, 2 * np.pi, (R, 1))
    sine = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.sin(2 * np.pi * t / per + ph)
    f[fam == 3] = sine[fam == 3]
    return f


def heat_release_campaign(model: BedDesignModel, design: HeatReleaseDesign,
                          transient: HeatReleaseTransient, runs: int, steps: int,
                          rng: np.random.Generator, *, settle: int = 30,
                          record: bool = False) -> HeatReleaseCampaign:
    """``runs`` loops from the transient's start at once (the twin's batched RK4, the same
    integrator as :meth:`FluidizedBedPlant.step`), each factor of the model's box moving per
    :data:`CAMPAIGN_FAMILIES` (a degenerate box side stays put); every certified set is
    checked at every sample."""
    from tubempc.plants.fluidized_bed import _rk4_batch

    R, n, d = int(runs), int(steps), design
    if R < 1 or n < 1:
        raise DimensionError(f"runs and steps must be >= 1; got {runs!r}, {steps!r}")
    fam = np.arange(R) % len(CAMPAIGN_FAMILIES)
    fk, fh = (_factor_paths(float(model.box.lower[j]), float(model.box.upper[j]), fam, n, rng)
              for j in (0, 1))
    vertex = fam != 1

    def draw(bound: float) -> np.ndarray:
        return bound * np.where(vertex, rng.choice([-1.0, 1.0], R), rng.uniform(-1, 1, R))

    p = DEFAULT_FLUIDIZED_BED
    q1 = FluidizedBedPlant(p)
    x = np.tile([0.0, transient.start_T], (R, 1))
    vT0 = draw(d.noise_K)
    That = x[:, 1] + vT0
    rec = [np.empty((R, n)) for _ in range(3)] if record else None
    xs = np.empty((R, n + 1, 2)) if record else None
    viol = np.zeros(R, dtype=int)
    err = np.zeros((R, n + 1))
    margin = np.full(R, np.inf)
    for k in range(n + 1):
        tr = k < transient.steps
        Ek, Xk = (transient.E[k], transient.Xi[k]) if tr else (d.e_set, d.xi_set)
        Tk = transient.T_bounds[k] if tr else d.setpoint_bound
        e = x[:, 1] - That
        ok = ((Ek[0] <= e) & (e <= Ek[1]) & (Xk[0] <= That) & (That <= Xk[1])
              & (np.abs(x[:, 1]) <= Tk) & (d.M_range[0] <= x[:, 0]) & (x[:, 0] <= d.M_range[1]))
        err[:, k] = np.abs(x[:, 1])
        if xs is not None:
            xs[:, k] = x
        T = x[:, 1] + model.x_s[1]
        margin = np.minimum.reduce([margin, p.bed_safe_limit_K - T, T - p.ambient_K])
        if k < n:
            vT, vQ, w = draw(d.noise_K), draw(d.power_noise_W), draw(d.inlet_K)
            if rec is not None:
                rec[0][:, k], rec[1][:, k], rec[2][:, k] = vT, vQ, w
            yT = x[:, 1] + vT
            Q = fk[:, k] * fh[:, k] * q1.heat_release(T, x[:, 0] + model.x_s[0]) + vQ
            u = ((d.kappa - d.a) * That - d.c * (Q - d.Q_s)) / d.b
            if not tr:
                ok &= (d.u_range[0] - CONTAINS_TOL <= u) & (u <= d.u_range[1] + CONTAINS_TOL)
            t_in = model.u_s + u + w
            margin = np.minimum.reduce([margin, p.inlet_max_K - t_in, t_in - p.ambient_K])
            x = _rk4_batch(p, fk[:, k], fh[:, k], x + model.x_s, t_in, model.dt_s) - model.x_s
            That = d.a * That + d.b * u + d.c * (Q - d.Q_s) + d.gain_T * (yT - That)
        viol += ~ok
    return HeatReleaseCampaign(violations=viol, max_error_after=err[:, settle:].max(axis=1),
                               max_error=err.max(axis=1), min_margin=margin,
                               families=tuple(CAMPAIGN_FAMILIES[i] for i in fam),
                               settle=int(settle),
                               factors=None if not record else np.stack([fk, fh], axis=-1),
                               replay=None if rec is None else (vT0, *rec), x=xs)


#: The certified heat-release variants (docs/cases.md, "+-2 % cases"): name -> (case label of
#: the table, factor box lower, upper, region |x_T|, |u + w| of the stationary proofs, the
#: transient's regions, inlet disturbance bound K).  Thermocouple +-1.4 K (+-2 % of 70 C),
#: heater power +-3 W; inlet +-0.2 K, or +-1.04 K (+-2 % of the 52.1 C inlet) in the "-inlet"
#: variants (3.3 and 3.4 at once); the start is the report's 67 C.
_LEVELS = ((2.5, 14.0), (3.0, 16.0), (4.0, 20.0), (5.0, 30.0))
ENGINEERED_VARIANTS: dict[str, tuple] = {
    "3.1": ("3.3 with 3.1", (0.8, 1.0), (1.2, 1.0 + 1e-9), (2.0, 12.0), _LEVELS, 0.2),
    "3.2": ("3.3 with 3.2", (1.0, 0.8), (1.0 + 1e-9, 1.2), (2.0, 12.0), _LEVELS, 0.2),
    "both": ("3.3 with 3.1+3.2", (0.8, 0.8), (1.2, 1.2), (2.5, 16.0),
             ((3.0, 20.0), (4.0, 24.0), (5.0, 30.0)), 0.2),
    "3.1-inlet": ("3.3+3.4 with 3.1", (0.8, 1.0), (1.2, 1.0 + 1e-9), (3.0, 14.0),
                  ((4.0, 20.0), (5.0, 30.0)), 1.04),
    "3.2-inlet": ("3.3+3.4 with 3.2", (1.0, 0.8), (1.0 + 1e-9, 1.2), (3.0, 14.0),
                  ((4.0, 20.0), (5.0, 30.0)), 1.04),
}
#: The report's start, 3 K below the set point (tubempc.cases.case_3.START).
START_T: float = -3.0


def engineered_variants(names: Any = None) -> dict[str, tuple[BedDesignModel, HeatReleaseDesign,
                                                             HeatReleaseTransient]]:
    """The certified variants of :data:`ENGINEERED_VARIANTS` (all, or ``names``): (model,
    stationary design, transient from START_T).

    Raises
    ------
    InfeasibleDesignError
        A variant's stationary certificate fails (the condition is named) or its transient.
    """
    from tubempc.errors import InfeasibleDesignError
    from tubempc.plants import bed_design_model
    from tubempc.systems.parameters import ParameterBox

    out = {}
    for name in (ENGINEERED_VARIANTS if names is None else names):
        _, lo, hi, (T_half, u_half), levels, inlet_K = ENGINEERED_VARIANTS[name]
        m = bed_design_model(box=ParameterBox(lo, hi))
        d = heat_release_design(m, T_half=T_half, u_half=u_half, inlet_K=inlet_K)
        if not d.ok:
            worst = min(d.margins, key=d.margins.get)
            raise InfeasibleDesignError(f"heat-release variant {name}: condition {worst} fails "
                                        f"with margin {d.margins[worst]:.3g}",
                                        condition=worst, margin=d.margins[worst])
        out[name] = (m, d, heat_release_transient(m, d, START_T, levels=levels))
    return out


def engineered_variant_rows(runs: int = 300, seed: int = 20260314, steps: int = 90,
                            settle: int = 30, variants: Any = None) -> list[Any]:
    """Rows of table-case-3.csv for the certified variants: ``runs`` randomised loops each on
    the twin (:func:`heat_release_campaign`: constant, switching and sinusoidal factors, noise
    and inlet at their vertices or uniform), as :class:`tubempc.cases.case_3.RunSummary`
    (``parameter_information`` = "heat release measured")."""
    from tubempc.cases.case_3 import RunSummary

    rng = np.random.default_rng(seed)
    rows = []
    for name, (m, d, tc) in (engineered_variants() if variants is None else variants).items():
        c = heat_release_campaign(m, d, tc, runs, steps, rng, settle=settle)
        bound = max(tc.T_bound(k, d.setpoint_bound) for k in range(settle, steps + 1))
        varied = ("k_p and dH" if name == "both" else "k_p" if name.startswith("3.1")
                  else "dH")
        inlet = f"inlet +-2 % ({d.inlet_K:g} K), " if d.inlet_K > 0.2 else ""
        label = (f"{inlet}noise +-2 % ({d.noise_K:g} K), {varied} "
                 f"unknown, heater power measured (+-{d.power_noise_W:g} W): certified, bound "
                 f"{bound:.2f} K after {settle} min, {runs} runs")
        rows.append(RunSummary(ENGINEERED_VARIANTS[name][0], label,
                               float(c.max_error_after.max()), float(c.min_margin.min()),
                               int(c.violations.sum()), True, float(c.max_error.max()),
                               "heat release measured"))
    return rows


def variant_campaign(names: Any = None, runs: int = 100_000, seed: int = 20261218,
                     steps: int = 90, settle: int = 30, chunk: int = 2000,
                     variants: Any = None) -> dict[str, dict]:
    """Campaigns of ``runs`` loops per certified variant, in chunks of ``chunk`` runs:
    name -> {runs, violations, max_error_after_K, bound_after_K, min_physical_margin_K}.
    (10^5 runs per variant take about a minute each on this machine.)"""
    if runs < 1 or chunk < 1:
        raise DimensionError(f"runs and chunk must be >= 1; got {runs!r}, {chunk!r}")
    out = {}
    for name, (m, d, tc) in (engineered_variants(names) if variants is None
                             else variants).items():
        rng = np.random.default_rng(seed)
        done, viol, err, margin = 0, 0, 0.0, np.inf
        while done < runs:
            c = heat_release_campaign(m, d, tc, min(chunk, runs - done), steps, rng,
                                      settle=settle)
            done += len(c.violations)
            viol += int(c.violations.sum())
            err = max(err, float(c.max_error_after.max()))
            margin = min(margin, float(c.min_margin.min()))
        out[name] = {"runs": done, "violations": viol, "max_error_after_K": err,
                     "bound_after_K": max(tc.T_bound(k, d.setpoint_bound)
                                          for k in range(settle, steps + 1)),
                     "min_physical_margin_K": margin}
    return out
