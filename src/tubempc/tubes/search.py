"""Synthesis of the stage parameters (gains, region sizes) that decides, then optimises.

docs/theory.md's conditions are kept as they are; this module only chooses the free parameters of
:func:`.design.build_tubes` (docs/tubes.md, "Synthesis"):

* **observer sequences**: the steady-state Kalman gain of the noise boxes
  (:func:`tubempc.synthesis.kalman_observer_gain`), constant; then L_i = beta_i L_ref with
  growing beta_i (small gains early, while St_i is large: L_i St_i feeds straight into
  Sb_{i+1}; the report's Fig. 4.2) for the Kalman gain and for the dead-beat-like L_ref of
  :func:`observer_reference_gain`;
* **feedback gains**: K from -dlqr(Abar, Bbar, Q, R 10^s), s = 0..4, and the min-norm robust
  LMI gain (:func:`feedback_candidates`);
* **regions**: R_i = r_i R(1) (:func:`.design.default_region_shape`) on a funnel profile
  r_i = s p_i, p linear from 1 to rho.

Feasibility is monotone in the region scale s (smaller regions shrink the mismatch, hence every
later tube), so for each candidate the largest certified scale s_max is found by halving and
then bisection on a log scale, a handful of builds; the domain merit is compared at a few
fractions of s_max, and for the winning candidate refined by a short golden-section search
on log s. The merit, lexicographic:

1. with ``starts``: the smallest :func:`.feasibility.start_margin` over the starts, while it is
   negative (every start must become feasible);
2. then the domain of attraction: the number of feasible ``probes`` if given, else the inner
   volume of :func:`.domain.inner_domain_volume` (a lower bound of the domain's measure from
   one LP per direction).

Candidates are screened in this order: every K with the first observer sequence and rho = 0.3;
the other observer sequences and profiles rho in {0.6, 0.15} with the best K; then ``sweeps``
rounds of coordinate refinement of single r_i (factors 0.8, 1.25) and of the observer schedule.
No randomness is used. When no candidate certifies, the error names the condition, stage,
vertex and margin of the failure at the smallest regions tried, and ``feasible_scale``: the
largest factor on W and V for which this synthesis certifies (bisection).

Independent candidate searches can be spread over a Dask cluster (``mapper``: a function with
the signature of the builtin ``map``, e.g. ``lambda f, xs: client.gather(client.map(f, xs))``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from tubempc._validation import as_matrix, as_vector
from tubempc.errors import (
    DimensionError,
    InfeasibleDesignError,
    NotConvergedError,
    SolverError,
    UnboundedSetError,
)
from tubempc.sets import Polytope
from tubempc.synthesis import (
    dlqr,
    kalman_observer_gain,
    robust_feedback_gain,
    robust_observer_gain,
)
from tubempc.tolerances import CERTIFICATE_MARGIN, SEARCH_IMPROVEMENT_TOL
from tubempc.tubes._search_diagnosis import _Failure, _failure_of, _no_design
from tubempc.tubes.design import (
    Gains,
    Template,
    _gain_list,
    _regions_from,
    build_tubes,
    check_certificate,
    default_region_shape,
)
from tubempc.tubes.domain import inner_domain_volume
from tubempc.tubes.feasibility import start_margin
from tubempc.tubes.sequence import TubeSequence, certify_sequence

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.systems import LPVSystem

__all__ = ["search_design", "design_baseline_tubes", "observer_reference_gain",
           "feedback_candidates", "observer_candidates"]

_DEFAULT_HORIZON = 10
#: funnel profiles rho (r_N / r_1) tried; the first is the screening profile.
_PROFILES = (0.3, 0.6, 0.15)
#: region scales: the largest tried where X is unbounded in a region direction, and the
#: halvings below the largest useful scale before giving up.
_UNBOUNDED_SCALE = 64.0
_HALVINGS = 10
#: bisection steps on log2(s) once a feasible and an infeasible scale bracket s_max.
_BISECTION_STEPS = 2
#: scales (fractions of s_max) whose merit a screening compares.
_SCREEN_FACTORS = (1.0, 0.7, 0.45)
#: golden-section steps of the final merit search over log s.
_GOLDEN_STEPS = 3
#: refinement factors of single region sizes and steps of the observer schedule.
_R_FACTORS = (0.8, 1.25)
_BETA_STEPS = (-0.1, 0.1)
#: weight of the margin tie-breakers against one probe
_TIE_WEIGHT = 1e-2
#: offset that ranks every design whose starts are feasible above every one whose are not
_LEX = 1e6
#: feedback gains the diagnosis tries at each noise scale (those that came closest).


def observer_reference_gain(system: LPVSystem) -> np.ndarray:
    """L_ref: Abar C^+ if C_nominal has full column rank (then Abar - L_ref Cbar = 0), else
    the min-norm robust LMI observer gain at rate 0.9 (eq. 3.4)."""
    Cb = system.C_nominal
    if np.linalg.matrix_rank(Cb) == system.nx:
        return system.A_nominal @ np.linalg.pinv(Cb)
    return np.array(robust_observer_gain(system, rate=0.9).gain)


def feedback_candidates(system: LPVSystem, Q: ArrayLike, R: ArrayLike) -> list[np.ndarray]:
    """-dlqr(Abar, Bbar, Q, R 10^s) for s = 0..4, then the min-norm robust LMI gain."""
    Rm = np.atleast_2d(np.asarray(R, dtype=float))
    out = [-dlqr(system.A_nominal, system.B_nominal, Q, Rm * 10.0 ** s)[0] for s in range(5)]
    try:
        out.append(np.array(robust_feedback_gain(system, rate=0.95).gain))
    except InfeasibleDesignError:
        pass
    return out


def _schedule(N: int, lo: float, hi: float) -> list[float]:
    return [float(b) for b in np.round(np.linspace(lo, hi, N), 4)] if N > 1 else [hi]


def observer_candidates(system: LPVSystem, N: int
                        ) -> list[tuple[str, list[float], np.ndarray]]:
    """(label, betas, L_ref) triples: L_i = betas[i] L_ref (module notes)."""
    out = []
    try:
        Lk = kalman_observer_gain(system)
        # the constant Kalman gain first: the screening of the feedback gains uses it
        out += [("kalman-constant", [1.0] * N, Lk), ("kalman", _schedule(N, 0.7, 1.0), Lk)]
    except (np.linalg.LinAlgError, ValueError):
        pass
    try:
        out.append(("reference", _schedule(N, 0.7, 0.95), observer_reference_gain(system)))
    except InfeasibleDesignError:
        if not out:  # no reference and no Kalman gain: nothing to start from
            raise
    return out


class _Evaluator:
    """Builds and scores parameter points, with a cache (points are revisited)."""

    def __init__(self, system, Q, R, X0, N, shape, Sb1, horizon, template, starts, probes):
        self.s, self.Q, self.R, self.X0, self.N = system, Q, R, X0, N
        self.shape, self.Sb1, self.horizon, self.template = shape, Sb1, horizon, template
        self.starts, self.probes = starts, probes
        self.cache: dict = {}
        self.failures: dict = {}

    @property
    def hz(self) -> int:
        return self.horizon or _DEFAULT_HORIZON

    def build(self, Ls, K, regs) -> TubeSequence:
        return build_tubes(self.s, self.Q, self.R, self.X0, Ls, K, regs,
                           initial_control_error=self.Sb1, horizon=self.horizon,
                           template=self.template, check_lmi=False)

    def feasible(self, Ls, K, regs, key) -> TubeSequence | None:
        """The certified sequence at this point, or None (the failure is recorded)."""
        if key in self.cache:
            return self.cache[key][0]
        try:
            seq = self.build(Ls, K, regs)
            bad = [c for c in certify_sequence(seq) if not c.holds(CERTIFICATE_MARGIN)]
            if bad:
                w = min(bad, key=lambda c: c.margin)
                raise InfeasibleDesignError(f"certificate {w.name} fails at stage {w.stage}",
                                            condition=w.name, stage=w.stage, vertex=w.vertex,
                                            margin=w.margin)
        except (InfeasibleDesignError, NotConvergedError, UnboundedSetError, SolverError) as e:
            self.failures[key] = _failure_of(e, self.N)
            self.cache[key] = (None, -np.inf)
            return None
        self.cache[key] = (seq, None)
        return seq

    def merit(self, Ls, K, regs, key) -> float:
        seq = self.feasible(Ls, K, regs, key)
        if seq is None:
            return -np.inf
        val = self.cache[key][1]
        if val is None:
            val = self._score(seq)
            self.cache[key] = (seq, val)
        return val

    def _score(self, seq: TubeSequence) -> float:
        m0 = None
        if self.starts is not None:
            m0 = min(start_margin(seq, self.s, x, self.hz) for x in self.starts)
            if m0 < 0.0:
                return m0 - _LEX
        if self.probes is not None:
            ms = np.array([start_margin(seq, self.s, p, self.hz) for p in self.probes])
            return float(np.sum(ms >= 0.0) + _TIE_WEIGHT * np.mean(np.clip(ms, -1.0, 1.0))
                         + (0.0 if m0 is None else 0.1 * _TIE_WEIGHT * min(m0, 1.0)))
        return inner_domain_volume(seq, self.s, self.hz)


@dataclass
class _Point:
    """One parameter point: observer schedule, K index, profile rho, scale and the sizes."""

    betas: list[float]
    obs: int
    k: int
    sizes: list[float]

    def key(self) -> tuple:
        return (self.obs, tuple(np.round(self.betas, 6)), self.k,
                tuple(np.round(self.sizes, 9)))


class _Search:
    def __init__(self, ev: _Evaluator, obs: list, Ks: list, fixed_L, fixed_regs, progress):
        self.ev, self.obs, self.Ks = ev, obs, Ks
        self.fixed_L, self.fixed_regs, self.progress = fixed_L, fixed_regs, progress
        self.s_hi = _useful_scale(ev.s.X, ev.shape)

    def gains(self, p: _Point) -> list[np.ndarray]:
        if self.fixed_L is not None:
            return self.fixed_L
        L_ref = self.obs[p.obs][2]
        return [b * L_ref for b in p.betas]

    def regions(self, p: _Point) -> list[Polytope]:
        if self.fixed_regs is not None:
            return self.fixed_regs
        return [r * self.ev.shape for r in p.sizes]

    def merit(self, p: _Point) -> float:
        return self.ev.merit(self.gains(p), self.Ks[p.k], self.regions(p), p.key())

    def feasible(self, p: _Point) -> bool:
        return self.ev.feasible(self.gains(p), self.Ks[p.k], self.regions(p), p.key()) \
            is not None

    def say(self, text: str) -> None:
        if self.progress is not None:
            self.progress(text)

    def along(self, obs: int, betas: list[float], k: int, profile: np.ndarray,
              refine: bool = False) -> tuple[float, _Point | None]:
        """Best merit along the scale line s * profile: s_max by halving and bisection, then
        golden-section on log s (module notes)."""
        mk = lambda s: _Point(list(betas), obs, k, [float(s * q) for q in profile])  # noqa: E731
        if self.fixed_regs is not None:
            p = mk(1.0)
            return self.merit(p), p
        s_ok, s_bad = None, None
        s = self.s_hi
        for _ in range(_HALVINGS + 1):
            if self.feasible(mk(s)):
                s_ok = s
                break
            f = self.ev.failures.get(mk(s).key())
            if f is not None and _scale_free(f):
                break  # shrinking the regions does not help this candidate
            s_bad, s = s, 0.5 * s
        if s_ok is None:
            return -np.inf, None
        if s_bad is not None:
            lo, hi = math.log2(s_ok), math.log2(s_bad)
            for _ in range(_BISECTION_STEPS):
                mid = 0.5 * (lo + hi)
                if self.feasible(mk(2.0 ** mid)):
                    lo = mid
                else:
                    hi = mid
            s_ok = 2.0 ** lo
        # the merit is not monotone in s (at s_max the input authority is gone): a few
        # scales below s_max, then (``refine``) golden-section on log s around the best
        cands = [(self.merit(mk(s_ok * f)), s_ok * f) for f in _SCREEN_FACTORS]
        best_val, s_best = max(cands)
        if refine:
            best_val, s_best = self.golden(mk, math.log2(s_best / 2.0),
                                           math.log2(min(2.0 * s_best, s_ok)),
                                           best_val, s_best)
        return best_val, mk(s_best)

    def golden(self, mk: Callable, a: float, b: float, best_val: float,
               s_best: float) -> tuple[float, float]:
        """Golden-section search of the merit over log2 s in [a, b] (best point kept)."""
        g = (math.sqrt(5.0) - 1.0) / 2.0
        c, d = b - g * (b - a), a + g * (b - a)
        fc, fd = self.merit(mk(2.0 ** c)), self.merit(mk(2.0 ** d))
        for _ in range(_GOLDEN_STEPS):
            if fc > fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                fc = self.merit(mk(2.0 ** c))
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                fd = self.merit(mk(2.0 ** d))
        for t, f in ((c, fc), (d, fd)):
            if f > best_val + SEARCH_IMPROVEMENT_TOL:
                best_val, s_best = f, 2.0 ** t
        return best_val, s_best


def _scale_free(f: _Failure) -> bool:
    """Is a failure one that smaller regions cannot remove? The estimation tubes and the gains'
    LMIs do not depend on the regions (a stalled T1 margin is no proof: the region may not
    bind yet at large scales, so those are halved on)."""
    if f.condition in ("E1", "E2", "E0", "LMI-L", "LMI-K", "interior") or (
            f.condition == "build" and "St_" in f.message):
        return True
    return False


def _useful_scale(X: Polytope, shape: Polytope) -> float:
    """The smallest scale s at which s * shape covers X in the shape's directions (a larger
    region adds nothing: Xbar_i lies in X); _UNBOUNDED_SCALE where X is unbounded there."""
    An, bn = shape.normalised
    h = X._support_raw(An) if hasattr(X, "_support_raw") else X.support(An)
    ratios = np.where(np.isfinite(h), np.maximum(h, 0.0) / bn, _UNBOUNDED_SCALE)
    return float(min(max(float(np.max(ratios)), 1.0), _UNBOUNDED_SCALE))


def _profile(N: int, rho: float) -> np.ndarray:
    return np.linspace(1.0, rho, N) if N > 1 else np.ones(1)


def search_design(system: LPVSystem, Q: ArrayLike, R: ArrayLike, stages: int,
                  initial_error: Polytope, *, observer_gains: Gains | None = None,
                  feedback_gains: Gains | None = None, region_sizes: ArrayLike | None = None,
                  regions: Sequence[Polytope] | None = None,
                  region_shape: Polytope | None = None,
                  initial_control_error: Polytope | None = None, horizon: int | None = None,
                  template: Template | None = None, start: ArrayLike | None = None,
                  starts: ArrayLike | None = None, probes: ArrayLike | None = None,
                  sweeps: int = 1,
                  progress: Callable[[str], None] | None = None,
                  mapper: Callable | None = None, diagnose: bool = True,
                  screen_only: bool = False) -> TubeSequence:
    """Choose the missing stage parameters (module notes), then certify.

    Parameters
    ----------
    start, starts : (n,) or (k, n) array_like, optional
        Estimates xhat_0 that must be feasible starts of stage 1 (first objective).
    probes : (k, n) array_like, optional
        Measure the domain as the number of feasible probes instead of its inner volume.
    sweeps : int
        Rounds of coordinate refinement after the candidate screening.
    progress : callable, optional
        Called with one line of text per step of the synthesis.
    mapper : callable, optional
        ``mapper(f, items)`` evaluates the K screening in parallel (e.g. on Dask).
    diagnose : bool
        On failure, find ``feasible_scale`` by bisection on the noise (costs more builds).
    screen_only : bool
        Stop after the screening of the feedback gains (the diagnosis uses it: it asks only
        whether a certified design exists).

    Returns
    -------
    TubeSequence
        Certified; ``parameters`` records the choices (``betas``, ``observer``, ``K``,
        ``region_sizes``, ``merit``, ``evaluations``, ``start_feasible``).

    Raises
    ------
    InfeasibleDesignError
        If no certified design was found: ``condition``, ``stage``, ``vertex``, ``margin`` of
        the failure at the smallest regions tried, and ``feasible_scale``.
    """
    N = int(stages)
    n = system.nx
    shape = default_region_shape(system) if region_shape is None else region_shape
    pts = []
    if start is not None:
        pts.append(as_vector(start, "start", n))
    if starts is not None:
        flat = isinstance(starts, (list, tuple, np.ndarray)) and len(starts) > 0 and \
            all(np.isscalar(v) for v in starts)  # one start given as a flat vector
        pts += list(as_matrix([starts] if flat else starts, "starts", (None, n)))
    st = np.array(pts) if pts else None
    pr = None if probes is None else as_matrix(probes, "probes", (None, n))
    if isinstance(sweeps, bool) or not isinstance(sweeps, (int, np.integer)) or sweeps < 0:
        raise DimensionError(f"sweeps must be an integer >= 0; got {sweeps!r}")
    for name, fn in (("progress", progress), ("mapper", mapper)):
        if fn is not None and not callable(fn):
            raise DimensionError(f"{name} must be callable or None; got {type(fn).__name__}")
    ev = _Evaluator(system, Q, R, initial_error, N, shape, initial_control_error, horizon,
                    template, st, pr)
    fixed_L = None if observer_gains is None else _gain_list(observer_gains, N,
                                                             "observer_gains",
                                                             (n, system.ny))
    if feedback_gains is None:
        Ks = feedback_candidates(system, Q, R)
    elif np.ndim(feedback_gains) == 2:
        Ks = [as_matrix(feedback_gains, "feedback_gains", (system.nu, n))]
    else:
        Ks = [feedback_gains]
    obs = [("given", [1.0] * N, None)] if fixed_L is not None else \
        observer_candidates(system, N)
    fixed_regs = _regions_from(system, N, regions, region_sizes, region_shape)
    search = _Search(ev, obs, Ks, fixed_L, fixed_regs, progress)

    # 1. screening of the feedback gains (independent: may run in parallel)
    prof0 = _profile(N, _PROFILES[0])
    search.say(f"synthesis: screening {len(Ks)} feedback gain(s) x {len(obs)} observer "
               f"schedule(s), {N} stage(s), {n} states")
    results = []
    runs = [(0, k) for k in range(len(Ks))]
    if mapper is not None and len(runs) > 1:
        screened = list(mapper(_ScreenTask(system, Q, R, initial_error, N, shape,
                                           initial_control_error, horizon, template, st, pr,
                                           obs, Ks, fixed_L, fixed_regs, prof0), runs))
    else:
        screened = [search.along(o, obs[o][1], k, prof0) for o, k in runs]
    for (_o, k), (val, p) in zip(runs, screened, strict=True):
        results.append((val, p))
        search.say(f"synthesis: K candidate {k + 1}/{len(Ks)}: "
                   + ("no certified region scale" if p is None else f"merit {val:.4g}"))
    best_val, best = max(results, key=lambda r: r[0])
    # 2. observer schedules and funnel profiles with the best K
    if best is not None and not screen_only:
        for o in range(1, len(obs)):
            val, p = search.along(o, obs[o][1], best.k, prof0)
            search.say(f"synthesis: observer {obs[o][0]}: "
                       + ("not certified" if p is None else f"merit {val:.4g}"))
            if val > best_val + SEARCH_IMPROVEMENT_TOL:
                best_val, best = val, p
        if N > 1 and fixed_regs is None:
            for rho in _PROFILES[1:]:
                val, p = search.along(best.obs, best.betas, best.k, _profile(N, rho))
                search.say(f"synthesis: funnel r_N/r_1 = {rho}: "
                           + ("not certified" if p is None else f"merit {val:.4g}"))
                if val > best_val + SEARCH_IMPROVEMENT_TOL:
                    best_val, best = val, p
    # 3. the scale of the best candidate refined, then coordinate refinement
    if best is not None and fixed_regs is None and not screen_only:
        prof = np.asarray(best.sizes) / best.sizes[0]
        val, p = search.along(best.obs, best.betas, best.k, prof, refine=True)
        if val > best_val + SEARCH_IMPROVEMENT_TOL:
            best_val, best = val, p
    for sweep in range(int(sweeps) if best is not None and not screen_only else 0):
        changed = False
        if fixed_regs is None:
            for i in range(N):
                for f in _R_FACTORS:
                    trial = _Point(best.betas, best.obs, best.k, list(best.sizes))
                    trial.sizes[i] *= f
                    val = search.merit(trial)
                    if val > best_val + SEARCH_IMPROVEMENT_TOL:
                        best_val, best, changed = val, trial, True
        if fixed_L is None:
            for i in range(N):
                for dbeta in _BETA_STEPS:
                    b = round(best.betas[i] + dbeta, 4)
                    if not 0.0 < b <= 1.0:
                        continue
                    trial = _Point(list(best.betas), best.obs, best.k, best.sizes)
                    trial.betas[i] = b
                    val = search.merit(trial)
                    if val > best_val + SEARCH_IMPROVEMENT_TOL:
                        best_val, best, changed = val, trial, True
        search.say(f"synthesis: refinement sweep {sweep + 1}: merit {best_val:.4g}")
        if not changed:
            break

    if best is None or not np.isfinite(best_val):
        raise _no_design(search, system, Q, R, N, initial_error, dict(
            observer_gains=observer_gains, feedback_gains=feedback_gains,
            region_sizes=region_sizes, regions=regions, region_shape=region_shape,
            initial_control_error=initial_control_error, horizon=horizon, template=template),
            diagnose)
    seq = build_tubes(system, Q, R, initial_error, search.gains(best), Ks[best.k],
                      search.regions(best), initial_control_error=initial_control_error,
                      horizon=horizon, template=template,
                      parameters={"observer": obs[best.obs][0],
                                  "betas": list(best.betas) if fixed_L is None else None,
                                  "K": np.asarray(Ks[best.k]).tolist(),
                                  "region_sizes": list(best.sizes)
                                  if fixed_regs is None else None,
                                  "merit": float(best_val), "evaluations": len(ev.cache)})
    check_certificate(seq)
    if st is not None:
        # the starts are an aim, not a guarantee: record whether they were reached
        seq.parameters["start_feasible"] = bool(
            min(start_margin(seq, system, x, ev.hz) for x in st) >= 0.0)
    search.say(f"synthesis: certified after {len(ev.cache)} builds, merit {best_val:.4g}")
    return seq


@dataclass(frozen=True)
class _ScreenTask:
    """A picklable screening job (one K candidate) for ``mapper`` (e.g. Dask workers)."""

    system: Any
    Q: Any
    R: Any
    X0: Any
    N: int
    shape: Any
    Sb1: Any
    horizon: Any
    template: Any
    starts: Any
    probes: Any
    obs: Any
    Ks: Any
    fixed_L: Any
    fixed_regs: Any
    profile: Any

    def __call__(self, run: tuple[int, int]) -> tuple[float, _Point | None]:
        ev = _Evaluator(self.system, self.Q, self.R, self.X0, self.N, self.shape, self.Sb1,
                        self.horizon, self.template, self.starts, self.probes)
        s = _Search(ev, self.obs, self.Ks, self.fixed_L, self.fixed_regs, None)
        o, k = run
        return s.along(o, self.obs[o][1], k, self.profile)


def design_baseline_tubes(system: LPVSystem, Q: ArrayLike, R: ArrayLike, initial_error: Polytope,
                          **kwargs: Any) -> TubeSequence:
    """The single-stage baseline of Mayne et al. (2006): ``search_design(..., stages=1)``.

    Constant L, K; St RPI for L and containing X0_err; Sb RPI with the same mismatch bound
    over one region R_1 for all time.  Pass ``probes`` to maximise a domain-of-attraction
    count, ``starts`` to aim at starts, or explicit gains and ``region_sizes``.
    """
    return search_design(system, Q, R, 1, initial_error, **kwargs)
