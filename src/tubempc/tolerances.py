"""Every numerical tolerance of tubempc, named, in one place.

Why each value is what it is, is said beside it. Modules import these names; no other module
writes a bare tolerance literal. Add new tolerances here, with the reason.
"""

from __future__ import annotations

#: Feasibility tolerance for LPs (HiGHS primal/dual feasibility is 1e-7 by default).
LP_FEAS_TOL: float = 1e-9

#: A half-space a'x <= b is redundant in a polytope when max a'x over the others is below
#: b - REDUNDANCY_TOL (relative to the row norm, rows are normalised first).
REDUNDANCY_TOL: float = 1e-9

#: Point membership `x in P`: a'x <= b + CONTAINS_TOL for normalised rows.
CONTAINS_TOL: float = 1e-9

#: Containment P <= Q: max over P of a_i'x <= b_i + SUBSET_TOL for each normalised row of Q.
SUBSET_TOL: float = 1e-9

#: A polytope whose Chebyshev radius is below this is treated as empty for operations that need
#: a full-dimensional set (volume, vertex enumeration), but it is *not* empty: see is_empty.
CHEBYSHEV_DEGENERATE_TOL: float = 1e-10

#: Two polytopes are equal within this tolerance (mutual containment with this slack).
SET_EQUALITY_TOL: float = 1e-7

#: Vertices closer than this (infinity norm, relative to the set's scale) are merged.
VERTEX_MERGE_TOL: float = 1e-9

#: Strictly positive margin every certified set inclusion must reach (docs/theory.md, numerical
#: soundness): larger than the on-line QP solver's primal tolerance (daqp: 1e-7..1e-6 seen), so
#: that a theorem test never fails on solver noise yet fails on a real violation.
CERTIFICATE_MARGIN: float = 1e-6

#: Relative inflation of a set built as an exact image, about a point of its interior, so its
#: certificate margins are strictly positive (docs/theory.md).
SET_INFLATION: float = 1e-5

#: Slack by which the off-line and on-line problems' constraint sets are shrunk (docs/theory.md).
CONSTRAINT_SHRINK: float = 1e-6

#: Absolute tolerance of mpQP region membership tests (normalised rows).
MPQP_REGION_TOL: float = 1e-9

#: Active-set multiplier tolerance: lambda below this is treated as weakly active (zero).
MPQP_MULTIPLIER_TOL: float = 1e-9

#: Tolerance on the difference between the explicit law and an on-line QP in verify().
MPQP_VERIFY_TOL: float = 1e-8

#: Positive-definiteness: smallest eigenvalue of H relative to its largest.
PD_RELATIVE_TOL: float = 1e-12

#: Strictness margin in LMIs (X - eps I >= 0 in place of X > 0).
LMI_STRICTNESS: float = 1e-7

#: Rank tolerance for controllability / observability (relative singular value).
RANK_REL_TOL: float = 1e-9

#: Weights are on the simplex when >= -SIMPLEX_TOL and sum to 1 within SIMPLEX_TOL.
SIMPLEX_TOL: float = 1e-9

#: A constraint row whose norm is below this (absolute) is a zero row: 0'x <= b, kept out of the
#: normalised H-representation (it only says whether the set is empty, through the sign of b).
ZERO_ROW_TOL: float = 1e-12

#: Rows of an H-representation (normalised, offsets relative to the set's scale) that agree to
#: this are duplicates; so are hull facets qhull reports once per simplex of a triangulated facet.
ROW_MERGE_TOL: float = 1e-9

#: mpQP facet crossing: the neighbour of a critical region is found by solving the QP at a point
#: this far (relative to the size of Theta) beyond a facet. Small enough to land in the adjacent
#: region in practice; a landing region that does not touch the facet point halves it (down to
#: 2**-20 of it), so thinner regions are still found.
MPQP_FACET_STEP: float = 1e-6

#: A critical region whose Chebyshev radius (relative to the size of Theta) is below this is
#: lower-dimensional (weakly active constraints, degenerate active sets) and is dropped: its
#: points belong to the closures of full-dimensional neighbours.
MPQP_MIN_RADIUS: float = 1e-9

