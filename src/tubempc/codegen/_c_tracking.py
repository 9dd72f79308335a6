"""C99 source of the on-line step of the tracking family (docs/theory.md, "Tracking").

The step mirrors :meth:`tubempc.tracking.TrackingController.step` decision for decision
(Limon, Alvarado, Alamo, Camacho (2008), "MPC for tracking piecewise constant references for
constrained linear systems", Automatica 44:2382-2387; the tube version of Limon et al. (2010),
J. Process Control 20:248-260):

    input check: finite y, lam and r, lam on the simplex, r in the design's reference range
                 (normalised rows ref_A r - ref_b <= TMPC_REF_TOL); bad input: the safe
                 input, estimate and stage unchanged
    p    = (xhat, r),  (xbar_0, ubar_0) = kappa_i(p)     (the explicit law of stage i)
    u    = ubar_0 + K_i (xhat - xbar_0)                  (stored composed: u = F p + f)
    xhat+ = A(lam) xhat + B(lam) u + L_i (y - C(lam) xhat)   (lam as measured, no clipping)

with the safe input and TMPC_INFEASIBLE where p is outside the law's domain (the observer
still runs and the stage advances, as in Python). ``tmpc_step_ref`` takes the reference as an
argument; ``tmpc_step`` (the interface of the other families) uses the reference held in the
state, set by ``tmpc_set_reference`` (``tmpc_init`` sets the middle of the range), so the
harnesses and the HIL firmware drive all families through one call.
"""

from __future__ import annotations

__all__ = ["TRACKING_STEP_C", "TRACKING_STEP_END_C", "TRACKING_API_H"]

#: Declarations the tracking family adds to ``tubempc.h``.
TRACKING_API_H = r"""
/* Tracking family: one sample with the reference r (TMPC_NR values, inside the design's
 * reference range). Returns TMPC_OK, TMPC_INFEASIBLE (u is the safe input; the observer ran,
 * the stage advanced) or TMPC_BAD_INPUT (NaN/Inf in y, lam or r, lam off the simplex, r
 * outside the range, a NULL pointer: u is the safe input, estimate and stage unchanged). */
int tmpc_step_ref(tmpc_state *state, const tmpc_real y[TMPC_NY], const tmpc_real lam[TMPC_NV],
                  const tmpc_real r[TMPC_NR], tmpc_real u[TMPC_NU]);

/* Hold r as the reference tmpc_step uses (copied as given; tmpc_step checks it). */
void tmpc_set_reference(tmpc_state *state, const tmpc_real r[TMPC_NR]);
"""

TRACKING_STEP_C = r"""
/* Tracking family (tubempc.tracking.TrackingController): the laws take p = (xhat, r). */
static int tmpc_reference_ok(const tmpc_real *r)
{
    tmpc_real s, worst = (tmpc_real)0;
    unsigned i, q;
    for (i = 0; i < TMPC_NR; ++i) {
        if (!tmpc_finite(r[i])) {
            return 0;
        }
    }
    for (q = 0; q < TMPC_NREF_ROWS; ++q) { /* max(ref_A r - ref_b) <= tol, as in Python */
        s = (tmpc_real)0;
        for (i = 0; i < TMPC_NR; ++i) {
            s += TMPC_RD_REAL(&tmpc_tab_ref_A[q * TMPC_NR + i]) * r[i];
        }
        s = s - TMPC_RD_REAL(&tmpc_tab_ref_b[q]);
        if (q == 0u || s > worst) {
            worst = s;
        }
    }
    return worst <= TMPC_REF_TOL;
}

void tmpc_set_reference(tmpc_state *state, const tmpc_real r[TMPC_NR])
{
    unsigned i;
    if (state == 0 || r == 0) {
        return;
    }
    for (i = 0; i < TMPC_NR; ++i) {
        state->ref[i] = r[i];
    }
}

int tmpc_step_ref(tmpc_state *state, const tmpc_real y[TMPC_NY], const tmpc_real lam[TMPC_NV],
                  const tmpc_real r[TMPC_NR], tmpc_real u[TMPC_NU])
{
    tmpc_real p[TMPC_NP], res[TMPC_NY], xn[TMPC_NX];
    tmpc_real s, a, b, c, m_ij;
    unsigned stage, i, j, k, l, m;
    int status;
    if (u == 0) {
        return TMPC_BAD_INPUT;
    }
    if (state == 0 || y == 0 || lam == 0 || r == 0 || state->stage < 1u
        || state->stage > (unsigned)TMPC_NSTAGES || !tmpc_inputs_ok(y, lam)
        || !tmpc_reference_ok(r)) {
        tmpc_safe(u); /* bad input: estimate and stage stay as they are */
        return TMPC_BAD_INPUT;
    }
    stage = state->stage;
    for (i = 0; i < TMPC_NX; ++i) {
        p[i] = state->xhat[i];
    }
    for (i = 0; i < TMPC_NR; ++i) {
        p[TMPC_NX + i] = r[i];
    }
    status = tmpc_law(stage, p, u);
    if (status != TMPC_OK) {
        status = TMPC_INFEASIBLE;
        tmpc_safe(u); /* infeasible: the law is never extrapolated */
    }
    /* numpy's tensordot(lam, A): the weights as measured (TrackingController._blend) */
"""

#: After :data:`TRACKING_STEP_C` and the shared observer
#: (:func:`tubempc.codegen._c_controller.observer_tail` with the measured ``lam``):
#: ``tmpc_step`` with the reference held in the state.
TRACKING_STEP_END_C = r"""
int tmpc_step(tmpc_state *state, const tmpc_real y[TMPC_NY], const tmpc_real lam[TMPC_NV],
              tmpc_real u[TMPC_NU])
{
    if (state == 0) {
        if (u != 0) {
            tmpc_safe(u);
        }
        return TMPC_BAD_INPUT;
    }
    return tmpc_step_ref(state, y, lam, state->ref, u);
}
"""
