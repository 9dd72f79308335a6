"""Case-study systems of the report and the tube designs chosen for them.

* Case 1.1 (report eq. 4.1): x+ = [[1, 1], [0, lam]] x + [1; 1] u + w, y = x + v, lam in
  [0.9, 1.1] (two vertices, nominal lam = 1), X = [-50, 3]^2, |u| <= 3, |w|_inf <= 0.1,
  |v|_inf <= 0.01.
* Case 1.2 (report eq. 4.4, the CSTR of Wan & Kothare 2002): the Euler design model at
  0.15 min, A(a, ab) = [[0.85 - 0.0986 a, -0.0014 a], [0.9864 ab, 0.0487 + 0.01403 ab]],
  B = [0; -0.912], alpha, beta in [1, 5]: A is multi-affine in (alpha, beta), so the four
  corners of the (alpha, beta) box are exact vertices (FACTS.md); nominal alpha = beta = 3.
  X: x1 <= 0.08, x2 <= 1 (unbounded below), |u| <= 0.5, |w|, |v| <= 0.01.

The ``*_tubes`` functions rebuild the certified designs from the parameters recorded below
(found by :func:`tubempc.tubes.search_design`; ``*_search`` re-runs that search, which takes
minutes).
"""

from __future__ import annotations

import functools

import numpy as np

from tubempc.sets import Polytope
from tubempc.systems import LPVSystem, ParameterBox
from tubempc.tubes import TubeSequence, design_tubes, search_design
from tubempc.tubes.search import observer_reference_gain

__all__ = ["case_1_1_system", "case_1_1_tubes", "case_1_1_baseline_tubes", "case_1_1_search",
           "case_1_1_baseline_search", "case_1_2_system", "case_1_2_tubes", "case_1_2_search",
           "CASE_1_1", "CASE_1_1_SEARCHED", "CASE_1_1_BASELINE", "CASE_1_2", "CASE_1_2_REDUCED",
           "cstr_parameter_box", "case_1_2_reduced_system", "case_1_2_reduced_tubes"]

#: Case 1.1 design parameters (stage cost, stages, horizon, initial error box half-width,
#: start) and the chosen gains and regions: L_i = beta_i Abar, K for all stages, R_i = r_i R(1)
#: with R(1) = {|x2| <= 3} (tubempc.tubes.default_region_shape).
#: The chosen design is docs/theory.md's structured one (observer gains growing from stage to stage
#: as the estimation tube shrinks, the trend of the report's Fig. 4.2; regions x2 >= -r_i with
#: r = (8.2, 7.1, 3.9, 3.7, 2.1), i.e. r_i / 3 here). Against the search's own optimum
#: (CASE_1_1_SEARCHED, non-monotone gains) it has the same domain of attraction (area 208.9 vs
#: 208.8 at horizon 10) and a lower true closed-loop cost in Table 4.1 (32.81 vs 32.98), so it
#: is the one the case study uses; both are certified.
CASE_1_1 = {
    "Q": np.eye(2), "R": np.array([[0.01]]), "stages": 5, "horizon": 10,
    "initial_error": 0.5, "start": (-3.0, -8.0),
    "betas": (0.70, 0.82, 0.86, 0.96, 0.96),
    "K": ((-0.4, -1.0),),
    "region_sizes": (8.2 / 3, 7.1 / 3, 3.9 / 3, 3.7 / 3, 2.1 / 3),
}

#: The optimum of case_1_1_search(): 142 evaluations, 129 s; 53 of the 100 probe starts
#: feasible (docs/theory.md's design: 51), start margin 0.049 at (-3, -8).
CASE_1_1_SEARCHED = dict(
    CASE_1_1, betas=(1.0, 1.0, 1.0, 0.5, 0.7),
    K=((-0.42208244038545345, -0.82184641351826),),
    region_sizes=(3.528, 2.061675, 1.46965, 1.02027625, 0.644385))

#: Case 1.1 single-stage baseline (Mayne et al. 2006), searched for the largest count of
#: feasible starts on the probe grid of case_1_1_baseline_search.
#: case_1_1_baseline_search(): 37 evaluations, 28 s; 42 of the 100 probe starts feasible
#: (proposed design: 53); (-3, -8) is not a feasible start of the baseline.
CASE_1_1_BASELINE = {
    "betas": (0.5,), "K": ((-0.5791708711217625, -0.9664561102044058),),
    "region_sizes": (1.5876,),
}