#: A vertex lies on a region hyperplane when |a'v - c| is below this (normalised rows, relative
#: to the size of Theta); qhull's vertices carry ~1e-12 rounding.
MPQP_VERTEX_TOL: float = 1e-8

#: Closed-loop membership flags of tubempc.sim (x in X, u in U, xt in St, e in Sb): a point counts
#: as inside when its largest normalised-row excess a'z - b is at most this. Equal to
#: CERTIFICATE_MARGIN: every set the theorem speaks of is certified with at least that slack, and
#: the on-line QP's primal error (daqp: up to 1e-6) is absorbed by CONSTRAINT_SHRINK, so noise stays
#: below it while a real violation (a gain or set that is wrong) is orders of magnitude larger. The
#: raw margins are recorded too, for tests that want a stricter threshold.
SIM_FLAG_TOL: float = 1e-6

#: Campaigns of tracking designs (tubempc.sim.campaign.tracking): the value decrease
#: V*_{k+1} <= V*_k - l_k of docs/theory.md ("Tracking", proof of (c)) is checked at every step
#: with an unchanged reference, as a relative excess over max(1, |V*_k|). The explicit laws are
#: exact up to the region algebra's round-off (~1e-12 relative measured on case 1.1); a wrong
#: law or terminal set shows as a real increase, orders of magnitude above this.
CAMPAIGN_VALUE_DECREASE_TOL: float = 1e-7

#: Rejection sampling in tubempc.sim.scenarios: a set whose bounding box is thinner than this in
#: some coordinate (relative to its widest side) is lower-dimensional, so rejection from the box
#: would never accept; such sets are sampled as random convex combinations of their vertices.
SIM_DEGENERATE_WIDTH: float = 1e-12

#: Primal feasibility tolerance of the daqp QPs inside the mpQP solver and its verify(): daqp's
#: default 1e-6 lets a constraint be violated by that much with a wrong active set, i.e. an
#: optimiser error of that size near region boundaries, far above MPQP_VERIFY_TOL.
MPQP_QP_PRIMAL_TOL: float = 1e-10

#: Relative inflation with which rpi_outer_multi turns its converging inner iterate S_k into a
#: certified RPI set c + (1 + this) (S_k - c): the result is within this factor of the minimal
#: convex RPI set (vertex method); smaller values need more iterations (linear convergence).
RPI_MULTI_INFLATION: float = 1e-3

#: Generated float32 firmware (tubempc.codegen): region membership H x <= h + tol uses this times
#: the largest |h| of the law (at least 1). Rounding H x - h in float32 costs ~(nx + 1) * 6e-8 *
#: |x|; with the float64 tolerance (1e-9) a point inside the domain but within ~1e-7 of an inner
#: facet could fall between two regions and get the safe input. 2e-6 is ~10x the rounding.
CODEGEN_FLOAT32_REGION_REL_TOL: float = 2e-6

#: Generated float32 firmware: simplex check of the weights (lam_j >= -tol, |sum - 1| <= tol).
#: SIMPLEX_TOL (1e-9) is below float32 resolution: weights rounded to float32 and summed miss 1 by
#: up to ~J * 6e-8, so the float32 check uses this (weights within 1e-6 of the simplex edge may get
#: a different status than in Python; documented in docs/codegen.md).
CODEGEN_FLOAT32_SIMPLEX_TOL: float = 1e-6

#: Plant ODE integration (solve_ivp, Radau) relative / absolute tolerances: the CSTR ODE is
#: mildly stiff near ignition; 1e-9 keeps integration error far below every physical tolerance
#: the plant tests use (1e-6 relative on steady states).
PLANT_ODE_RTOL: float = 1e-9
PLANT_ODE_ATOL: float = 1e-10

