"""The offset-free bed loop without the oracle: certified transient and runs on the twin.

docs/theory.md, "Bed without the oracle".  :func:`transient_offset_free` certifies the hand-over
from a start with no knowledge of theta into the stationary tubes of
:func:`tubempc.plants.bed_offset_free.stationary_offset_free` (reachable-set outer bounds with
per-step proven g bounds from nested regions); :func:`simulate_offset_free` runs the law
(observer, target, u = u_t + K xi) on the nonlinear twin and checks every certified set along
the run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tubempc.errors import DimensionError, InfeasibleDesignError
from tubempc.plants.bed_offset_free import (
    E_D,
    StationaryOffsetFree,
    defect_model_error_bound,
    equilibrium_defect,
)
from tubempc.plants.fluidized_bed import DEFAULT_FLUIDIZED_BED
from tubempc.plants.fluidized_bed_lpv import BedDesignModel
from tubempc.sets import Polytope, inclusion_margin
from tubempc.tolerances import CERTIFICATE_MARGIN
from tubempc.tubes._build import template_handover, template_polytope

__all__ = ["OffsetFreeRun", "simulate_offset_free", "TransientCertificate",
           "transient_offset_free"]


@dataclass(frozen=True)
class OffsetFreeRun:
    """A closed loop of the stationary offset-free law on the nonlinear twin.

    ``x`` (k+1, 2) deviation states, ``u`` (k,) applied inlet deviations, ``w``, ``v`` (k,) the
    inlet disturbance and noise, ``d`` (k+1,) the true disturbance, ``dhat`` (k+1,) its
    estimate, ``held`` (k+1,) whether
    zt in St_N, xi in Sb_N and |T| <= the set-point bound held at each sample.
    """

    x: np.ndarray
    u: np.ndarray
    w: np.ndarray
    v: np.ndarray
    d: np.ndarray
    held: np.ndarray
    #: (k+1,) the observer's estimate of d at each sample (K of inlet air).
    dhat: np.ndarray | None = None

    @property
    def violations(self) -> int:
        """Samples at which a claim of the stationary certificate failed."""
        return int(np.count_nonzero(~self.held))


def simulate_offset_free(model: BedDesignModel, st: StationaryOffsetFree, factors: Any,
                         steps: int, rng: np.random.Generator, *, noise_K: float = 0.1,
                         inlet_K: float = 0.2, start_fraction: float = 0.5,
                         transient: Any = None, initial_error: Any = None,
                         start: Any = None, inputs: Any = None) -> OffsetFreeRun:
    """Run the offset-free loop (observer, target, u = u_t + K xi) on the nonlinear twin.

    ``factors``: (steps, 2) rows (k_p, dH) per sample, or one (2,) row for constant ones.
    The start is a random vertex of ``start_fraction`` St_N (estimation error) and of
    ``start_fraction`` Sb_N (control error) about the true theta-equilibrium; inlet and noise
    are drawn at the vertices of their bounds.  With ``transient`` (a TransientCertificate)
    the loop starts instead at its estimate ``xhat0``, ``dhat0`` with the true state
    ``xhat0 + initial_error``, and ``held`` checks its sets Z_k, Xi_k and T bounds until the
    hand-over, the stationary ones after.

    ``start``: an explicit ``(x0 (2,), zhat0 (3,))`` (true deviation state and augmented
    estimate) in place of the random or transient start, e.g. the report's start for a design
    whose transient is not certified (``held`` then checks the stationary sets from sample 0,
    which such a start need not satisfy); ``inputs``: explicit ``(w (steps,), v (steps,))``
    in place of the random vertices, e.g. to replay a vectorised campaign's run.
    """
    from tubempc.plants.fluidized_bed import FluidizedBedPlant

    f = np.asarray(factors, dtype=float)
    f = np.broadcast_to(f, (int(steps) + 1, 2)) if f.ndim == 1 else f
    if f.shape != (int(steps) + 1, 2) or not 0.0 <= start_fraction <= 1.0:
        raise DimensionError(f"factors must be (2,) or (steps + 1, 2) = ({steps + 1}, 2); got "
                             f"{np.shape(factors)}; start_fraction in [0, 1]")
    _, d_of = equilibrium_defect(model)
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    Aa = np.block([[Ab, st.E[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    d = np.array([float(d_of(fk, fh).mid) for fk, fh in f])
    x = np.empty((steps + 1, 2))
    if transient is None:
        zt = start_fraction * st.St.vertices[rng.integers(len(st.St.vertices))]
        xi = start_fraction * st.Sb.vertices[rng.integers(len(st.Sb.vertices))]
        x[0] = xi + st.a * (d[0] - zt[2]) + zt[:2]
        zhat = np.r_[x[0] - zt[:2], d[0] - zt[2]]
    elif start is None:
        zhat = np.r_[transient.xhat0, transient.dhat0]
        x[0] = zhat[:2] + np.asarray(initial_error, dtype=float).reshape(2)
    if start is not None:
        x0, z0 = (np.asarray(a, dtype=float).reshape(-1) for a in start)
        if x0.shape != (2,) or z0.shape != (3,):
            raise DimensionError(f"start must be (x0 (2,), zhat0 (3,)); got {x0.shape}, "
                                 f"{z0.shape}")
        x[0], zhat = x0, z0.copy()
    u, w, v = np.empty(steps), np.empty(steps), np.empty(steps)
    if inputs is not None:
        w_in, v_in = (np.asarray(a, dtype=float).reshape(-1) for a in inputs)
        if w_in.shape != (int(steps),) or v_in.shape != (int(steps),):
            raise DimensionError(f"inputs must be (w, v), each ({steps},); got {w_in.shape}, "
                                 f"{v_in.shape}")
    held = np.ones(steps + 1, dtype=bool)
    dhat = np.empty(steps + 1)
    for k in range(steps + 1):
        dhat[k] = zhat[2]
        tr = transient is not None and k < transient.steps
        Zk, Xk = (transient.Z[k], transient.Xi[k]) if tr else (st.St, st.Sb)
        Tk = transient.T_bounds[k] if tr else st.setpoint_bound
        held[k] = (bool(np.r_[x[k], d[k]] - zhat in Zk)
                   and bool(zhat[:2] - st.a * zhat[2] in Xk) and abs(x[k, 1]) <= Tk)
        if k == steps:
            break
        if inputs is None:
            v[k] = noise_K * rng.choice([-1.0, 1.0])
            w[k] = inlet_K * rng.choice([-1.0, 1.0])
        else:
            v[k], w[k] = v_in[k], w_in[k]
        nu = x[k, 1] + v[k] - zhat[1]
        u[k] = st.b * zhat[2] + float((st.K @ (zhat[:2] - st.a * zhat[2]))[0])
        plant = FluidizedBedPlant(k_p_factor=f[k, 0], dH_factor=f[k, 1])
        x[k + 1] = plant.step(model.x_s + x[k], model.u_s + u[k], w[k], model.dt_s) - model.x_s
        zhat = Aa @ zhat + np.r_[Bb[:, 0], 0.0] * u[k] + st.L[:, 0] * nu
    for arr in (x, u, w, v, d, held, dhat):
        arr.setflags(write=False)
    return OffsetFreeRun(x=x, u=u, w=w, v=v, d=d, held=held, dhat=dhat)


@dataclass(frozen=True)
class TransientCertificate:
    """The hand-over from a start with no knowledge of theta into the stationary tubes.

    ``steps``: samples until the estimation and control error sets lie in St_N and Sb_N
    (margins ``handover_margins``); ``max_abs_T``: a bound on |T - 70 C| over the transient;
    ``levels``: the g-bound region used at each step (index into the level list); ``Z``,
    ``Xi``: the certified error sets of samples 0..steps-1; ``T_bounds``: |T_k - 70 C| <= this.
    """

    steps: int
    max_abs_T: float
    handover_margins: tuple[float, float]
    levels: tuple[int, ...]
    Z: tuple[Polytope, ...] = ()
    Xi: tuple[Polytope, ...] = ()
    T_bounds: tuple[float, ...] = ()
    xhat0: tuple[float, float] = (0.0, 0.0)
    dhat0: float = 0.0

    def T_bound(self, k: int, stationary: float) -> float:
        """Guaranteed |T_k - 70 C| at sample k (the stationary bound from the hand-over on)."""
        return self.T_bounds[k] if k < self.steps else stationary


def transient_offset_free(model: BedDesignModel, st: StationaryOffsetFree, xhat0: Any,
                          initial_error: Any, levels: Any, *, max_steps: int = 80
                          ) -> TransientCertificate:
    """Certify the transient of the linear offset-free law from ``xhat0`` (dhat0 the centre
    of the d range; x0 - xhat0 in the box ``initial_error``; any theta in the box).

    Reachable-set outer bounds, step by step: Z_{k+1} ⊇ (Aa - L Ca) Z_k + W_a(l_k) - L V,
    Xi_{k+1} ⊇ (Abar + Bbar K) Xi_k + G (Ca Z_k + V) (template hand-over, inflated), where
    W_a(l_k) uses the proven g bound of the smallest ``levels`` entry (x_M half-width about
    c_M, x_T half-width, |u + w| half-width) holding the step's state and input ranges; until
    Z_k ⊆ St_N and Xi_k ⊆ Sb_N (LP margins), after which the stationary certificate holds.
    InfeasibleDesignError when a step leaves every level or the physical limits, or no
    hand-over happens within ``max_steps``.
    """
    Ab, Bb = model.A.mean(axis=0), model.B.mean(axis=0)
    E, d_of = equilibrium_defect(model)
    Aa = np.block([[Ab, E[:, None]], [np.zeros((1, 2)), np.ones((1, 1))]])
    Ca = np.array([[0.0, 1.0, 0.0]])
    M = Aa - st.L @ Ca
    G = st.L[:2] - np.outer(st.a, st.L[2])
    Acl = Ab + Bb @ st.K
    d_lo, d_hi = st.d_range
    dhat0 = 0.5 * (d_lo + d_hi)
    e0 = np.asarray(initial_error, dtype=float).reshape(2)
    Z = Polytope.box(np.r_[-e0, d_lo - dhat0], np.r_[e0, d_hi - dhat0])
    xi0 = np.asarray(xhat0, dtype=float).reshape(2) - st.a * dhat0
    Xi = Polytope.box(xi0 - CERTIFICATE_MARGIN, xi0 + CERTIFICATE_MARGIN)
    lv = [tuple(float(q) for q in row) for row in np.atleast_2d(levels)]
    regions = [(st.x_region[0], st.x_region[1], st.u_region)] + sorted(lv)
    V = Polytope.box([-st.noise_K], [st.noise_K])
    w_in = np.abs(Bb[:, 0]) * st.inlet_K
    D3 = st.St.A
    D2 = st.Sb.A
    P = np.hstack([np.eye(2), -st.a[:, None]])
    dirs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    half_M = 0.5 * abs(st.a[0]) * (d_hi - d_lo)
    p = DEFAULT_FLUIDIZED_BED
    used, max_T, Zs, Xis, Tb = [], 0.0, [], [], []
    for k in range(int(max_steps)):
        m_z = inclusion_margin(st.St, Z)
        m_x = inclusion_margin(st.Sb, Xi)
        if m_z >= CERTIFICATE_MARGIN and m_x >= CERTIFICATE_MARGIN:
            return TransientCertificate(steps=k, max_abs_T=max(max_T, st.setpoint_bound),
                                        handover_margins=(m_z, m_x), levels=tuple(used),
                                        Z=tuple(Zs), Xi=tuple(Xis), T_bounds=tuple(Tb),
                                        xhat0=(float(xi0[0] + st.a[0] * dhat0),
                                               float(xi0[1] + st.a[1] * dhat0)),
                                        dhat0=float(dhat0))
        Zs.append(Z)
        Xis.append(Xi)
        ext = Xi.support(dirs) + Z.support(dirs @ P)
        ext[:2] += half_M  # x_M also ranges over a d about c_M
        dt = float(np.max(Z.support(np.vstack([E_D, -E_D]))))
        u_ext = (max(abs(st.b * d_lo), abs(st.b * d_hi)) + abs(st.b) * dt
                 + float(np.max(Xi.support(np.vstack([st.K, -st.K])))) + st.inlet_K)
        Tb.append(float(max(ext[2], ext[3])))
        max_T = max(max_T, Tb[-1])
        if (max_T > p.bed_safe_limit_K - model.x_s[1]
                or u_ext > min(p.inlet_max_K - model.u_s, model.u_s - p.ambient_K)):
            raise InfeasibleDesignError(f"offset-free transient: step {k} reaches the physical "
                                        f"limits (|T| <= {max_T:.3g} K, |u| <= {u_ext:.3g} K)",
                                        condition="X-phys", stage=k)
        lvl = next((i for i, (rm, rt, ru) in enumerate(regions)
                    if max(ext[0], ext[1]) <= rm and max(ext[2], ext[3]) <= rt and u_ext <= ru),
                   None)
        if lvl is None:
            raise InfeasibleDesignError(
                f"offset-free transient: step {k} needs |x_M - c_M| <= {max(ext[:2]):.3g}, "
                f"|x_T| <= {max(ext[2:]):.3g}, |u| <= {u_ext:.3g}: outside every level",
                condition="X-region", stage=k)
        used.append(lvl)
        rm, rt, ru = regions[lvl]
        g_lb, g_ub = defect_model_error_bound(model, E, d_of, np.array([st.c_M - rm, -rt]),
                                              np.array([st.c_M + rm, rt]), ru)
        Wa = Polytope.box(np.r_[g_lb - w_in, -st.drift_K], np.r_[g_ub + w_in, st.drift_K])
        hz = template_handover([[(M, Z)]], [(np.eye(3), Wa), (-st.L, V)], D3)
        hx = template_handover([[(Acl, Xi)]], [(G @ Ca, Z), (G, V)], D2)
        # raised by 2 CERTIFICATE_MARGIN in every template row: each image lies strictly
        # inside (the sets need not contain the origin, so no scaling about it)
        Z = template_polytope(D3, hz + 2.0 * CERTIFICATE_MARGIN)
        Xi = Polytope(D2, hx + 2.0 * CERTIFICATE_MARGIN)
    raise InfeasibleDesignError(f"offset-free transient: no hand-over into St_N, Sb_N within "
                                f"{max_steps} steps", condition="handover", stage=max_steps)
