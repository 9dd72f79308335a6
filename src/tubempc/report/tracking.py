"""The design report of a tracking design (docs/theory.md, "Tracking"; docs/tracking.md).

The stage laws of a tracking design live in (xhat, r). Their feasible set in xhat is the same
for every reference (r enters only the cost, condition TR-R), so the report draws the stage-1
domain and the critical regions as *slices* at one reference r0 (the centre of the reference
range): the domain is exact for every r, the partition is that of r0. The closed loop runs a
reference signal with jumps: a reachable level, the top of the range (unreachable when the
admissible steady states end below it, as in case 1.1), the bottom and the centre, each held
for ``steps`` samples; the table gives each level's closest admissible steady state and where
the tracked output ended. The TR-* margins have their own table.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from tubempc.sets import Polytope
from tubempc.tolerances import CERTIFICATE_MARGIN

__all__ = ["reference_point", "tracking_domain", "sliced_solution", "reference_signal",
           "tracking_parts_html", "steady_states_figure", "levels_table"]

#: Slices thinner than this (Chebyshev radius, relative to the range of the domain) are
#: boundaries of the 3-D regions, not 2-D pieces of the partition.
_SLICE_RADIUS_REL = 1e-9


def reference_point(design: Any) -> np.ndarray:
    """r0: the centre of the reference range's bounding box (inside it: the range is convex)."""
    lo, hi = design.reference_range.bounding_box()
    r0 = 0.5 * (np.asarray(lo, float) + np.asarray(hi, float))
    if not design.reference_range.contains(r0):
        r0 = np.asarray(design.reference_range.interior_point(), dtype=float)
    return r0


def sliced_solution(solution: Any, n: int, r0: np.ndarray) -> Any:
    """The critical regions of a law in (xhat, r) at r = r0, as full-dimensional polytopes in
    xhat (an object with ``.regions``, each with ``H``, ``h``, as the report's figures read)."""
    regions = []
    for reg in solution.regions:
        H = np.asarray(reg.H, dtype=float)
        P = Polytope(H[:, :n], np.asarray(reg.h, dtype=float) - H[:, n:] @ r0)
        if P.is_empty:
            continue
        _, radius = P.chebyshev()
        if radius > _SLICE_RADIUS_REL:
            regions.append(SimpleNamespace(H=np.asarray(P.A), h=np.asarray(P.b), polytope=P))
    return SimpleNamespace(regions=regions)


def tracking_domain(design: Any) -> tuple[list[Polytope], float]:
    """The stage-1 domain in xhat (the same for every reference) as the regions of the slice
    at r0, and its measure."""
    sl = sliced_solution(design.stages[0].law.solution, design.system.nx,
                         reference_point(design))
    domain = [r.polytope for r in sl.regions]
    return domain, float(sum(P.volume for P in domain))


def reference_signal(design: Any, steps: int) -> tuple[np.ndarray, int]:
    """Levels (L, nr) and the hold ``steps`` of the report's closed loop: halfway between the
    centre of the admissible outputs G Theta_s and r0 (reachable when both are), the top
    corner of the range's box, its bottom corner, and r0 (each clipped into the range)."""
    lo, hi = (np.asarray(a, float) for a in design.reference_range.bounding_box())
    Vt = np.asarray(design.theta_set.vertices, dtype=float) @ np.asarray(design.steady.G).T
    mid_ok = 0.5 * (Vt.min(axis=0) + Vt.max(axis=0))
    candidates = [0.5 * (mid_ok + reference_point(design)), hi, lo, reference_point(design)]
    levels = []
    for c in candidates:
        c = np.clip(c, lo, hi)
        if not design.reference_range.contains(c):
            c = reference_point(design)
        levels.append(c)
    return np.array(levels), int(steps)


def _rounded(v: Any) -> Any:
    return None if v is None else [None if x is None else round(float(x), 4) for x in v]


def levels_table(design: Any, notes: dict[str, Any]) -> str:
    """HTML table of :func:`tubempc.sim.outputs.tracking_notes`' reference levels."""
    from tubempc.report.html import _esc

    rows = ["<table><tr><th>level</th><th class=l>r</th><th class=l>steps</th>"
            "<th class=l>closest admissible G theta_s(r)</th><th>|G theta_s - r|</th>"
            "<th class=l>E x at the end</th><th>|E x - G theta_s|</th></tr>"]
    for e in notes["reference_levels"]:
        d = e.get("distance_to_closest_at_end")
        r = np.round(e["reference"], 4).tolist()
        rows.append(f"<tr><td>{e['level']}</td><td class=l>{_esc(r)}</td>"
                    f"<td class=l>{_esc(e['steps'])}</td><td class=l>"
                    f"{_esc(np.round(e['closest_admissible_output'], 4).tolist())}</td>"
                    f"<td>{e['offset_to_reference']:.4g}</td><td class=l>"
                    f"{_esc(_rounded(e.get('tracked_output_at_end')))}</td>"
                    f"<td>{'-' if d is None else format(d, '.3g')}</td></tr>")
    rows.append("</table>")
    return "".join(rows)


