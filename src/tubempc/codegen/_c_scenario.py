"""C99 sources of the closed-loop harness of an export: ``scenario.[ch]`` (the design's LPV
model as the plant, xorshift32 draws of the weights and disturbances, and for the tracking
family the reference schedule) and ``loop.c`` (one hex line per step). Split out of
:mod:`tubempc.codegen.emit`; see :class:`tubempc.codegen.emit.LoopScenario`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tubempc.codegen.tables import TRACKING_FAMILY, FirmwareTables

__all__ = ["LOOP_C"]


def _real(x: float, precision: str) -> str:
    if precision == "float32":
        return repr(float(np.float32(x))) + "f"
    return repr(float(x))


def _scenario_sources(t: FirmwareTables, design: Any, sc: Any,
                      precision: str) -> tuple[str, str]:
    W = np.asarray(design.system.W.vertices, float) * sc.noise
    V = np.asarray(design.system.V.vertices, float) * sc.noise
    r = lambda v: _real(v, precision)  # noqa: E731
    tracking = t.family == TRACKING_FAMILY
    ref_decl = ("/* tracking: the reference of step k (LoopScenario.reference_at) */\n"
                "void scenario_reference(unsigned k, tmpc_real r[TMPC_NR]);\n"
                if tracking else "")
    ref_src, ref_set = "", ""
    if tracking:
        levels = np.asarray(sc.reference, dtype=float).reshape(len(sc.reference), t.nr)
        ref_src = f"""
#define SCEN_NLEVELS {levels.shape[0]}
#define SCEN_PERIOD {int(sc.reference_period)}u
static const tmpc_real scen_levels[SCEN_NLEVELS * TMPC_NR] TMPC_ROM = {{
    {", ".join(r(v) for v in levels.ravel())}}};

void scenario_reference(unsigned k, tmpc_real ref[TMPC_NR])
{{
    unsigned level = (k / SCEN_PERIOD) % SCEN_NLEVELS, i;
    for (i = 0; i < TMPC_NR; ++i) {{
        ref[i] = TMPC_RD_REAL(&scen_levels[level * TMPC_NR + i]);
    }}
}}
"""
        ref_set = "        scenario_reference((unsigned)k, st.ref);\n"
    head = f"""/* Closed-loop scenario of the harness (generated). */
#ifndef TUBEMPC_SCENARIO_H
#define TUBEMPC_SCENARIO_H
#include "tubempc.h"
#define SCEN_STEPS {int(sc.steps)}
#define TMPC_BENCH_STEPS {max(int(sc.steps), 1)}
extern const tmpc_real scenario_xhat0[TMPC_NX];
void scenario_reset(tmpc_real x[TMPC_NX]);
void scenario_draw(unsigned k, tmpc_real lam[TMPC_NV], tmpc_real w[TMPC_NX],
                   tmpc_real v[TMPC_NY]);
void plant_output(const tmpc_real x[TMPC_NX], const tmpc_real lam[TMPC_NV],
                  const tmpc_real v[TMPC_NY], tmpc_real y[TMPC_NY]);
void plant_update(tmpc_real x[TMPC_NX], const tmpc_real lam[TMPC_NV],
                  const tmpc_real u[TMPC_NU], const tmpc_real w[TMPC_NX]);
void scenario_record(int n, tmpc_real (*ys)[TMPC_NY], tmpc_real (*lams)[TMPC_NV],
                     tmpc_real (*xs)[TMPC_NX]);
{ref_decl}#endif
"""
    src = f"""/* Closed-loop scenario of the harness (generated):
 * the design's LPV model as the plant. */
#include "scenario.h"
#include "tubempc_data.h"

#define SCEN_NW {W.shape[0]}
#define SCEN_NVV {V.shape[0]}
const tmpc_real scenario_xhat0[TMPC_NX] = {{{", ".join(r(v) for v in sc.xhat0)}}};
static const tmpc_real scenario_x0[TMPC_NX] = {{{", ".join(r(v) for v in sc.x0)}}};
static const tmpc_real scen_W[SCEN_NW * TMPC_NX] TMPC_ROM = {{
    {", ".join(r(v) for v in W.ravel())}}};
static const tmpc_real scen_V[SCEN_NVV * TMPC_NY] TMPC_ROM = {{
    {", ".join(r(v) for v in V.ravel())}}};