#: Steady-state search of the plant models: roots of the scalar heat balance are bracketed on a
#: temperature grid of this spacing (K; far below the tens of kelvin between the multiple steady
#: states of the CSTR and of the fluidized bed) and refined by Brent's method to PLANT_ROOT_XTOL.
PLANT_STEADY_STATE_SCAN_K: float = 0.05
PLANT_ROOT_XTOL: float = 1e-12

#: A critical-region row computed as a difference of terms (A_i Y - B_i, b_i - A_i y0) is zero
#: when its norm is below this times the size of those terms: long-horizon MPC laws have gains
#: ~1e3..1e4, and the cancellation leaves ~1e-12 relative noise that must not become a random
#: half-space (or an "empty region" from a 0 <= -1e-8 row).
MPQP_CANCELLATION_TOL: float = 1e-10

#: The tube search (tubempc.tubes.search) keeps a parameter change only if it raises the merit
#: by more than this: ties and LP round-off must not make the coordinate ascent wander.
SEARCH_IMPROVEMENT_TOL: float = 1e-9

#: Generated firmware (tubempc.codegen.compact): composed input laws u = F x + f whose
#: coefficients agree to this (a grid of this size) are stored once. Regions whose active sets
#: differ only in later prediction steps have the same u-law up to ~1e-16 noise, which float32
#: would otherwise keep apart (a 1e-17 is not 0.0f); the merge moves u by at most this times
#: (|x|_1 + 1): ~1e-13 in float64 (test tolerance 1e-12), ~1e-8 in float32 (tolerance 1e-5).
CODEGEN_LAW_MERGE_TOL_FLOAT64: float = 1e-14
CODEGEN_LAW_MERGE_TOL_FLOAT32: float = 1e-9

#: Layout "lattice" (tubempc.codegen.lattice): a law l_j belongs to region i's term when
#: l_j - l_i >= -this x max(1, |l| at the vertices) at every vertex of the region. Only adds
#: laws (a superset keeps the max-min exact), so the lattice is within this of the law; it is
#: above the vertices' rounding (~1e-12 relative) and far below the firmware's float32 error.
CODEGEN_LATTICE_TOL: float = 1e-9

#: Largest prediction horizon accepted (API, spec files, design files): the condensed QP of a
#: longer horizon does not fit in memory for the systems this package targets (horizon 1e5 on
#: case 1.1 asks for a 149 GiB matrix), and no explicit law of that size is usable.
MAX_HORIZON: int = 1000

#: Hardware-in-the-loop (tubempc.hil): largest |x_HIL - x_Python| (states, in the bed's units:
#: mol/m3 and K) and |u_HIL - u_Python| (K) over a case-3 closed loop, firmware float32 against
#: the all-Python float64 loop. float32 rounds each value by ~6e-8 relative; over 90 samples of
#: a contracting closed loop with |x| ~ 3 and |u| ~ 5 the measured gap is 1.2e-7 (x) and 7e-7
#: (u) on case 3.1 (docs/hil.md), so 1e-4 is float32 noise with a wide margin while one wrong
#: or skipped step (|du| ~ 0.1 K) fails.
HIL_TRAJECTORY_TOL: float = 1e-4

#: maximal_rci_outer (tubempc.tubes.bounds) stops when the iterate C_k sticks out of C_{k+1} by
#: at most this times the size of X (largest |coordinate| of its bounding box) on every row of
#: C_{k+1}. The recursion converges linearly, so the distance to the fixed point is about this
#: divided by (1 - rate); 1e-5 makes the bound's volume accurate to ~1e-4 relative on the
#: library systems, far below what a design-quality ratio needs, while the slowest 2-state
#: systems still stall in a few dozen steps. Every iterate is an outer bound, so a looser value
#: only loosens the bound, never invalidates it.
RCI_CONVERGENCE_TOL: float = 1e-5

#: Each iterate of maximal_rci_outer is moved outward by this times the size of X (never beyond
#: the previous iterate): the vertex enumeration and hull are exact only to ~1e-12 relative, and
#: the result must stay an *outer* bound of the maximal RCI set. 1e-10 is ~100x that rounding
#: and far below RCI_CONVERGENCE_TOL, so it never stops convergence.
RCI_OUTWARD_TOL: float = 1e-10