#: Case 1.2 design attempt (see case_1_2_tubes): the initial error box is W's (0.01), the gains
#: the ones that tighten least in the stationary analysis of docs/tubes.md (L = Abar, the
#: -dlqr gain with R = 0.01), and the regions tiny (the mismatch is not what fails).
CASE_1_2 = {
    "Q": np.eye(2), "R": np.array([[0.01]]), "stages": 5, "horizon": 10,
    "initial_error": (0.01, 0.01), "start": (-0.3, -1.0),
    "betas": (1.0, 1.0, 1.0, 1.0, 1.0), "K": ((9.62578862, 0.1895204),),
    "region_sizes": (0.01, 0.01, 0.01, 0.01, 0.01),
}


def case_1_1_system() -> LPVSystem:
    """The uncertain system of case 1.1 (report eq. 4.1), vertices lam = 0.9 and 1.1."""
    A = [np.array([[1.0, 1.0], [0.0, lam]]) for lam in (0.9, 1.1)]
    return LPVSystem(A, np.array([[1.0], [1.0]]), np.eye(2),
                     X=Polytope.box([-50.0, -50.0], [3.0, 3.0]),
                     U=Polytope.box([-3.0], [3.0]),
                     W=Polytope.box([-0.1, -0.1], [0.1, 0.1]),
                     V=Polytope.box([-0.01, -0.01], [0.01, 0.01]), nominal=[0.5, 0.5])


def _box(h) -> Polytope:
    h = np.broadcast_to(np.asarray(h, dtype=float), (2,))
    return Polytope.box(-h, h)


def _tubes(system: LPVSystem, p: dict, stages: int) -> TubeSequence:
    L_ref = observer_reference_gain(system)
    return design_tubes(system, p.get("Q", CASE_1_1["Q"]), p.get("R", CASE_1_1["R"]), stages,
                        _box(p.get("initial_error", CASE_1_1["initial_error"])),
                        observer_gains=[b * L_ref for b in p["betas"]],
                        feedback_gains=np.array(p["K"]), region_sizes=p["region_sizes"],
                        horizon=p.get("horizon", CASE_1_1["horizon"]))


def case_1_1_tubes() -> TubeSequence:
    """The certified 5-stage design of case 1.1 (initial error box 0.5, Q = I, R = 0.01,
    horizon 10 in mind); xhat0 = (-3, -8) is a feasible start of stage 1."""
    return _tubes(case_1_1_system(), CASE_1_1, CASE_1_1["stages"])


def case_1_1_baseline_tubes() -> TubeSequence:
    """The single-stage baseline (Mayne et al. 2006) of case 1.1: constant L, K, one region."""
    p = dict(CASE_1_1, **CASE_1_1_BASELINE)
    return _tubes(case_1_1_system(), p, 1)


def case_1_1_probes() -> np.ndarray:
    """The probe grid of the searches: 10 x 10 estimates in [-12, 3] x [-12, 3]."""
    g = np.linspace(-12.0, 3.0, 10)
    return np.array([[a, b] for a in g for b in g])


def case_1_1_search(**options) -> TubeSequence:
    """Re-run the search that gave CASE_1_1_SEARCHED (start (-3, -8) feasible, then the most
    feasible probe starts, 2 sweeps); takes about two minutes."""
    p = CASE_1_1
    options.setdefault("sweeps", 2)
    return search_design(case_1_1_system(), p["Q"], p["R"], p["stages"],
                         _box(p["initial_error"]), horizon=p["horizon"], start=p["start"],
                         probes=case_1_1_probes(), **options)


def case_1_1_baseline_search(**options) -> TubeSequence:
    """Re-run the baseline search (most feasible probe starts with one stage)."""
    p = CASE_1_1
    options.setdefault("sweeps", 2)
    return search_design(case_1_1_system(), p["Q"], p["R"], 1, _box(p["initial_error"]),
                         horizon=p["horizon"], probes=case_1_1_probes(), **options)


# ---------------------------------------------------------------------------- case 1.2: CSTR
def cstr_parameter_box() -> ParameterBox:
    """alpha = k0/1e9 and beta = -dH/1e7, each in [1, 5] (report: k0 = 3e9, -dH = 3e7)."""
    return ParameterBox([1.0, 1.0], [5.0, 5.0])