def _tr_table(design: Any) -> str:
    from tubempc.report.html import _esc

    rows = ["<table><tr><th class=l>condition</th><th class=l>where</th><th>margin</th>"
            "<th class=l>inclusion</th><th class=l>holds</th></tr>"]
    for c in design.certificate:
        if not c.name.startswith("TR-"):
            continue
        ok = c.margin >= CERTIFICATE_MARGIN
        rows.append(f"<tr class={'' if ok else 'fail'}><td class=l>{_esc(c.name)}</td>"
                    f"<td class=l>{'-' if c.vertex is None else f'vertex {c.vertex}'}</td>"
                    f"<td>{c.margin:.3e}</td><td class=l>{_esc(c.detail)}</td>"
                    f"<td class=l><span class={'ok' if ok else 'bad'}>"
                    f"{'yes' if ok else 'NO'}</span></td></tr>")
    rows.append("</table>")
    return "".join(rows)


def tracking_parts_html(design: Any) -> str:
    """The tracking section: reference range, admissible steady states, the LPV mismatch at
    them, the terminal fraction and the TR-* margins (docs/theory.md's table)."""
    from tubempc.report.html import _esc, _matrix

    lo, hi = design.reference_range.bounding_box()
    Vt = np.asarray(design.theta_set.vertices, dtype=float)
    G = np.asarray(design.steady.G)
    outs = Vt @ G.T
    mism = design.info.get("steady_state_mismatch")
    return (f"<p>Tracked outputs y<sub>r</sub> = E x, E =</p><pre>"
            f"{_matrix(design.steady.tracked)}</pre><p>Steady states (xs, us) = (Mx, Mu) "
            f"theta:</p><pre>Mx =\n"
            f"{_matrix(design.steady.Mx)}\nMu =\n{_matrix(design.steady.Mu)}\nT =\n"
            f"{_matrix(design.offset_weight)}</pre>"
            f"<p>Reference range (box) {_esc(np.round(lo, 6).tolist())} .. "
            f"{_esc(np.round(hi, 6).tolist())}; admissible steady outputs G Theta_s "
            f"{_esc(np.round(outs.min(axis=0), 6).tolist())} .. "
            f"{_esc(np.round(outs.max(axis=0), 6).tolist())} (references beyond them are "
            f"unreachable: the loop goes to the closest admissible steady state); terminal "
            f"fraction alpha = {design.terminal_fraction:g} (Delta = alpha Xf); LPV mismatch "
            f"at the admissible steady states, max |(A_j - Abar) xs + (B_j - Bbar) us| per "
            f"vertex: {_esc(None if mism is None else np.round(mism, 6).tolist())}.</p>"
            f"<p>Tracking conditions (docs/theory.md, \"Tracking\"; LP margins, positive = "
            f"holds):</p>{_tr_table(design)}")


def steady_states_figure(design: Any, domain: list[Polytope]) -> Any:
    """The report's sets figure with the admissible steady states Mx Theta_s (a segment or a
    polygon) and Delta around its two extreme steady states."""
    from tubempc.report import figures

    fig = figures.sets_figure(design, domain)
    ax = fig.axes[0]
    Vt = np.asarray(design.theta_set.vertices, dtype=float)
    XS = Vt @ np.asarray(design.steady.Mx).T
    order = np.argsort(XS[:, 0])
    ax.plot(XS[order, 0], XS[order, 1], "-", color="#2ca02c", lw=2.5,
            label="admissible steady states Mx Theta_s")
    for j, xs in enumerate((XS[order[0]], XS[order[-1]])):
        D = design.delta
        V = np.asarray(D.vertices) + xs
        c = V.mean(axis=0)
        V = V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]
        ax.fill(V[:, 0], V[:, 1], facecolor="none", edgecolor="#2ca02c", ls=":", lw=1.0,
                label="xs ⊕ Delta" if j == 0 else None)
    if ax.get_legend() is not None:
        ax.get_legend().remove()
    figures._legend_below(ax)
    ax.set_title("constraint set, stage regions, domain (any r), steady states", fontsize=10)
    fig.tight_layout()
    return fig