#: maximal_rci_outer keeps its iterates small: an iterate with more vertices than this is
#: replaced by an outer approximation from its own support function (facet normals clustered
#: by angle, see RCI_COARSEN_ANGLE). Dropping detail outward keeps every iterate an upper
#: bound; the cap only matters in 3-4 states, where the exact iterates of LPV systems grow to
#: thousands of vertices (2,769 on the uncertain-third-pole system after 55 steps) and each
#: step's vertex enumeration of the lifted (x, u) polytope grows with them.
RCI_MAX_VERTICES: int = 400

#: First clustering angle (radians) of that outer approximation: facet normals within this
#: angle of a kept normal are replaced by it (offset = the set's support). A cluster of angle
#: a bulges out by about R a^2 / 2 for a set of radius R: 0.05 rad costs ~0.1 % of R. The angle
#: is multiplied by RCI_COARSEN_ANGLE_STEP until the vertex count fits RCI_MAX_VERTICES.
RCI_COARSEN_ANGLE: float = 0.05
RCI_COARSEN_ANGLE_STEP: float = 1.2

#: Once maximal_rci_outer has simplified an iterate (RCI_MAX_VERTICES), consecutive iterates
#: jitter by the simplification and the row-wise stall test of RCI_CONVERGENCE_TOL may never
#: pass; the recursion then counts as converged when one step shrinks the volume by less than
#: this fraction. At a linear rate rho the remaining excess volume is about this / (1 - rho):
#: a few per cent at the slowest rates seen, an acceptable looseness of an upper bound.
RCI_VOLUME_STALL: float = 1e-3

#: maximal_rci_outer falls back to joggled qhull (option QJ) on topology errors of degenerate
#: 4-6-D sets; the joggled hull is triangulated, so the simplices of one facet come back as rows
#: whose unit normals differ by ~1e-10. Normals that agree to this grid are one facet (the row
#: kept is pushed out to the support of the points, so merging never cuts the set).
RCI_JOGGLE_MERGE: float = 1e-7

#: Scheduled family (tubempc.scheduled): every target set, input set and law domain is eroded
#: by this on each normalised row before it is used (docs/theory.md, "Scheduled tubes"). The
#: mpQP of a stage law then keeps p + B u this far inside its target and the one-step sets keep
#: A_j xhat + L_j nu this far inside the law's domain, so each certificate holds with margin
#: ~2 x CERTIFICATE_MARGIN, above it despite the ~1e-12 round-off of the polytope operations.
SCHEDULED_SHRINK: float = 2e-6

#: The maximal robust control invariant set of the scheduled family stops iterating when the
#: previous iterate sticks out of the new one by at most this along every row: far below
#: SCHEDULED_SHRINK, so the invariance certificate keeps most of that shrink as its margin.
SCHEDULED_RCI_TOL: float = 1e-8

#: A scheduled stage law must cover its domain P_i: the critical regions' total area may fall
#: short of vol(P_i) by at most this fraction (regions are disjoint; lower-dimensional slivers
#: dropped by the mpQP solver, MPQP_MIN_RADIUS, cost ~1e-9 of the area).
SCHEDULED_COVER_TOL: float = 1e-6

#: Boundary samples of the mpQP feasible parameter set K (verify() and the solver's closing
#: sweep): points found by ray shooting to the boundary of K are moved back inside by a distance
#: drawn log-uniformly between these two (relative to the size of Theta). The lower end is ten
#: times the region tolerance (at the tolerance itself, daqp and the regions disagree on
#: feasibility by rounding: a point 1e-9 inside K came out a "false positive"); the upper end is
#: the facet step, the thickness below which a sliver region along the boundary can hide from
#: facet crossing.
MPQP_BOUNDARY_NUDGE_MIN: float = 1e-8
MPQP_BOUNDARY_NUDGE_MAX: float = 1e-6