def _cstr_matrices(theta: np.ndarray):
    a, b = float(theta[0]), float(theta[1])
    ab = a * b
    A = np.array([[0.85 - 0.0986 * a, -0.0014 * a], [0.9864 * ab, 0.0487 + 0.01403 * ab]])
    return A, np.array([[0.0], [-0.912]]), np.eye(2)


def case_1_2_system() -> LPVSystem:
    """The CSTR design model of case 1.2 (Euler, 0.15 min), four vertices of (alpha, beta)."""
    inf = np.inf
    X = Polytope(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([0.08, 1.0]))
    del inf
    return LPVSystem.from_parameter_box(_cstr_matrices, cstr_parameter_box(), X=X,
                                        U=Polytope.box([-0.5], [0.5]),
                                        W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                                        V=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                                        nominal_parameter=[3.0, 3.0])


#: A *reduced* case 1.2 that can be certified (NOT the report's case): |w|, |v| <= 0.001
#: (ten times smaller), initial error box 0.001, start (-0.03, -0.1) (ten times closer).
#: Found by search_design(start=(-0.03, -0.1), sweeps=1): 75 evaluations, 35 s, start margin
#: 0.0098. From (-0.3, -1) the same search ends at margin -0.98 (infeasible), from
#: (-0.1, -0.3) at -0.075.
CASE_1_2_REDUCED = {
    "Q": np.eye(2), "R": np.array([[0.01]]), "stages": 5, "horizon": 10,
    "initial_error": (0.001, 0.001), "start": (-0.03, -0.1), "noise": 0.001,
    "betas": (0.7, 0.76, 0.82, 0.89, 0.95), "K": ((9.625788621958442, 0.1895203961540764),),
    "region_sizes": (0.496125, 0.409303125, 0.32248125, 0.235659375, 0.1488375),
}


def case_1_2_reduced_system() -> LPVSystem:
    """case_1_2_system() with |w|, |v| <= CASE_1_2_REDUCED["noise"] (not the report's)."""
    s = case_1_2_system()
    e = CASE_1_2_REDUCED["noise"]
    return LPVSystem(list(s.A), list(s.B), list(s.C), X=s.X, U=s.U,
                     W=Polytope.box([-e, -e], [e, e]), V=Polytope.box([-e, -e], [e, e]),
                     nominal=s.nominal_weights)


def case_1_2_reduced_tubes() -> TubeSequence:
    """A certified CSTR design for the reduced noise of CASE_1_2_REDUCED (start
    (-0.03, -0.1) feasible); offered because the report's case 1.2 cannot be certified."""
    return _tubes(case_1_2_reduced_system(), CASE_1_2_REDUCED, CASE_1_2_REDUCED["stages"])


def case_1_2_tubes() -> TubeSequence:
    """The case 1.2 design from CASE_1_2: **raises InfeasibleDesignError**.

    With the report's |w|, |v| <= 0.01 the stationary tubes alone exceed x2 <= 1 (T1), for
    every region size and every gain tried (docs/tubes.md, "Case 1.2"); no certified design
    exists in this reading, so none is returned.  The error carries condition "T1".
    """
    return _tubes(case_1_2_system(), CASE_1_2, CASE_1_2["stages"])


def case_1_2_search(**options) -> TubeSequence:
    """Re-run the case 1.2 search aimed at the start (-0.3, -1)."""
    p = CASE_1_2
    return search_design(case_1_2_system(), p["Q"], p["R"], p["stages"],
                         _box(p["initial_error"]), horizon=p["horizon"], start=p["start"],
                         **options)


# ------------------------------------------------------------- case 3: fluidized-bed pilot plant
#: Case 3 (report sec. 4 (3), Table 3.1) design parameters.  The tube controller acts on top of
#: the equilibrium feedforward u_ff(theta) of tubempc.plants.bed_feedforward (theta is known
#: from the measured scheduling weights, docs/theory.md); W = inlet disturbance through B_j + the
#: proven bound (interval arithmetic, tubempc.plants.bed_enclosure) of the feedforward residual
#: rho over the design box below, which is also the
#: design state constraint X (so the theorem's x_k in X keeps the plant where the bound holds).
#: U is a design choice inside the physical inlet range less the feedforward's span
#: ([-8.9, 7.5] K): |u| <= 12 K keeps T_in in [25, 90] C and the residual small.
#: Gains: L = [0, 0.8]' (the LMI reference gain of the search, ~0.11, leaves St ~ +-16 K in T),
#: K = -dlqr(Abar, Bbar, Q, R) (the search's most aggressive candidate, s = 0), one region
#: r = 0.3 of the design box.  Found by a grid over (L_2, K candidate, r) on this machine.
CASE_3 = {
    "Q": np.diag([0.01, 1.0]), "R": np.array([[0.1]]), "horizon": 10, "stages": 1,
    "x_box": (2.0, 6.0), "u_box": 12.0, "initial_error": (0.5, 0.2), "start": (0.0, -3.0),
    "inlet_K": 0.2, "noise_K": 0.1,
    "L": ((0.0,), (0.8,)), "region_sizes": (0.3,),
}