static uint32_t scen_rng;
{ref_src}
static uint32_t xorshift32(void)
{{
    uint32_t x = scen_rng;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    scen_rng = x;
    return x;
}}

/* uniform in [0, 1): 24 random bits times 2^-24, exact in float and double */
static tmpc_real uniform(void)
{{
    return (tmpc_real)(xorshift32() >> 8) * (tmpc_real)5.9604644775390625e-08;
}}

static void convex_weights(tmpc_real *mu, unsigned n)
{{
    tmpc_real s = (tmpc_real)0;
    unsigned i;
    for (i = 0; i < n; ++i) {{
        mu[i] = uniform() + (tmpc_real)1e-3;
        s += mu[i];
    }}
    for (i = 0; i < n; ++i) {{
        mu[i] = mu[i] / s;
    }}
}}

static void combine(const tmpc_real *verts, unsigned nverts, unsigned dim, tmpc_real *out)
{{
    tmpc_real mu[SCEN_NW > SCEN_NVV ? SCEN_NW : SCEN_NVV];
    unsigned i, d;
    convex_weights(mu, nverts);
    for (d = 0; d < dim; ++d) {{
        out[d] = (tmpc_real)0;
        for (i = 0; i < nverts; ++i) {{
            out[d] += mu[i] * TMPC_RD_REAL(&verts[i * dim + d]);
        }}
    }}
}}

void scenario_reset(tmpc_real x[TMPC_NX])
{{
    unsigned i;
    scen_rng = {int(sc.seed) & 0xFFFFFFFF or 1}u;
    for (i = 0; i < TMPC_NX; ++i) {{
        x[i] = scenario_x0[i];
    }}
}}

void scenario_draw(unsigned k, tmpc_real lam[TMPC_NV], tmpc_real w[TMPC_NX],
                   tmpc_real v[TMPC_NY])
{{
    unsigned j;
    if (k % 4u == 3u) {{ /* a vertex of the simplex */
        unsigned pick = (unsigned)(xorshift32() % TMPC_NV);
        for (j = 0; j < TMPC_NV; ++j) {{
            lam[j] = (j == pick) ? (tmpc_real)1 : (tmpc_real)0;
        }}
    }} else {{
        convex_weights(lam, TMPC_NV);
    }}
    combine(scen_W, SCEN_NW, TMPC_NX, w);
    combine(scen_V, SCEN_NVV, TMPC_NY, v);
}}

void plant_output(const tmpc_real x[TMPC_NX], const tmpc_real lam[TMPC_NV],
                  const tmpc_real v[TMPC_NY], tmpc_real y[TMPC_NY])
{{
    unsigned l, k, j;
    for (l = 0; l < TMPC_NY; ++l) {{
        tmpc_real s = (tmpc_real)0;
        for (j = 0; j < TMPC_NV; ++j) {{
            for (k = 0; k < TMPC_NX; ++k) {{
                s += lam[j] * TMPC_RD_REAL(&tmpc_tab_C[(j * TMPC_NY + l) * TMPC_NX + k]) * x[k];
            }}
        }}
        y[l] = s + v[l];
    }}
}}

void plant_update(tmpc_real x[TMPC_NX], const tmpc_real lam[TMPC_NV],
                  const tmpc_real u[TMPC_NU], const tmpc_real w[TMPC_NX])
{{
    tmpc_real xn[TMPC_NX];
    unsigned i, k, j, m;
    for (i = 0; i < TMPC_NX; ++i) {{
        tmpc_real s = (tmpc_real)0;
        for (j = 0; j < TMPC_NV; ++j) {{
            for (k = 0; k < TMPC_NX; ++k) {{
                s += lam[j] * TMPC_RD_REAL(&tmpc_tab_A[(j * TMPC_NX + i) * TMPC_NX + k]) * x[k];
            }}
            for (m = 0; m < TMPC_NU; ++m) {{
                s += lam[j] * TMPC_RD_REAL(&tmpc_tab_B[(j * TMPC_NX + i) * TMPC_NU + m]) * u[m];
            }}
        }}
        xn[i] = s + w[i];
    }}
    for (i = 0; i < TMPC_NX; ++i) {{
        x[i] = xn[i];
    }}
}}

