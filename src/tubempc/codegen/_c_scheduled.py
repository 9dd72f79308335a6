"""C99 source of the on-line step of the scheduled family (docs/theory.md, "Scheduled tubes").

The step mirrors :meth:`tubempc.scheduled.ScheduledController.peek` decision for decision:

    nu   = y - C(lam) xhat
    p_j  = A_j xhat + L_j nu,   u_j = kappa_i(p_j)     (j = 1..J, one explicit law per stage)
    u    = sum_j lam_j u_j      (the safe input and TMPC_INFEASIBLE if some p_j is outside)
    xhat+ = A(lam) xhat + B u + L(lam) nu

with the input check of the tube family (finite y and lam, lam on the simplex; bad input: the
safe input, estimate and stage unchanged). Unlike the tube family the weights are used as
measured (no clipping), as the Python controller does. ``tmpc_act`` is the stateless stage
map (xhat, y, lam) -> (u, xhat+), the interface proposed in issue 13; ``tmpc_step`` wraps it
with the stage schedule i = min(k + 1, N). The point location, the law tables and their
formats are those of :mod:`tubempc.codegen._c_controller` (kappa_i is stored as z = (0, u),
see :mod:`tubempc.codegen.tables`); the per-vertex A_j, C_j, L_j and the common B are const
tables (PROGMEM on AVR).
"""

from __future__ import annotations

__all__ = ["SCHEDULED_STEP_C", "SCHEDULED_API_H"]

#: Declarations the scheduled family adds to ``tubempc.h``.
SCHEDULED_API_H = r"""
/* The stage map of the scheduled family, without state: at stage `stage` (1..TMPC_NSTAGES)
 * with estimate xhat, measured y and weights lam, the input u and the next estimate
 * xhat_next (which may be xhat itself). Returns TMPC_OK, TMPC_INFEASIBLE (u is the safe input,
 * xhat_next the observer's update with it) or TMPC_BAD_INPUT (u is the safe input, xhat_next
 * = xhat; NULL u: nothing written). tmpc_step(s, y, lam, u) is
 * tmpc_act(s->stage, s->xhat, y, lam, u, s->xhat) and the stage schedule. */
int tmpc_act(unsigned stage, const tmpc_real xhat[TMPC_NX], const tmpc_real y[TMPC_NY],
             const tmpc_real lam[TMPC_NV], tmpc_real u[TMPC_NU], tmpc_real xhat_next[TMPC_NX]);
"""