#: The report's variants of case 3.3 / 3.4 ("+-2 % of the nominal value"), read in degrees
#: Celsius: 2 % of 70 C (bed temperature) and of 52.1 C (nominal inlet air temperature).
CASE_3_NOISE_2PCT_K: float = 0.02 * 70.0
CASE_3_INLET_2PCT_K: float = 0.02 * (325.2486 - 273.15)

#: Certified variant for case 3.4's +-2 % inlet disturbance: the same gains, a smaller region
#: (r = 0.2). With the sampled residual bound (before issue 14) r = 0.15 certified and held the
#: start; the proven bound is smaller (T upper 0.254 K against 0.410), so the stationary tube
#: Sb_1 = Sb_N shrank and (0, -3) left the stage-1 domain at r = 0.15; r = 0.2, 0.25, 0.3 all
#: certify and hold the start (set-point bounds 3.30, 3.35, 3.41 K).
#: For the +-2 % noise of case 3.3 (1.4 K) no point of that grid (L_2 in 0.2..0.8,
#: K = -dlqr(Q, R), r in {0.15, 0.3}, design boxes |T - 70 C| <= 6, 9, 12 K with
#: |u| <= 12, 12, 15 K) certifies: T1 fails (Xbar_1 empty) or R_N ∩ (X ⊖ St_N) is
#: empty: the noise enters both tubes through L.
CASE_3_INLET_2PCT = {"inlet_K": CASE_3_INLET_2PCT_K, "region_sizes": (0.2,)}

__all__ += ["CASE_3", "CASE_3_NOISE_2PCT_K", "CASE_3_INLET_2PCT_K", "CASE_3_INLET_2PCT",
            "case_3_model",
            "case_3_system", "case_3_tubes"]


def case_3_model():
    """The fluidized-bed LPV design model (tubempc.plants.bed_design_model, 60 s)."""
    from tubempc.plants import bed_design_model

    return bed_design_model()


def case_3_system(noise_K: float | None = None, inlet_K: float | None = None, model=None, *,
                  x_box=None, u_box=None) -> LPVSystem:
    """The case-3 design system: vertices of the bed model at 60 s, C = [0 1], X the design
    box of CASE_3, |u| <= CASE_3["u_box"], W = B_j [-inlet_K, inlet_K] + the proven residual
    bound of the feedforward loop over X x U (plus the inlet range), V = [-noise_K, noise_K]."""
    from tubempc.plants.bed_feedforward import feedforward_residual_bound

    m = case_3_model() if model is None else model
    noise_K = CASE_3["noise_K"] if noise_K is None else float(noise_K)
    inlet_K = CASE_3["inlet_K"] if inlet_K is None else float(inlet_K)
    xb = np.asarray(CASE_3["x_box"] if x_box is None else x_box, dtype=float)
    ub = float(CASE_3["u_box"] if u_box is None else u_box)
    res = feedforward_residual_bound(m, -xb, xb, [-ub - inlet_K], [ub + inlet_K])
    w_in = np.max(np.abs(m.B[:, :, 0]), axis=0) * inlet_K
    return LPVSystem(list(m.A), list(m.B), list(m.C), X=Polytope.box(-xb, xb),
                     U=Polytope.box([-ub], [ub]),
                     W=Polytope.box(res.lb - w_in, res.ub + w_in),
                     V=Polytope.box([-noise_K], [noise_K]),
                     nominal=m.box.weights(m.box.centre))


