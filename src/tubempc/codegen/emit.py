"""Write the C99 firmware of a design: header, step, tables, harness, Makefile, README.

:func:`export_c` is the public entry point (issue 7). The generated folder builds with
``make host|cortex-m4|cortex-m3|avr``; see the README written beside the sources and
docs/codegen.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc.codegen import _c_platform as plat
from tubempc.codegen._c_controller import controller_source
from tubempc.codegen._c_scenario import LOOP_C, _real, _scenario_sources
from tubempc.codegen._c_scheduled import SCHEDULED_API_H
from tubempc.codegen._c_tracking import TRACKING_API_H
from tubempc.codegen._makefile import makefile_text, readme_text
from tubempc.codegen.compact import CompactTables, compact_tables, domain_inputs
from tubempc.codegen.tables import (
    PRECISIONS,
    SCHEDULED_FAMILY,
    TRACKING_FAMILY,
    CodegenError,
    FirmwareTables,
    firmware_tables,
)

__all__ = ["LAYOUTS", "TARGETS", "LoopScenario", "export_c", "ExportResult"]

#: Build targets of the generated Makefile.
TARGETS = ("host", "cortex-m4", "cortex-m3", "avr")
#: Table layouts (tubempc.codegen.compact; "lattice": tubempc.codegen.lattice).
LAYOUTS = ("regions", "domain", "lattice")


@dataclass(frozen=True)
class LoopScenario:
    """The closed loop the harness (``loop.c``) runs on every target.

    The plant is the design's own LPV model driven by a xorshift32 stream (seeded by ``seed``):
    every fourth step a vertex of the simplex, otherwise normalised uniform weights; ``w`` and
    ``v`` are random convex combinations of the vertices of ``W`` and ``V`` times ``noise``.
    Tracking family: the reference of step k is ``reference[(k // reference_period) %
    len(reference)]`` (piecewise constant, jumping every ``reference_period`` steps; see
    :meth:`reference_at`), held in the state by ``tmpc_set_reference`` before each step.
    """

    xhat0: tuple[float, ...]
    x0: tuple[float, ...]
    steps: int = 200
    seed: int = 12345
    noise: float = 1.0
    reference: tuple[tuple[float, ...], ...] = ()
    reference_period: int = 0

    def reference_at(self, k: int) -> np.ndarray:
        """The reference the harness uses at step ``k`` (tracking family)."""
        if not self.reference:
            raise CodegenError("this scenario has no reference schedule (not a tracking "
                               "design)")
        return np.array(self.reference[(int(k) // self.reference_period)
                                       % len(self.reference)], dtype=float)


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_c` wrote."""

    outdir: Path
    files: tuple[Path, ...]
    target: str
    precision: str
    tables: FirmwareTables
    compact: CompactTables
    scenario: LoopScenario


def _array(name: str, ctype: str, values: Any, per_line: int, fmt: Any) -> str:
    flat = list(np.asarray(values).reshape(-1))
    if not flat:  # C has no empty arrays; the code never reads this element
        flat = [0]
    items = [fmt(v) for v in flat]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    body = ",\n    ".join(lines)
    return f"const {ctype} {name}[{len(flat)}] TMPC_ROM = {{\n    {body}\n}};\n"


_REAL_TABLES = ("A", "B", "C", "L", "safe_input", "hp_normal", "hp_offset", "law_F", "law_f")
#: The tracking family's reference range (normalised rows) and initial reference.
_TRACKING_TABLES = ("ref_A", "ref_b", "ref_default")
_INDEX_TABLES = ("stage_root", "node_hp", "node_children", "leaf_start", "leaf_items",
                 "row_start", "row_hp")


#: Layout "lattice": no tree, no region rows (tubempc.codegen.lattice).
_LATTICE_INDEX_TABLES = ("dom_start", "dom_hp", "lat_law_start", "lat_law", "lat_term_start",
                         "lat_bits_start")


def _index_tables(c: CompactTables) -> tuple[str, ...]:
    if c.layout == "lattice":
        return _LATTICE_INDEX_TABLES
    if c.layout == "domain":
        return tuple(n for n in _INDEX_TABLES if n != "node_hp") + ("dom_start", "dom_hp",
                                                                    "region_law")
    return _INDEX_TABLES + ("region_law",)


def _real_tables(c: CompactTables, t: FirmwareTables | None = None) -> tuple[str, ...]:
    extra = _TRACKING_TABLES if t is not None and t.family == TRACKING_FAMILY else ()
    return _REAL_TABLES + (("node_coef", "node_q") if c.layout == "domain" else ()) + extra


def _table(t: FirmwareTables, c: CompactTables, name: str) -> np.ndarray:
    if name == "node_children":
        return c.node_children_c
    return np.asarray(getattr(c, name) if hasattr(c, name) else getattr(t, name))


def _index_bits(t: FirmwareTables, c: CompactTables) -> int:
    biggest = max(int(np.max(np.abs(_table(t, c, n)), initial=0)) for n in _index_tables(c))
    biggest = max(biggest, t.n_nodes, t.n_leaves + 1, t.n_regions + 1)
    return 16 if biggest < 2 ** 15 - 1 else 32


_TUBE_DOCS = ("xhat outside the law's domain; the observer ran, stage advanced", """\
/* The input law of `stage` (1..TMPC_NSTAGES) at xhat: u = ubar_0 + K_i (xhat - xbar_0) with
 * (xbar_0, ubar_0) the explicit law. Returns TMPC_OK, TMPC_INFEASIBLE (u untouched) or
 * TMPC_BAD_INPUT (bad stage or NULL). */""")
_SCHEDULED_DOCS = ("""a vertex point A_j xhat + L_j nu is outside the stage law's
                              domain; the observer ran, stage advanced""", """\
/* The explicit law kappa_i of `stage` (1..TMPC_NSTAGES) at the point p = xhat (the scheduled
 * family evaluates it at p_j = A_j xhat + L_j nu). Returns TMPC_OK, TMPC_INFEASIBLE (u
 * untouched) or TMPC_BAD_INPUT (bad stage or NULL). */""")


_TRACKING_DOCS = ("(xhat, r) outside the stage law's domain; the observer ran, stage "
                  "advanced", """\
/* The input law of `stage` (1..TMPC_NSTAGES) at the point p = (xhat, r) (TMPC_NP = NX + NR
 * values): u = ubar_0 + K_i (xhat - xbar_0) with (xbar_0, ubar_0) the explicit law in (xhat, r).
 * Returns TMPC_OK, TMPC_INFEASIBLE (u untouched) or TMPC_BAD_INPUT (bad stage or NULL). */""")


def _header(t: FirmwareTables, precision: str) -> str:
    real = "double" if precision == "float64" else "float"
    scheduled = t.family == SCHEDULED_FAMILY
    tracking = t.family == TRACKING_FAMILY
    infeasible, law_doc = (_SCHEDULED_DOCS if scheduled else
                           _TRACKING_DOCS if tracking else _TUBE_DOCS)
    ref_field = ("\n    tmpc_real ref[TMPC_NR];   /* the reference tmpc_step uses "
                 "(tmpc_set_reference) */" if tracking else "")
    extra_api = SCHEDULED_API_H if scheduled else TRACKING_API_H if tracking else ""
    return f"""/* tubempc firmware API (generated by tubempc.codegen, do not edit).
 * One controller, family {t.family}: {t.n_stages} stages, {t.n_regions} regions
 * ({list(t.regions_per_stage)}), {precision}. See README.md. */
#ifndef TUBEMPC_H
#define TUBEMPC_H
#include <stdint.h>

#define TMPC_NX {t.nx}        /* states */
#define TMPC_NU {t.nu}        /* inputs */
#define TMPC_NY {t.ny}        /* measured outputs */
#define TMPC_NV {t.nv}        /* vertices of the LPV model (scheduling weights) */
#define TMPC_NSTAGES {t.n_stages}  /* stages of the tube sequence */
#define TMPC_FLOAT64 {1 if precision == "float64" else 0}
#define TMPC_FAMILY_SCHEDULED {1 if scheduled else 0}  /* 1: scheduled-tube */
#define TMPC_FAMILY_TRACKING {1 if tracking else 0}  /* 1: tracking-tube (reference input) */
#define TMPC_NR {t.nr}        /* references (tracking family; 0 otherwise) */
#define TMPC_NP {t.np_}        /* dimension of the laws' point: xhat, or (xhat, r) */

typedef {real} tmpc_real;

/* Status of a step; on every status but TMPC_OK, u is the design's safe input. */
#define TMPC_OK 0          /* u from the explicit law of the stage */
#define TMPC_INFEASIBLE 1  /* {infeasible} */
#define TMPC_BAD_INPUT 2   /* NaN/Inf in y or lam, lam off the simplex, a NULL pointer
                              (tracking: r not finite or outside the reference range):
                              estimate and stage unchanged */

typedef struct {{
    tmpc_real xhat[TMPC_NX]; /* the estimate the next step uses */
    uint16_t stage;          /* the 1-based stage the next step uses */{ref_field}
}} tmpc_state;

/* Start at the estimate xhat0 (NULL: the origin) and stage 1. */
void tmpc_init(tmpc_state *state, const tmpc_real xhat0[TMPC_NX]);

/* One sample: measured y and scheduling weights lam in, u out; returns the status. */
int tmpc_step(tmpc_state *state, const tmpc_real y[TMPC_NY], const tmpc_real lam[TMPC_NV],
              tmpc_real u[TMPC_NU]);

{law_doc}
int tmpc_law(unsigned stage, const tmpc_real xhat[TMPC_NP], tmpc_real u[TMPC_NU]);

/* The 0-based input law whose region holds the point, -1 if none, -2 on bad arguments. */
int tmpc_locate(unsigned stage, const tmpc_real xhat[TMPC_NP]);
{extra_api}
#endif
"""


def _data_header(t: FirmwareTables, c: CompactTables, precision: str) -> str:
    bits = _index_bits(t, c)
    biggest = max(_table(t, c, n).size for n in _real_tables(c, t) + _index_tables(c))
    if c.lat_bits is not None:  # byte offsets into the lattice's bit sets
        biggest = max(biggest, c.lat_bits.size)
    uoff = "uint16_t" if biggest < 2 ** 16 else "uint32_t"
    rd_idx = "pgm_read_word" if bits == 16 else "pgm_read_dword"
    externs = "".join(f"extern const tmpc_real tmpc_tab_{n}[] TMPC_ROM;\n"
                      for n in _real_tables(c, t))
    externs += "".join(f"extern const tmpc_index tmpc_tab_{n}[] TMPC_ROM;\n"
                       for n in _index_tables(c))
    lattice = ""
    if c.layout == "lattice":
        externs += "extern const uint8_t tmpc_tab_lat_bits[] TMPC_ROM;\n"
        lattice = ("/* layout lattice: the most distinct laws of a stage (tmpc_locate's work "
                   "array) */\n"
                   f"#define TMPC_LAT_MAX_LAWS {_lattice_max_laws(c)}\n")
    return f"""/* tubempc firmware tables (generated, internal). */
#ifndef TUBEMPC_DATA_H
#define TUBEMPC_DATA_H
#include <stdint.h>
#include "tubempc.h"

#if defined(__AVR__)
#if TMPC_FLOAT64
#error "float64 firmware is not available on AVR: avr-gcc's double is 32-bit; export float32"
#endif
#include <avr/pgmspace.h>
#define TMPC_ROM PROGMEM  /* tables in flash; 2 KB of RAM could not hold them */
#define TMPC_RD_REAL(p) pgm_read_float(p)
#define TMPC_RD_IDX(p) ((tmpc_index){rd_idx}(p))
#define TMPC_RD_BYTE(p) pgm_read_byte(p)
#else
#define TMPC_ROM          /* const tables go to flash (.rodata) on Cortex-M */
#define TMPC_RD_REAL(p) (*(p))
#define TMPC_RD_IDX(p) (*(p))
#define TMPC_RD_BYTE(p) (*(p))
#endif

typedef int{bits}_t tmpc_index;
typedef {uoff} tmpc_uoff;

#define TMPC_MAX_DEPTH {c.max_depth}
/* region membership H x - h <= tol and the simplex check (tubempc.tolerances) */
#define TMPC_REGION_TOL ((tmpc_real){_real(t.region_tol(precision), precision)})
#define TMPC_SIMPLEX_TOL ((tmpc_real){_real(t.simplex_tol(precision), precision)})
{_reference_defines(t, precision)}{lattice}
{externs}
#endif
"""


def _reference_defines(t: FirmwareTables, precision: str) -> str:
    """The tracking family's reference check: rows of the range and the tolerance of
    TrackingController (CONTAINS_TOL; float32: the region tolerance's rounding allowance
    relative to the range's size, as r is rounded when sent)."""
    if t.family != TRACKING_FAMILY:
        return ""
    from tubempc.tolerances import CODEGEN_FLOAT32_REGION_REL_TOL, CONTAINS_TOL

    scale = max(1.0, float(np.max(np.abs(t.ref_b))))
    tol = CONTAINS_TOL if precision == "float64" else max(
        CONTAINS_TOL, CODEGEN_FLOAT32_REGION_REL_TOL * scale)
    return (f"/* tracking: the reference range ref_A r <= ref_b (+ tol), {t.ref_b.size} rows */\n"
            f"#define TMPC_NREF_ROWS {t.ref_b.size}\n"
            f"#define TMPC_REF_TOL ((tmpc_real){_real(tol, precision)})\n")


def _data_source(t: FirmwareTables, c: CompactTables, precision: str) -> str:
    parts = ["/* tubempc firmware tables (generated by tubempc.codegen, do not edit). */\n",
             '#include "tubempc_data.h"\n\n']
    per = {"A": t.nx, "B": t.nu, "C": t.nx, "L": t.ny, "hp_normal": t.np_, "law_F": t.np_,
           "ref_A": max(t.nr, 1)}
    for n in _real_tables(c, t):
        parts.append(_array(f"tmpc_tab_{n}", "tmpc_real", _table(t, c, n),
                            max(per.get(n, 4), 4), lambda v: _real(v, precision)))
    for n in _index_tables(c):
        parts.append(_array(f"tmpc_tab_{n}", "tmpc_index", _table(t, c, n), 12,
                            lambda v: str(int(v))))
    if c.layout == "lattice":
        parts.append(_array("tmpc_tab_lat_bits", "uint8_t", c.lat_bits, 16,
                            lambda v: str(int(v))))
    return "".join(parts)


def _lattice_max_laws(c: CompactTables) -> int:
    return int(max(1, np.max(np.diff(c.lat_law_start), initial=1)))


def _default_scenario(design: Any) -> LoopScenario:
    """The origin; for the scheduled family the mean of D_1's vertices (a feasible start);
    for the tracking family :func:`tubempc.codegen.report.default_scenario`."""
    nx = design.system.nx
    if getattr(design, "kind", "") == TRACKING_FAMILY:
        from tubempc.codegen.report import default_scenario

        return default_scenario(design)
    if getattr(design, "kind", "") == SCHEDULED_FAMILY:
        x = tuple(float(v) for v in np.asarray(design.stages[0].domain.vertices).mean(axis=0))
        return LoopScenario(xhat0=x, x0=x)
    return LoopScenario(xhat0=(0.0,) * nx, x0=(0.0,) * nx)


def _check_scenario(sc: LoopScenario, nx: int, nr: int = 0) -> LoopScenario:
    from tubempc._validation import as_vector

    xhat0 = as_vector(sc.xhat0, "scenario.xhat0", nx)
    x0 = as_vector(sc.x0, "scenario.x0", nx)
    if not isinstance(sc.steps, int) or not 1 <= sc.steps <= 100_000:
        raise CodegenError(f"scenario.steps must be an integer in 1..100000, got {sc.steps!r}")
    levels: tuple[tuple[float, ...], ...] = ()
    if nr:
        arr = np.asarray(sc.reference, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != nr or arr.shape[0] < 1 \
                or not np.all(np.isfinite(arr)):
            raise CodegenError(f"scenario.reference must be finite levels of shape (k, {nr}) "
                               f"with k >= 1 for a tracking design; got shape {arr.shape}")
        if isinstance(sc.reference_period, bool) or not isinstance(sc.reference_period, int) \
                or sc.reference_period < 1:
            raise CodegenError(f"scenario.reference_period must be an integer >= 1, got "
                               f"{sc.reference_period!r}")
        levels = tuple(tuple(map(float, row)) for row in arr)
    return LoopScenario(tuple(map(float, xhat0)), tuple(map(float, x0)), sc.steps,
                        int(sc.seed), float(sc.noise), levels,
                        int(sc.reference_period) if nr else 0)


def default_layout(target: str) -> str:
    """The table layout used when none is asked for: ``"domain"`` on AVR, else ``"regions"``."""
    return "domain" if target == "avr" else "regions"


def export_c(design: Any, outdir: str | Path, target: str = "host",
             precision: str = "float32", *, scenario: LoopScenario | None = None,
             layout: str | None = None) -> ExportResult:
    """Generate the C99 firmware of ``design`` into ``outdir``.

    Writes ``tubempc.h`` (the API), ``tubempc.c`` (the step), ``tubempc_data.[ch]`` (const
    tables, in PROGMEM on AVR), the harness (closed loop, platform files, simavr runner, host
    benchmark, fuzz driver), a ``Makefile`` (``make host|cortex-m4|cortex-m3|avr``, default
    ``target``) and a ``README.md``. Nothing is compiled here (see
    :mod:`tubempc.codegen.build`).

    Parameters
    ----------
    design:
        An :class:`~tubempc.control.OfflineTubeMPC` design (explicit laws) or a
        :class:`~tubempc.scheduled.ScheduledDesign` (the scheduled family: the step of
        :mod:`tubempc.codegen._c_scheduled`, same API, status codes and table formats, plus
        ``tmpc_act``) or a :class:`~tubempc.tracking.TrackingDesign` (the step of
        :mod:`tubempc.codegen._c_tracking`: laws in (xhat, r), ``tmpc_step_ref`` with the
        reference as an input, ``tmpc_step`` with the reference held in the state).
    outdir:
        Output folder (created).
    target:
        ``"host"``, ``"cortex-m4"``, ``"cortex-m3"`` or ``"avr"``: the Makefile's default.
    precision:
        ``"float32"`` or ``"float64"`` (not on AVR: avr-gcc's double is 32-bit).
    scenario:
        The closed loop of the harness (default: estimate and state at the origin).
    layout:
        ``"regions"`` (every region checked by its rows, exactly as
        :meth:`PWASolution.evaluate`) or ``"domain"`` (smaller: single-candidate leaves check
        the stage law's convex domain instead; see :mod:`tubempc.codegen.compact`) or
        ``"lattice"`` (smallest, single input only: no tree, the law as the max-min of its
        distinct pieces inside the stage's domain; see :mod:`tubempc.codegen.lattice`). Default
        (None): ``"domain"`` on AVR, where the 32 KB flash of the ATmega328P does not hold the
        case-1.1 law in the ``"regions"`` layout, ``"regions"`` elsewhere.

    Raises
    ------
    CodegenError
        Unknown target or precision, float64 on AVR, a baseline (on-line QP) design.
    """
    if target not in TARGETS:
        raise CodegenError(f"target must be one of {', '.join(TARGETS)}; got {target!r}")
    if precision not in PRECISIONS:
        raise CodegenError(f"precision must be one of {', '.join(PRECISIONS)}; got "
                           f"{precision!r}")
    if target == "avr" and precision == "float64":
        raise CodegenError("precision float64 is not available for target avr: avr-gcc's "
                           "double is 32-bit (use --precision float32)")
    tables = firmware_tables(design)
    if layout is None:
        layout = default_layout(target)
    if layout not in LAYOUTS:
        raise CodegenError(f"layout must be one of {', '.join(LAYOUTS)}; got {layout!r}")
    domains, verts = domain_inputs(design) if layout != "regions" else (None, None)
    compact = compact_tables(tables, precision, layout, domains, verts)
    sc = _check_scenario(scenario or _default_scenario(design), tables.nx, tables.nr)
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    scen_h, scen_c = _scenario_sources(tables, design, sc, precision)
    files = {
        "tubempc.h": _header(tables, precision),
        "tubempc.c": controller_source(layout, tables.family),
        "tubempc_data.h": _data_header(tables, compact, precision),
        "tubempc_data.c": _data_source(tables, compact, precision),
        "scenario.h": scen_h, "scenario.c": scen_c, "loop.c": LOOP_C,
        "platform.h": plat.PLATFORM_H, "platform_host.c": plat.PLATFORM_HOST_C,
        "platform_cortexm.c": plat.PLATFORM_CORTEXM_C, "cortexm.ld": plat.CORTEXM_LD,
        "platform_avr.c": plat.PLATFORM_AVR_C, "simavr_runner.c": plat.SIMAVR_RUNNER_C,
        "bench.c": plat.BENCH_C, "fuzz.c": plat.FUZZ_C, "batch.c": plat.BATCH_C,
        "minimal.c": plat.MINIMAL_C,
        "Makefile": makefile_text(target, precision),
        "README.md": readme_text(tables, compact, target, precision),
    }
    written = []
    for name, text in files.items():
        path = out / name
        path.write_text(text)
        written.append(path)
    return ExportResult(out, tuple(written), target, precision, tables, compact, sc)
