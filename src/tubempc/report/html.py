"""``tubempc report DESIGN --out DIR``: one self-contained HTML page about a design.

The page (``DIR/report.html``) needs nothing but itself: the figures are inline SVG, the style
is inline, there are no scripts from elsewhere and no external links. It shows the system, every
stage's gains, tubes and regions, the explicit-law partition coloured by region and the value
function, the domain of attraction with its ratio to X, the certificate as a table of conditions
and margins (positive = holds), and a closed loop from a start the user gives. The figures are
also written as files (``--format svg``, ``pdf`` or ``png``) for papers.

A tiny inline script records, in the ``data-errors`` and ``data-svgs`` attributes of ``<body>``,
the script errors seen and the number of SVG figures laid out once the page has loaded, so a
headless browser can check that the page rendered (``chromium --headless --dump-dom``).
"""

from __future__ import annotations

import html
import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tubempc._files import atomic_write_bytes
from tubempc.errors import DimensionError

__all__ = ["build_report", "FORMATS", "default_start"]

FORMATS = ("svg", "pdf", "png")

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: .2em; } h2 { border-bottom: 1px solid #ddd;
     padding-bottom: .2em; margin-top: 1.8em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f3f3f3; } td.l, th.l { text-align: left; }
tr.fail td { background: #fde0dd; }
pre { background: #f7f7f7; padding: .5em; overflow-x: auto; font-size: .88em; }
figure { margin: 1em 0; } figure svg { max-width: 100%; height: auto; }
figcaption { font-size: .9em; color: #555; }
.ok { color: #1a7f37; font-weight: 600; } .bad { color: #b42318; font-weight: 600; }
.note { color: #555; font-size: .92em; }
"""

_PROBE = """<script>
(function () {
  var errors = 0;
  window.addEventListener("error", function () { errors += 1; });
  window.addEventListener("load", function () {
    var laid = 0, svgs = document.querySelectorAll("figure svg");
    for (var i = 0; i < svgs.length; i++) {
      var r = svgs[i].getBoundingClientRect();
      if (r.width > 50 && r.height > 50) { laid += 1; }
    }
    document.body.setAttribute("data-errors", String(errors));
    document.body.setAttribute("data-svgs", String(laid));
  });
})();
</script>"""


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _matrix(M: Any) -> str:
    return _esc(np.array2string(np.atleast_2d(np.asarray(M, dtype=float)), precision=5,
                                suppress_small=True, max_line_width=90))


def _svg(fig: Any) -> str:
    """The figure as inline SVG (no XML prolog, no fixed size: it scales to the page)."""
    import matplotlib
    import matplotlib.pyplot as plt

    buf = io.StringIO()
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", bbox_inches="tight")
    plt.close(fig)
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    return re.sub(r'(<svg[^>]*?)\s(width|height)="[^"]*"', r"\1", text, count=2)


def _save(fig: Any, path: Path) -> None:
    """Save for papers: text kept as text (SVG) and TrueType fonts embedded (PDF)."""
    import matplotlib

    with matplotlib.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
        fig.savefig(path, dpi=150, bbox_inches="tight")


def default_start(design: Any, domain: list[Any]) -> np.ndarray:
    """A start in the stage-1 domain, far from the origin: the domain vertex of largest norm,
    moved 10 % towards the centre of the largest region (the domain is convex)."""
    V = np.vstack([np.asarray(R.vertices) for R in domain])
    far = V[int(np.argmax(np.linalg.norm(V, axis=1)))]
    biggest = max(domain, key=lambda R: R.volume)
    centre = biggest.chebyshev()[0]
    return 0.9 * far + 0.1 * np.asarray(centre)


def _where(c: Any) -> str:
    return f"stage {c.stage}" + ("" if c.vertex is None else f", vertex {c.vertex}")


def _area(P: Any) -> float:
    """The area of a 2-D polytope from its ordered vertices (shoelace)."""
    V = np.asarray(P.vertices)
    if V.shape[0] < 3:
        return 0.0
    c = V.mean(axis=0)
    V = V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]
    x, y = V[:, 0], V[:, 1]
    return float(0.5 * abs(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def _certificate_rows(design: Any) -> tuple[str, str]:
    from tubempc.tolerances import CERTIFICATE_MARGIN

    by: dict[str, list[Any]] = {}
    for c in design.certificate:
        by.setdefault(c.name, []).append(c)
    summary = ["<table><tr><th class=l>condition</th><th>inclusions</th><th>min margin</th>"
               "<th class=l>worst at</th><th class=l>holds</th></tr>"]
    for name, cs in sorted(by.items()):
        w = min(cs, key=lambda c: c.margin)
        ok = w.margin >= CERTIFICATE_MARGIN
        summary.append(f"<tr class={'' if ok else 'fail'}><td class=l>{_esc(name)}</td>"
                       f"<td>{len(cs)}</td><td>{w.margin:.3e}</td><td class=l>{_where(w)}</td>"
                       f"<td class=l><span class={'ok' if ok else 'bad'}>"
                       f"{'yes' if ok else 'NO'}</span></td></tr>")
    summary.append("</table>")
    full = ["<table><tr><th class=l>condition</th><th>stage</th><th>vertex</th><th>margin</th>"
            "<th class=l>detail</th></tr>"]
    for c in design.certificate:
        cls = "" if c.margin >= CERTIFICATE_MARGIN else " class=fail"
        full.append(f"<tr{cls}><td class=l>{_esc(c.name)}</td><td>{c.stage}</td>"
                    f"<td>{'-' if c.vertex is None else c.vertex}</td><td>{c.margin:.3e}</td>"
                    f"<td class=l>{_esc(c.detail)}</td></tr>")
    full.append("</table>")
    return "\n".join(summary), "\n".join(full)


def _system_section(design: Any) -> str:
    s = design.system
    parts = [f"<p>{_esc(design.kind)} design: n<sub>x</sub> = {s.nx}, n<sub>u</sub> = {s.nu}, "
             f"n<sub>y</sub> = {s.ny}, {s.n_vertices} vertices, horizon {design.horizon}, "
             f"{design.n_stages} stage(s).</p>"]
    for j in range(s.n_vertices):
        parts.append(f"<p>vertex {j + 1}</p><pre>A{j + 1} =\n{_matrix(s.A[j])}\n"
                     f"B{j + 1} =\n{_matrix(s.B[j])}\nC{j + 1} =\n{_matrix(s.C[j])}</pre>")
    rows = []
    for name in ("X", "U", "W", "V"):
        lo, hi = getattr(s, name).bounding_box()
        rows.append(f"<tr><td class=l>{name}</td><td>{getattr(s, name).A.shape[0]}</td>"
                    f"<td class=l>{_esc(np.round(lo, 6).tolist())} .. "
                    f"{_esc(np.round(hi, 6).tolist())}</td></tr>")
    parts.append("<table><tr><th class=l>set</th><th>constraints</th><th class=l>bounding box"
                 "</th></tr>" + "".join(rows) + "</table>")
    parts.append(f"<pre>Q =\n{_matrix(design.Q)}\nR =\n{_matrix(design.R)}</pre>")
    return "\n".join(parts)


def _stages_section(design: Any) -> str:
    rows = ["<table><tr><th>stage</th><th class=l>L<sub>i</sub></th><th>|L<sub>i</sub>|"
            "<sub>2</sub></th><th class=l>K<sub>i</sub></th><th>regions</th>"
            "<th>area St<sub>i</sub></th><th>area Sb<sub>i</sub></th></tr>"]
    for i, st in enumerate(design.stages, start=1):
        n_reg = getattr(st.law, "n_regions", "on-line QP")
        area = ("-", "-")
        if design.system.nx == 2:
            area = (f"{_area(st.estimation_tube):.4g}", f"{_area(st.control_tube):.4g}")
        rows.append(f"<tr><td>{i}</td><td class=l><pre>{_matrix(st.L)}</pre></td>"
                    f"<td>{np.linalg.norm(st.L, 2):.4f}</td><td class=l><pre>{_matrix(st.K)}"
                    f"</pre></td><td>{n_reg}</td><td>{area[0]}</td><td>{area[1]}</td></tr>")
    rows.append("</table>")
    return "\n".join(rows)


@dataclass(frozen=True)
class _Parts:
    """What a design family contributes to the page: its stage table and figures."""

    summary: str
    stages_title: str
    stages_html: str
    figures: dict[str, tuple[str, Any]]
    stage_figures: tuple[str, ...]
    law_html: str
    law_figures: tuple[str, ...]
    domain_text: str
    loop_caption: str


def _tube_parts(design: Any, domain: list[Any]) -> _Parts:
    from tubempc.report import figures

    figs: dict[str, tuple[str, Any]] = {}
    if design.system.nx == 2:
        figs["sets"] = ("Constraint set X, the stage state regions, the terminal set and the "
                        "domain of attraction of stage 1.", figures.sets_figure(design, domain))
        figs["tubes"] = ("Estimation-error tubes St_i and control-error tubes Sb_i of every "
                         "stage; the initial error set X0_err lies in St_1.",
                         figures.tubes_figure(design))
        solutions = [st.law.solution for st in design.stages
                     if getattr(st.law, "solution", None) is not None]
        if solutions:
            figs["partition"] = ("The explicit law of every stage: its critical regions, one "
                                 "colour a region.", figures.partition_figure(design, solutions))
            figs["value"] = ("The optimal value of the stage-1 problem (white: outside the "
                             "domain).", figures.value_figure(solutions[0]))

    return _Parts(summary=repr(design), stages_title="gains, tubes, regions",
                  stages_html=_stages_section(design), figures=figs,
                  stage_figures=("tubes", "sets"), law_html="",
                  law_figures=("partition", "value"),
                  domain_text="Stage-1 domain (estimates from which the controller starts)",
                  loop_caption="x (yellow), xhat (red), xbar (blue), tubes around them; "
                               "inputs on the right.")


def _scheduled_parts(design: Any, domain: list[Any]) -> _Parts:
    """The scheduled family (docs/theory.md, "Scheduled tubes"): sets D_i, laws on P_i."""
    from tubempc.report import scheduled_figures as sf

    s = design.system
    N = design.n_stages
    figs: dict[str, tuple[str, Any]] = {}
    if s.nx == 2:
        figs["domains"] = ("The sets D_i of the observer state (D_1: the feasible starts "
                           "xhat0) down to the terminal set D_N, inside (X ∩ bounds) ⊖ St.",
                           sf.domains_figure(design))
        figs["tubes"] = ("Estimation tubes St_i of every stage; X0_err lies in St_1.",
                         sf.estimation_tubes_figure(design))
        figs["partition"] = ("The explicit law kappa_i of every stage over its domain P_i = "
                             "D_(i+1) ⊕ (-B U): its critical regions, one colour a region.",
                             sf.law_partitions_figure(design))
        figs["input"] = ("The stage-1 law u = kappa_1(p) over P_1 (applied at every vertex "
                         "point p_j = A_j xhat + L_j nu and mixed with the measured lam).",
                         sf.stage_input_figure(design))
    rows = ["<table><tr><th>stage</th><th>regions</th><th>area D<sub>i</sub></th>"
            "<th>area P<sub>i</sub></th><th>area St<sub>i</sub></th>"
            "<th>constraints D<sub>i</sub></th></tr>"]
    for st in design.stages:
        area = ("-", "-", "-")
        if s.nx == 2:
            area = (f"{_area(st.domain):.4g}", f"{_area(st.law_domain):.4g}",
                    f"{_area(st.estimation_tube):.4g}")
        rows.append(f"<tr><td>{st.index}</td><td>{st.law.n_regions}</td><td>{area[0]}</td>"
                    f"<td>{area[1]}</td><td>{area[2]}</td><td>{st.domain.A.shape[0]}</td>"
                    "</tr>")
    rows.append("</table>")
    gains = ["<table><tr><th>vertex j</th><th class=l>L<sub>j</sub></th>"
             "<th>|L<sub>j</sub>|<sub>2</sub></th></tr>"]
    for j, Lj in enumerate(design.observer_gains):
        gains.append(f"<tr><td>{j + 1}</td><td class=l><pre>{_matrix(Lj)}</pre></td>"
                     f"<td>{np.linalg.norm(Lj, 2):.4f}</td></tr>")
    gains.append("</table>")
    M = N - design.horizon - 1
    summary = (f"scheduled-tube design: {N} stages ({M} transient, horizon {design.horizon}, "
               f"terminal), regions {[st.law.n_regions for st in design.stages]}, min "
               f"certificate margin {design.min_margin:.3e}")
    stages_html = ("<p>Per-vertex observer gains L<sub>j</sub> (the on-line law applies "
                   "kappa_i at p_j = A_j xhat + L_j nu and mixes u = sum_j lam_j "
                   "kappa_i(p_j)):</p>" + "".join(gains) + "".join(rows))
    return _Parts(summary=summary, stages_title="observer gains, sets D_i, tubes, regions",
                  stages_html=stages_html, figures=figs, stage_figures=("domains", "tubes"),
                  law_html="<p>One explicit law a stage; the certificate checks every "
                           "region (K-X, K-U) and the covering of P_i.</p>",
                  law_figures=("partition", "input"),
                  domain_text="Stage-1 set D_1 (estimates xhat0 from which the controller "
                              "starts)",
                  loop_caption="x (yellow), xhat (red), St_i around xhat (cyan), the sets "
                               "D_i outlined; the applied input on the right.")


def _tracking_parts(design: Any, domain: list[Any]) -> _Parts:
    """The tracking family (docs/theory.md, "Tracking"): laws in (xhat, r), drawn at r0."""
    from tubempc.report import figures
    from tubempc.report import tracking as tr

    r0 = tr.reference_point(design)
    figs: dict[str, tuple[str, Any]] = {}
    if design.system.nx == 2:
        figs["sets"] = ("Constraint set X, the stage state regions, the terminal set, the "
                        "stage-1 domain (the same for every reference: r enters only the cost) "
                        "and the admissible steady states Mx Theta_s with the terminal set for "
                        "tracking Delta around the extreme ones.",
                        tr.steady_states_figure(design, domain))
        figs["tubes"] = ("Estimation-error tubes St_i and control-error tubes Sb_i of every "
                         "stage; X0_err lies in St_1.", figures.tubes_figure(design))
        sols = [tr.sliced_solution(st.law.solution, design.system.nx, r0)
                for st in design.stages]
        figs["partition"] = (f"The explicit law of every stage in (xhat, r), sliced at r = "
                             f"{np.round(r0, 4).tolist()}: the critical regions the slice "
                             f"meets (titles; the laws have "
                             f"{[st.law.n_regions for st in design.stages]} regions in "
                             "(xhat, r)), one colour a region.",
                             figures.partition_figure(design, sols))
    return _Parts(summary=repr(design), stages_title="gains, tubes, regions in (xhat, r)",
                  stages_html=_stages_section(design), figures=figs,
                  stage_figures=("tubes", "sets"), law_html=tr.tracking_parts_html(design),
                  law_figures=("partition",),
                  domain_text="Stage-1 domain (estimates from which the controller starts; "
                              "the same for every reference)",
                  loop_caption="the tracked outputs against the reference (dashed) and the "
                               "artificial steady state G theta the law aims at; the steps "
                               "of each reference level in the table above.")


#: design kind -> its page parts (default: the tube family's).
_FAMILY_PARTS = {"scheduled-tube": _scheduled_parts, "tracking-tube": _tracking_parts}


def build_report(design: Any, out: str | Path, *, x0: Any = None, xhat0: Any = None,
                 steps: int = 30, scenario: str = "random", seed: int = 0, fmt: str = "svg",
                 design_path: str | None = None) -> dict[str, Path]:
    """Write ``out/report.html`` and the figures ``out/fig-*.<fmt>``; return the paths.

    Parameters
    ----------
    design:
        A :class:`~tubempc.control.Design`, a scheduled design (its page shows the sets
        D_i, the per-stage law partitions over P_i and its certificate) or a tracking design
        (:mod:`tubempc.report.tracking`: laws sliced at the range's centre, the TR-*
        margins, a closed loop with reference jumps, each level held ``steps`` samples).
    out:
        The output folder (created).
    x0, xhat0:
        Start of the closed loop (default: :func:`default_start` for xhat0, x0 = xhat0).
    steps, scenario, seed:
        The closed loop: number of steps (a tracking design: steps per reference level),
        scenario (``constant``, ``random``, ``vertex``,
        ``adversarial``) and seed.
    fmt:
        Format of the figure files, one of :data:`FORMATS` (the page always embeds SVG).
    design_path:
        Shown in the page's title block.

    Raises
    ------
    DimensionError
        On a bad format, scenario, start or step count.
    """
    from tubempc._validation import as_vector
    from tubempc.control.report import MARGIN_CONVENTION
    from tubempc.sim import LPVPlant, scenarios, simulate
    from tubempc.sim.outputs import family_notes, run_figure, run_summary

    if fmt not in FORMATS:
        raise DimensionError(f"--format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    if scenario not in scenarios.SCENARIO_NAMES:
        raise DimensionError(f"scenario must be one of {', '.join(scenarios.SCENARIO_NAMES)}; "
                             f"got {scenario!r}")
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= 100_000:
        raise DimensionError(f"--steps must be in 1..100000, got {steps!r}")
    out = Path(out)
    sysm = design.system
    two_d = sysm.nx == 2
    tracking = getattr(design, "kind", None) == "tracking-tube"
    if tracking:
        from tubempc.report import tracking as tr

        domain, area = tr.tracking_domain(design)
    else:
        domain, area = design.domain_of_attraction(1)
    if xhat0 is None:
        xhat0 = default_start(design, domain)
    xhat0 = as_vector(xhat0, "--xhat0", sysm.nx)
    x0 = xhat0.copy() if x0 is None else as_vector(x0, "--x0", sysm.nx)
    if not sysm.X.contains(x0):
        raise DimensionError(f"--x0 {x0.tolist()} is outside the state constraint set X")
    controller = loop = design.controller(xhat0)
    run_steps, levels_html = steps, ""
    if tracking:
        from tubempc.tracking import ReferenceLoop

        levels, period = tr.reference_signal(design, steps)
        run_steps = period * len(levels)
        controller = loop = ReferenceLoop(controller, np.repeat(levels, period, axis=0))
    result = simulate(LPVPlant(sysm), controller, x0, xhat0, run_steps,
                      scenarios.scenario_for(scenario, design, controller),
                      rng=np.random.default_rng(seed))
    run = run_summary(result, design.Q, design.R)
    run.update(family_notes(design, result, xhat0))
    if tracking:
        from tubempc.sim.outputs import tracking_notes

        levels_html = tr.levels_table(design, tracking_notes(design, result, loop, levels,
                                                             period))

    parts = _FAMILY_PARTS.get(str(getattr(design, "kind", "")), _tube_parts)(design, domain)
    figs: dict[str, tuple[str, Any]] = dict(parts.figures)
    figs["loop"] = (f"Closed loop from x0 = {np.round(x0, 4).tolist()}, xhat0 = "
                    f"{np.round(xhat0, 4).tolist()}, {scenario} scenario (seed {seed}): "
                    f"{parts.loop_caption}",
                    run_figure(result, title=f"{scenario} scenario, seed {seed}",
                               loop=loop if tracking else None))
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    inline: dict[str, str] = {}
    for name, (_, fig) in figs.items():
        path = out / f"fig-{name}.{fmt}"
        _save(fig, path)
        written[f"fig-{name}"] = path
        inline[name] = _svg(fig)

    def figure(name: str) -> str:
        if name not in figs:
            return ""
        return (f"<figure id=fig-{name}>{inline[name]}<figcaption>{_esc(figs[name][0])}"
                "</figcaption></figure>")

    X_vol = float(sysm.X.volume) if sysm.nx <= 3 and sysm.X.is_bounded else float("nan")
    ratio = area / X_vol if X_vol > 0 else float("nan")
    if not sysm.X.is_bounded:
        X_text = ("X is unbounded (no ratio to X); the tightened state region (X ∩ bounds) "
                  f"⊖ St has measure {design.state_region.volume:.4g}, ratio <b>"
                  f"{area / design.state_region.volume:.4g}</b> (above 1 when the transient "
                  "tubes St_i, smaller than St, let D_1 reach beyond it)")
    else:
        X_text = f"X has measure {X_vol:.4g}; ratio to X <b>{ratio:.4g}</b>"
    cert_summary, cert_full = _certificate_rows(design)
    status = run["status_counts"]
    verdict = ("<span class=ok>every condition of Theorem 1 held</span>" if run["all_hold"]
               else f"<span class=bad>violations: {_esc(run['violations'])}; stopped: "
                    f"{_esc(run['stop_reason'])}</span>")
    title = f"tubempc design report{': ' + design_path if design_path else ''}"
    body = f"""
<h1>{_esc(title)}</h1>
<p class=note>{_esc(parts.summary)}</p>
<h2>System</h2>
{_system_section(design)}
<h2>Stages: {_esc(parts.stages_title)}</h2>
{parts.stages_html}
{"".join(figure(name) for name in parts.stage_figures)}
{"" if two_d else "<p class=note>The set figures are drawn for 2-state systems only.</p>"}
<h2>Explicit law</h2>
{parts.law_html}
{"".join(figure(name) for name in parts.law_figures)}
<h2>Domain of attraction</h2>
<p>{_esc(parts.domain_text)}: {len(domain)} region(s), measure {area:.4g}; {X_text}.</p>
<h2>Certificate</h2>
<p>{len(design.certificate)} inclusions certified by linear programs; min margin
{design.min_margin:.3e}. Margins: {_esc(MARGIN_CONVENTION)}.</p>
{cert_summary}
<details><summary>every inclusion</summary>
{cert_full}
</details>
<h2>Closed loop</h2>
<p>{run["steps"]} of {run["steps_requested"]} steps run; status {_esc(status)}; {verdict}.
True cost {run["true_cost"]:.4g}; nominal cost
{"undefined" if run["nominal_cost"] is None else format(run["nominal_cost"], ".4g")}.</p>
{levels_html}
{figure("loop")}
"""
    page = (f"<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8><title>{_esc(title)}"
            f"</title><style>{_STYLE}</style>{_PROBE}</head><body>{body}</body></html>\n")
    atomic_write_bytes(out / "report.html", page.encode())
    written["report"] = out / "report.html"
    return written