def case_3_tubes(system: LPVSystem | None = None, **overrides) -> TubeSequence:
    """The certified case-3 tube design of CASE_3 (entries replaced by ``overrides``) on
    ``system`` (default case_3_system())."""
    from tubempc.synthesis import dlqr

    p = dict(CASE_3, **overrides)
    s = case_3_system() if system is None else system
    return design_tubes(s, p["Q"], p["R"], p["stages"], _box(p["initial_error"]),
                        observer_gains=[np.array(p["L"])] * p["stages"],
                        feedback_gains=-dlqr(s.A_nominal, s.B_nominal, p["Q"], p["R"])[0],
                        region_sizes=p["region_sizes"], horizon=p["horizon"])


# ------------------------------------------------- case 1.2: certified variant on the ZOH model
#: Case 1.2 as it can be certified (NOT the report's parameter box): the design model is the
#: exact-ZOH corner models (tubempc.plants.cstr_zoh_vertices) of a *narrower* box alpha, beta in
#: [2.7, 3.3] (+-10 % about the report's 3, 3; the report's is [1, 5]); W = the report's
#: |w| <= 0.01 plus the proven bound of the design model's error against the exact ZOH plant
#: at the true (alpha, beta) over X x U (cstr_euler_error_bound(design="zoh")); V, U, the start
#: (-0.3, -1) and the initial error box (0.01) are the report's; X = the report's X bounded
#: below (x1 >= -0.4, x2 >= -3) so that the error bound's region is the certified one.
#: Found by search_design(start=(-0.3, -1), sweeps=1, region_shape=X): 83 evaluations, 26 s,
#: start margin 0.0148.  Half-width 0.1 certified too but missed the start (margin -0.56).
CASE_1_2_ZOH = {
    "Q": np.eye(2), "R": np.array([[0.01]]), "stages": 5, "horizon": 10,
    "initial_error": (0.01, 0.01), "start": (-0.3, -1.0), "noise": 0.01,
    "alpha_beta": ((2.7, 3.3), (2.7, 3.3)), "x_lb": (-0.4, -3.0), "x_ub": (0.08, 1.0),
    "error_grid_points": 41,
    "betas": (0.4, 1.0, 1.0, 1.0, 0.8), "K": ((2.8013312525223677, 0.20913327267717702),),
    "region_sizes": (0.7874999999999999, 0.5246226562499998, 0.48628124999999994,
                     0.317953125, 0.20081249999999995),
}


def case_1_2_zoh_system(p: dict | None = None) -> LPVSystem:
    """The certified case-1.2 variant's design system (CASE_1_2_ZOH, see its notes)."""
    from tubempc.plants import cstr_euler_error_bound, cstr_lpv_system
    from tubempc.plants import cstr_parameter_box as plant_box

    p = CASE_1_2_ZOH if p is None else p
    box = plant_box(*p["alpha_beta"])
    xl, xu = np.asarray(p["x_lb"], dtype=float), np.asarray(p["x_ub"], dtype=float)
    u_lb, u_ub = cstr_lpv_system().U.bounding_box()
    err = cstr_euler_error_bound(xl, xu, u_lb, u_ub, box=box, design="zoh",
                                 grid_points=p["error_grid_points"])
    s = cstr_lpv_system(box=box, design="zoh")
    e = float(p["noise"])
    W = Polytope.box(err.lb - e, err.ub + e)  # box + box: the bounds add
    return LPVSystem(list(s.A), list(s.B), list(s.C), X=Polytope.box(xl, xu), U=s.U, W=W,
                     V=Polytope.box([-e, -e], [e, e]), nominal=s.nominal_weights)


def case_1_2_zoh_tubes(system: LPVSystem | None = None) -> TubeSequence:
    """The certified 5-stage tubes of CASE_1_2_ZOH; (-0.3, -1) is a feasible start."""
    p = CASE_1_2_ZOH
    s = case_1_2_zoh_system() if system is None else system
    return design_tubes(s, p["Q"], p["R"], p["stages"], _box(p["initial_error"]),
                        observer_gains=[b * observer_reference_gain(s) for b in p["betas"]],
                        feedback_gains=np.array(p["K"]), region_sizes=p["region_sizes"],
                        region_shape=s.X, horizon=p["horizon"])


__all__ += ["CASE_1_2_ZOH", "case_1_2_zoh_system", "case_1_2_zoh_tubes"]