#: Facet crossing: when the QP is infeasible just beyond a facet (the facet looks like part of the
#: boundary of K), it is probed once more at this step (relative to the size of Theta); a feasible
#: QP there means a region thinner than the facet step lies between the facet and the boundary,
#: and the step is halved until it is found. Four times MPQP_MIN_RADIUS: a region thinner than
#: that is dropped as lower-dimensional anyway.
MPQP_BOUNDARY_PROBE: float = 4e-9

#: verify(): a miss (QP feasible, no region holds the point) whose nearest region is within this
#: (relative to the size of Theta; 10x MPQP_REGION_TOL) and whose law there agrees with the QP to
#: the verification tolerance is a "near miss", counted apart: a point so close to the boundary
#: of K that the region tolerance, not a missing region, decides it (a 6-state chain had one at
#: 5e-9). evaluate() still reports it infeasible: region membership stays exact.
MPQP_NEAR_MISS_TOL: float = 1e-8

#: Generated firmware of the scheduled family (tubempc.codegen, issue 13) against
#: tubempc.scheduled.ScheduledController: largest |u_C - u_Python| and |xhat_C - xhat_Python|,
#: relative to max(1, |xhat|), step by step over closed loops (C free running beside the Python
#: controller on the same y, lam) and single stage maps. float32 rounds each product by ~6e-8
#: relative and one step sums J (A_j xhat + L_j nu) terms; the measured gaps are at most 4e-7
#: (case 1.2 and a test oscillator; tests/codegen/test_scheduled_codegen.py prints them), so 1e-5
#: is rounding with a wide margin while a wrong vertex, weight or gain (|du| ~ 1e-2) fails.
#: float64: the same operations in a different order than numpy, measured <= 4e-16.
CODEGEN_SCHEDULED_FLOAT32_TOL: float = 1e-5
CODEGEN_SCHEDULED_FLOAT64_TOL: float = 1e-12
#: Generated firmware of the tracking family (tubempc.codegen, issue 17) against
#: tubempc.tracking.TrackingController: largest |u_C - u_Python| and |xhat+_C - xhat+_Python|
#: relative to max(1, |(xhat, r)|), one step from the same state (the controller's own
#: dynamics with y given are not stable, so two free-running copies drift apart from rounding
#: alone, ~1.35x per step on case 1.1). float32 rounds the law F (xhat, r) + f and the observer
#: (~6e-8 relative per product); 1e-5 is rounding with a margin while a wrong region, gain or
#: reference (|du| ~ 1e-2) fails. float64: numpy's operations in another order (<= 1e-14).
CODEGEN_TRACKING_FLOAT32_TOL: float = 1e-5
CODEGEN_TRACKING_FLOAT64_TOL: float = 1e-12
#: The tracking firmware's law (float64) against daqp's on-line QP of the stage problem at the
#: same (xhat, r), relative to max(1, |(xhat, r)|): measured <= 6e-14 (case 1.1, 750 points)
#: (tests/codegen/test_tracking_codegen.py prints them); a wrong region or gain (~1e-2) fails.
CODEGEN_TRACKING_QP_TOL: float = 1e-6

#: Interval arithmetic (tubempc.plants.intervals): libm's and numpy's ``exp`` are faithful, not
#: correctly rounded (glibc: < 1 ulp; numpy's SIMD double exp: < 4 ulp), so an interval ``exp``
#: widens each bound by this relative amount (~45 ulp) before rounding outward.
INTERVAL_EXP_REL_ERROR: float = 1e-14

#: The bed twin (FluidizedBedPlant.step) is floating-point RK4; its proven error bounds
#: (tubempc.plants.bed_enclosure) enclose the exact-arithmetic RK4 map. The twin's own rounding
#: over one 60 s step (30 substeps of ~40 operations each on values up to ~350, each rounded by
#: 2^-53 relative: forward-error estimate 30 * 40 * 350 * 1.1e-16 ~ 5e-11, Higham 2002 ch. 3) is
#: covered by widening every proven bound by this absolute amount (mol/m3 and K).
BED_TWIN_ROUNDING_ALLOWANCE: float = 1e-9
