"""C99 point location of layout ``"lattice"`` (:mod:`tubempc.codegen.lattice`).

``tmpc_locate`` checks the stage's convex domain with the shared hyperplanes (as layout
"domain"), evaluates each of the stage's distinct laws on its first use (work array and a
bit map of the laws evaluated), reads the bit sets a byte at a time, and takes the max over
the terms of the min over each term's bit set of laws (Tarela and Martínez 1999; Wen, Ma and
Ydstie 2009), leaving a term as soon as its running minimum is not above the best maximum so
far (it cannot win). It returns the (global) law attaining the max; ``tmpc_law`` evaluates that
law with the same arithmetic, so the input is exactly the lattice's value. Single input only.
"""

from __future__ import annotations

__all__ = ["LOCATE_LATTICE_C"]

LOCATE_LATTICE_C = r"""/* Layout "lattice" (tubempc.codegen.lattice):
 * u = max_t min_{j in S_t} l_j(x) over the stage's distinct laws l_j, inside its domain. */
static tmpc_real tmpc_lat_law(tmpc_index g, const tmpc_real xhat[TMPC_NP])
{
    /* the arithmetic of tmpc_law: sum_k F_k x_k in order, then + f */
    tmpc_real s = (tmpc_real)0;
    unsigned k;
    for (k = 0; k < TMPC_NP; ++k) {
        s += TMPC_RD_REAL(&tmpc_tab_law_F[(tmpc_uoff)g * TMPC_NP + k]) * xhat[k];
    }
    return s + TMPC_RD_REAL(&tmpc_tab_law_f[g]);
}

int tmpc_locate(unsigned stage, const tmpc_real xhat[TMPC_NP])
{
    tmpc_real val[TMPC_LAT_MAX_LAWS];
    uint8_t have[(TMPC_LAT_MAX_LAWS + 7) / 8];
    tmpc_real s, c, best = (tmpc_real)0, m = (tmpc_real)0;
    tmpc_index q, qend, l0;
    tmpc_uoff t, t0, t1, boff;
    unsigned nl, w, jb, j;
    uint8_t byte;
    int best_j = -1, m_j, pruned;
    if (xhat == 0 || stage < 1u || stage > (unsigned)TMPC_NSTAGES) {
        return -2;
    }
    q = TMPC_RD_IDX(&tmpc_tab_dom_start[stage - 1u]);
    qend = TMPC_RD_IDX(&tmpc_tab_dom_start[stage]);
    for (; q < qend; ++q) { /* the stage domain (a NaN fails every test) */
        s = tmpc_plane(TMPC_RD_IDX(&tmpc_tab_dom_hp[q]), xhat, &c);
        s = s - c;
        if (!(s <= TMPC_REGION_TOL)) {
            return -1;
        }
    }
    l0 = TMPC_RD_IDX(&tmpc_tab_lat_law_start[stage - 1u]);
    nl = (unsigned)(TMPC_RD_IDX(&tmpc_tab_lat_law_start[stage]) - l0);
    w = (nl + 7u) >> 3;
    for (jb = 0; jb < w; ++jb) {
        have[jb] = 0u; /* laws are evaluated on first use only */
    }
    t0 = (tmpc_uoff)TMPC_RD_IDX(&tmpc_tab_lat_term_start[stage - 1u]);
    t1 = (tmpc_uoff)TMPC_RD_IDX(&tmpc_tab_lat_term_start[stage]);
    boff = (tmpc_uoff)TMPC_RD_IDX(&tmpc_tab_lat_bits_start[stage - 1u]);
    for (t = t0; t < t1; ++t, boff += w) {
        m_j = -1;
        pruned = 0;
        for (jb = 0; jb < w && !pruned; ++jb) {
            byte = TMPC_RD_BYTE(&tmpc_tab_lat_bits[boff + jb]);
            for (j = jb << 3; byte != 0u && !pruned; ++j, byte = (uint8_t)(byte >> 1)) {
                if (!(byte & 1u)) {
                    continue;
                }
                if (!(have[j >> 3] & (1u << (j & 7u)))) {
                    val[j] = tmpc_lat_law(TMPC_RD_IDX(&tmpc_tab_lat_law[l0 + (tmpc_index)j]),
                                          xhat);
                    have[j >> 3] = (uint8_t)(have[j >> 3] | (1u << (j & 7u)));
                }
                if (m_j < 0 || val[j] < m) {
                    m = val[j];
                    m_j = (int)j;
                    /* the term's min can only fall: once not above the best, it cannot win */
                    pruned = best_j >= 0 && !(m > best);
                }
            }
        }
        if (!pruned && m_j >= 0 && (best_j < 0 || m > best)) {
            best = m;
            best_j = m_j;
        }
    }
    if (best_j < 0) {
        return -1; /* unreachable with tables from tubempc.codegen: every term has a law */
    }
    return (int)TMPC_RD_IDX(&tmpc_tab_lat_law[l0 + (tmpc_index)best_j]);
}

"""