# ------------------------------------------------ case 1.2: scheduled tubes (tubempc.scheduled)
#: Case 1.2 with the scheduled family (docs/theory.md, "Scheduled tubes") on the report's own
#: setting and box: Euler design model, alpha, beta in [1, 5], |w|, |v| <= 0.01, |u| <= 0.5,
#: initial error box 0.01, start (-0.3, -1). Observer gains per vertex
#: L_j = [[g_j a11_j, 0], [0, 0]] (a11_j the (1, 1) entry of A_j): an x1 correction only, and a
#: small one, because A_21 = 0.9864 alpha beta (up to 24.7) amplifies the x1 measurement noise
#: into x2; g_j = 0 at the two alpha = 5 vertices (vertex order (1, 1), (5, 1), (1, 5), (5, 5)).
#: Found by a coordinate search on the start's depth in D_1 (from the uniform g = 0.05 of the
#: widest box below); L = 0 everywhere fails F0 (D_N excludes the origin). Eight transient
#: estimation tubes (St_1 = X0_err growing to St) enlarge D_1. X is bounded for the set
#: computations by state_bounds (x1 >= -1, x2 >= -60: far outside every set found).
#: With one uniform g = 0.05 (CASE_1_2_SCHEDULED_UNIFORM) the widest box with the start
#: feasible is [1.0115355, 4.9884645] (bisection, `python -m tubempc.cases.case_1_2`).
CASE_1_2_SCHEDULED = {
    "Q": np.eye(2), "R": np.array([[0.01]]), "initial_error": (0.01, 0.01),
    "start": (-0.3, -1.0), "noise": 0.01, "horizon": 0, "transient": 8,
    "alpha_beta": ((1.0, 5.0), (1.0, 5.0)),
    "observer_scales": ((0.0765, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0),
                        (0.0315, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
    "state_bounds": ((-1.0, -60.0), (1.0, 2.0)),
}
#: The uniform-gain variant: g11 = 0.05 at every vertex (0.03 loses the origin from D_N; 0.08,
#: 0.1, 0.12, 0.15 give narrower boxes), certified with the start feasible on the box below.
CASE_1_2_SCHEDULED_UNIFORM = dict(
    CASE_1_2_SCHEDULED, observer_scales=(0.05, 0.0, 0.0, 0.0),
    alpha_beta=((1.011536, 4.988464), (1.011536, 4.988464)))


def case_1_2_box_system(lower: float, upper: float, noise: float = 0.01) -> LPVSystem:
    """The CSTR Euler design model of case_1_2_system over alpha, beta in [lower, upper]."""
    X = Polytope(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([0.08, 1.0]))
    e = float(noise)
    return LPVSystem.from_parameter_box(
        _cstr_matrices, ParameterBox([lower, lower], [upper, upper]), X=X,
        U=Polytope.box([-0.5], [0.5]), W=Polytope.box([-e, -e], [e, e]),
        V=Polytope.box([-e, -e], [e, e]),
        nominal_parameter=[0.5 * (lower + upper)] * 2)


def scheduled_observer_gains(system: LPVSystem, scales) -> np.ndarray:
    """L_j = [[g11 a11_j, g12], [g21 a21_j, g22 a22_j]] for every vertex A_j = (a_kl);
    ``scales`` is one (g11, g12, g21, g22) for all vertices or one per vertex (J, 4)."""
    A = np.asarray(system.A, dtype=float)
    g = np.broadcast_to(np.atleast_2d(np.asarray(scales, dtype=float)), (A.shape[0], 4))
    return np.array([[[g[j, 0] * Aj[0, 0], g[j, 1]], [g[j, 2] * Aj[1, 0], g[j, 3] * Aj[1, 1]]]
                     for j, Aj in enumerate(A)])


def case_1_2_scheduled_design(lower: float | None = None, upper: float | None = None,
                              scales=None, transient: int | None = None):
    """The scheduled case-1.2 design of CASE_1_2_SCHEDULED (box and gains replaceable);
    raises InfeasibleDesignError where no certified design exists with these gains."""
    from tubempc.scheduled import ScheduledTubeMPC

    p = CASE_1_2_SCHEDULED
    lo = p["alpha_beta"][0][0] if lower is None else float(lower)
    hi = p["alpha_beta"][0][1] if upper is None else float(upper)
    system = case_1_2_box_system(lo, hi, p["noise"])
    lb, ub = p["state_bounds"]
    return ScheduledTubeMPC.design(
        system, p["Q"], p["R"], _box(p["initial_error"]),
        observer_gains=scheduled_observer_gains(
            system, p["observer_scales"] if scales is None else scales),
        state_bounds=Polytope.box(lb, ub), horizon=p["horizon"],
        transient=p["transient"] if transient is None else int(transient))


__all__ += ["CASE_1_2_SCHEDULED", "CASE_1_2_SCHEDULED_UNIFORM", "case_1_2_box_system",
            "scheduled_observer_gains",
            "case_1_2_scheduled_design"]


#: Case 1.1 with the scheduled family: L_j = 0.9 A_j (vertex lam = 0.9, 1.1), eight transient
#: estimation tubes shrinking from the initial error box 0.5 to the stationary St
#: (+-0.145 x +-0.124), D_9 the maximal robust control invariant set inside X ⊖ St. Same X, U,
#: W, V, Q, R and initial error as CASE_1_1; betas 0.5 and 0.7 (4 or 8 transient stages) fail
#: E1 at the hand-over to St, 0.9 with 4 stages fails it by 1.4e-4.
CASE_1_1_SCHEDULED = {"beta": 0.9, "transient": 8}


def case_1_1_scheduled_design():
    """The scheduled design of case 1.1 (CASE_1_1_SCHEDULED); (-3, -8) is a feasible start."""
    from tubempc.scheduled import ScheduledTubeMPC

    s = case_1_1_system()
    p = CASE_1_1_SCHEDULED
    return ScheduledTubeMPC.design(
        s, CASE_1_1["Q"], CASE_1_1["R"], _box(CASE_1_1["initial_error"]),
        observer_gains=np.array([p["beta"] * np.asarray(A) for A in s.A]),
        transient=p["transient"])


__all__ += ["CASE_1_1_SCHEDULED", "case_1_1_scheduled_design"]


# ----------------------------------- case 1.2: scheduled tubes in the exact-ZOH reading
#: Case 1.2 with the scheduled family when the plant is the exact ZOH model (the CSTR sampled
#: at 0.15 min), not the report's Euler model. The design model is the exact-ZOH corner models
#: A_j = Ad(theta_j) with one common input matrix Bbar (the entrywise mid-range of the corner
#: Bd_j: the family needs B constant), and W is the report's |w| <= 0.01 plus two proven
#: bounds over X x U: the bilinear-interpolation error of the corner models against the plant
#: (:func:`tubempc.plants.cstr_euler_error_bound`, design="zoh": grid plus a rigorous
#: Lipschitz margin) and (sum_j lam_j Bd_j - Bbar) u, linear in lam and u, so its extremes sit
#: at vertex pairs: conv_j((Bd_j - Bbar) U), exact (`with_common_input`). X is the report's X
#: bounded below (x1 >= -0.4, x2 >= -3) as in CASE_1_2_ZOH: the region the bound holds on, and
#: the certificate keeps x in it (T1-X). Gains L_j = [[g a11_j, 0], [0, 0]] with g = 0.25
#: (g = 0.1, 0.25 and 0.4 give the same start depth at [1.75, 4.25]; 0.4 empties the invariant
#: set at [1.5, 4.5]); eight transient estimation tubes. The interpolation bound uses 201 grid
#: points per parameter: its Lipschitz margin shrinks like 1/grid (0.197 K on x2 with 41 points,
#: 0.039 K with 201, at [1.975, 4.025]^2), and W with it.
#: ``alpha_beta``: the widest box about (3, 3) with the start feasible lies between lower ends
#: 1.8555 (start outside D_1 by 5.9e-4) and 1.8625 (inside by 5.8e-4), by bisection
#: (`python -m tubempc.cases.case_1_2`). The maximal RCI set of the reading itself (corner
#: models with B varying, W = noise + interpolation bound; state feedback, any controller)
#: holds the start only from lower end 1.7816 on (not at 1.7782) and is empty on [1, 5]
#: (:func:`tubempc.cases.case_1_2.zoh_limits`, case_1_2_zoh_reading_system).
CASE_1_2_SCHEDULED_ZOH = {
    "Q": np.eye(2), "R": np.array([[0.01]]), "initial_error": (0.01, 0.01),
    "start": (-0.3, -1.0), "noise": 0.01, "horizon": 0, "transient": 8,
    "alpha_beta": ((1.8625, 4.1375), (1.8625, 4.1375)),
    "observer_scales": (0.25, 0.0, 0.0, 0.0),
    "x_lb": (-0.4, -3.0), "x_ub": (0.08, 1.0), "error_grid_points": 201,
}


def case_1_2_scheduled_zoh_system(lower: float, upper: float, p: dict | None = None
                                  ) -> LPVSystem:
    """The exact-ZOH design model of CASE_1_2_SCHEDULED_ZOH over alpha, beta in
    [lower, upper]: corner matrices Ad_j, the common Bbar, W = noise + the two proven bounds
    (see the notes above CASE_1_2_SCHEDULED_ZOH). With the recorded parameters (``p`` None)
    the result is cached per box: the 201-point bound costs seconds and the system is
    immutable."""
    if p is None:
        return _scheduled_zoh_system_cached(float(lower), float(upper))
    return _scheduled_zoh_system(lower, upper, p)


@functools.lru_cache(maxsize=16)
def _scheduled_zoh_system_cached(lower: float, upper: float) -> LPVSystem:
    return _scheduled_zoh_system(lower, upper, CASE_1_2_SCHEDULED_ZOH)


def case_1_2_zoh_reading_system(lower: float, upper: float) -> LPVSystem:
    """The exact-ZOH reading itself over alpha, beta in [lower, upper]: the corner models
    (Ad_j, Bd_j) with B varying, W = noise + the proven interpolation bound over X x U
    (CASE_1_2_SCHEDULED_ZOH's X, noise and grid). Every controller of this reading, whatever
    its family, must keep x in X for this system: its maximal RCI set bounds them all
    (:func:`tubempc.cases.case_1_2.zoh_limits`). Cached per box (immutable)."""
    return _zoh_reading_cached(float(lower), float(upper))


@functools.lru_cache(maxsize=16)
def _zoh_reading_cached(lower: float, upper: float) -> LPVSystem:
    return _zoh_reading(lower, upper, CASE_1_2_SCHEDULED_ZOH)[0]


def _zoh_reading(lower: float, upper: float, p: dict) -> tuple[LPVSystem, Polytope]:
    """(the reading's system with B varying, the noise-plus-interpolation box W)."""
    from tubempc.plants import cstr_euler_error_bound, cstr_lpv_system
    from tubempc.plants import cstr_parameter_box as plant_box

    box = plant_box((float(lower), float(upper)), (float(lower), float(upper)))
    s = cstr_lpv_system(box=box, design="zoh")
    u_lb, u_ub = s.U.bounding_box()
    xl, xu = np.asarray(p["x_lb"], dtype=float), np.asarray(p["x_ub"], dtype=float)
    err = cstr_euler_error_bound(xl, xu, u_lb, u_ub, box=box, design="zoh",
                                 grid_points=p["error_grid_points"])
    e = float(p["noise"])
    W = Polytope.box(err.lb - e, err.ub + e)  # box + box: the bounds add
    return LPVSystem(list(s.A), list(s.B), list(s.C), X=Polytope.box(xl, xu), U=s.U, W=W,
                     V=Polytope.box([-e, -e], [e, e]), nominal=s.nominal_weights), W


def _scheduled_zoh_system(lower: float, upper: float, p: dict) -> LPVSystem:
    from tubempc.scheduled import with_common_input

    # Bbar the entrywise mid-range of the Bd_j, W ⊕ conv_j((Bd_j - Bbar) U): exact
    return with_common_input(_zoh_reading(lower, upper, p)[0])


def case_1_2_scheduled_zoh_design(lower: float | None = None, upper: float | None = None,
                                  scales=None):
    """The scheduled exact-ZOH design of CASE_1_2_SCHEDULED_ZOH (box and gains replaceable);
    raises InfeasibleDesignError where no certified design exists with these gains."""
    from tubempc.scheduled import ScheduledTubeMPC

    p = CASE_1_2_SCHEDULED_ZOH
    lo = p["alpha_beta"][0][0] if lower is None else float(lower)
    hi = p["alpha_beta"][0][1] if upper is None else float(upper)
    system = case_1_2_scheduled_zoh_system(lo, hi)
    return ScheduledTubeMPC.design(
        system, p["Q"], p["R"], _box(p["initial_error"]),
        observer_gains=scheduled_observer_gains(
            system, p["observer_scales"] if scales is None else scales),
        horizon=p["horizon"], transient=p["transient"])


__all__ += ["CASE_1_2_SCHEDULED_ZOH", "case_1_2_scheduled_zoh_system",
            "case_1_2_scheduled_zoh_design", "case_1_2_zoh_reading_system"]