void scenario_record(int n, tmpc_real (*ys)[TMPC_NY], tmpc_real (*lams)[TMPC_NV],
                     tmpc_real (*xs)[TMPC_NX])
{{
    tmpc_state st;
    tmpc_real x[TMPC_NX], w[TMPC_NX], v[TMPC_NY], u[TMPC_NU];
    int k;
    unsigned i;
    scenario_reset(x);
    tmpc_init(&st, scenario_xhat0);
    for (k = 0; k < n; ++k) {{
{ref_set}        scenario_draw((unsigned)k, lams[k], w, v);
        plant_output(x, lams[k], v, ys[k]);
        for (i = 0; i < TMPC_NX; ++i) {{
            xs[k][i] = x[i];
        }}
        (void)tmpc_step(&st, ys[k], lams[k], u);
        plant_update(x, lams[k], u, w);
    }}
}}
"""
    return head, src


LOOP_C = r"""/* Closed loop of the harness (generated): one line per step,
 *   S <k> <status> <stage> <y..> <lam..> <u..> <xhat_next..>   (values as hex bit patterns)
 *   T <ticks>                                                  (target timer, 0 if none)
 * and "E <steps>" at the end. Hex keeps the comparison across targets exact. */
#include <string.h>
#include "tubempc.h"
#include "scenario.h"
#include "platform.h"

static char line[16 + 2 * sizeof(tmpc_real) * (2 * TMPC_NY + TMPC_NV + TMPC_NU + TMPC_NX)
                 + (TMPC_NY + TMPC_NV + TMPC_NU + TMPC_NX) + 16];
static unsigned pos;

static void put_char(char c) { line[pos++] = c; }

static void put_hex_bytes(const unsigned char *b, unsigned n)
{
    static const char digits[] = "0123456789abcdef";
    while (n > 0u) {
        --n;
        put_char(digits[b[n] >> 4]);
        put_char(digits[b[n] & 15u]);
    }
}

static void put_u32(uint32_t v)
{
    unsigned char b[4];
    b[0] = (unsigned char)v; b[1] = (unsigned char)(v >> 8);
    b[2] = (unsigned char)(v >> 16); b[3] = (unsigned char)(v >> 24);
    put_hex_bytes(b, 4u);
}

static void put_reals(const tmpc_real *v, unsigned n)
{
    unsigned i;
    unsigned char b[sizeof(tmpc_real)];
    for (i = 0; i < n; ++i) {
        put_char(' ');
        memcpy(b, &v[i], sizeof b); /* little-endian on every target here */
        put_hex_bytes(b, (unsigned)sizeof b);
    }
}

static void flush_line(void)
{
    put_char('\n');
    put_char('\0');
    plat_puts(line);
    pos = 0;
}

int main(void)
{
    tmpc_state st;
    tmpc_real x[TMPC_NX], y[TMPC_NY], lam[TMPC_NV], w[TMPC_NX], v[TMPC_NY], u[TMPC_NU];
    unsigned k;
    plat_init();
    scenario_reset(x);
    tmpc_init(&st, scenario_xhat0);
    for (k = 0; k < SCEN_STEPS; ++k) {
        int status;
        unsigned stage = st.stage;
        uint32_t ticks;
        scenario_draw(k, lam, w, v);
        plant_output(x, lam, v, y);
#if TMPC_NR > 0
        scenario_reference(k, st.ref); /* tracking: the scenario's reference jumps */
#endif
        plat_mark_start();
        status = tmpc_step(&st, y, lam, u);
        ticks = plat_mark_stop();
        put_char('S'); put_char(' ');
        put_u32((uint32_t)k); put_char(' ');
        put_char((char)('0' + status)); put_char(' ');
        put_u32((uint32_t)stage);
        put_reals(y, TMPC_NY);
        put_reals(lam, TMPC_NV);
        put_reals(u, TMPC_NU);
        put_reals(st.xhat, TMPC_NX);
        flush_line();
        put_char('T'); put_char(' ');
        put_u32(ticks);
        flush_line();
        plant_update(x, lam, u, w);
    }
    put_char('E'); put_char(' ');
    put_u32((uint32_t)SCEN_STEPS);
    flush_line();
    plat_exit(0);
    return 0;
}
"""