SCHEDULED_STEP_C = r"""
/* Scheduled family (tubempc.scheduled.ScheduledController): the explicit law of the stage is
 * evaluated at the J vertex points p_j = A_j xhat + L_j nu and mixed with the measured weights;
 * tables: A (J, NX, NX), B (J, NX, NU; the same at every vertex, the design checks it),
 * C (J, NY, NX), L (J, NX, NY). The sums follow numpy's order: C(lam) and L(lam) are formed
 * first, then multiplied. */
int tmpc_act(unsigned stage, const tmpc_real xhat[TMPC_NX], const tmpc_real y[TMPC_NY],
             const tmpc_real lam[TMPC_NV], tmpc_real u[TMPC_NU], tmpc_real xhat_next[TMPC_NX])
{
    tmpc_real inn[TMPC_NY], p[TMPC_NX], uj[TMPC_NU], mix[TMPC_NU], xn[TMPC_NX];
    tmpc_real s, a, b, c, m_ij;
    unsigned i, j, k, l, m;
    int status = TMPC_OK;
    if (u == 0) {
        return TMPC_BAD_INPUT;
    }
    if (xhat == 0 || xhat_next == 0 || y == 0 || lam == 0 || stage < 1u
        || stage > (unsigned)TMPC_NSTAGES || !tmpc_inputs_ok(y, lam)) {
        tmpc_safe(u); /* bad input: the estimate stays as it is */
        if (xhat != 0 && xhat_next != 0) {
            for (i = 0; i < TMPC_NX; ++i) {
                xhat_next[i] = xhat[i];
            }
        }
        return TMPC_BAD_INPUT;
    }
    for (l = 0; l < TMPC_NY; ++l) { /* the innovation nu = y - C(lam) xhat, measured */
        s = (tmpc_real)0;
        for (k = 0; k < TMPC_NX; ++k) {
            m_ij = (tmpc_real)0;
            for (j = 0; j < TMPC_NV; ++j) {
                m_ij += lam[j] * TMPC_RD_REAL(&tmpc_tab_C[(j * TMPC_NY + l) * TMPC_NX + k]);
            }
            s += m_ij * xhat[k];
        }
        inn[l] = y[l] - s;
    }
    for (m = 0; m < TMPC_NU; ++m) {
        mix[m] = (tmpc_real)0;
    }
    for (j = 0; j < TMPC_NV; ++j) { /* p_j = A_j xhat + L_j nu, u_j = kappa_i(p_j) */
        for (i = 0; i < TMPC_NX; ++i) {
            a = (tmpc_real)0;
            for (k = 0; k < TMPC_NX; ++k) {
                a += TMPC_RD_REAL(&tmpc_tab_A[(j * TMPC_NX + i) * TMPC_NX + k]) * xhat[k];
            }
            c = (tmpc_real)0;
            for (l = 0; l < TMPC_NY; ++l) {
                c += TMPC_RD_REAL(&tmpc_tab_L[(j * TMPC_NX + i) * TMPC_NY + l]) * inn[l];
            }
            p[i] = a + c;
        }
        if (tmpc_law(stage, p, uj) != TMPC_OK) {
            status = TMPC_INFEASIBLE; /* the law is never extrapolated */
            break;
        }
        for (m = 0; m < TMPC_NU; ++m) {
            mix[m] += lam[j] * uj[m];
        }
    }
    if (status == TMPC_OK) {
        for (m = 0; m < TMPC_NU; ++m) {
            u[m] = mix[m];
        }
    } else {
        tmpc_safe(u);
    }
    for (i = 0; i < TMPC_NX; ++i) { /* xhat+ = A(lam) xhat + B u + L(lam) nu */
        a = (tmpc_real)0;
        for (k = 0; k < TMPC_NX; ++k) {
            m_ij = (tmpc_real)0;
            for (j = 0; j < TMPC_NV; ++j) {
                m_ij += lam[j] * TMPC_RD_REAL(&tmpc_tab_A[(j * TMPC_NX + i) * TMPC_NX + k]);
            }
            a += m_ij * xhat[k];
        }
        b = (tmpc_real)0;
        for (m = 0; m < TMPC_NU; ++m) {
            b += TMPC_RD_REAL(&tmpc_tab_B[i * TMPC_NU + m]) * u[m];
        }
        c = (tmpc_real)0;
        for (l = 0; l < TMPC_NY; ++l) {
            m_ij = (tmpc_real)0;
            for (j = 0; j < TMPC_NV; ++j) {
                m_ij += lam[j] * TMPC_RD_REAL(&tmpc_tab_L[(j * TMPC_NX + i) * TMPC_NY + l]);
            }
            c += m_ij * inn[l];
        }
        xn[i] = (a + b) + c;
    }
    for (i = 0; i < TMPC_NX; ++i) { /* written last: xhat_next may be xhat */
        xhat_next[i] = xn[i];
    }
    return status;
}

int tmpc_step(tmpc_state *state, const tmpc_real y[TMPC_NY], const tmpc_real lam[TMPC_NV],
              tmpc_real u[TMPC_NU])
{
    int status;
    if (u == 0) {
        return TMPC_BAD_INPUT;
    }
    if (state == 0) {
        tmpc_safe(u);
        return TMPC_BAD_INPUT;
    }
    status = tmpc_act(state->stage, state->xhat, y, lam, u, state->xhat);
    if (status != TMPC_BAD_INPUT && state->stage < (unsigned)TMPC_NSTAGES) {
        state->stage = (uint16_t)(state->stage + 1u);
    }
    return status;
}
"""
