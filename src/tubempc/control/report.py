"""Describe a Design for people (``tubempc info``): sets, regions, certificate margins.

Tube, scheduled and tracking designs alike; ``describe(design)["family"]`` says which.
"""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from tubempc.control.design import Design
    from tubempc.scheduled import ScheduledDesign
    from tubempc.sets import Polytope

__all__ = ["describe", "format_description", "MARGIN_CONVENTION"]

#: The toolbox's one sign convention of margins (the same text as
#: :data:`tubempc.sim.MARGIN_CONVENTION`, which the simulation and campaign outputs state).
MARGIN_CONVENTION = ("margin > 0: the condition holds with that slack (distance to the nearest "
                     "face of the set, normalised rows); margin < 0: violated by that much")


def _set_summary(P: Polytope) -> dict[str, Any]:
    lb, ub = P.bounding_box()
    out: dict[str, Any] = {"constraints": int(P.A.shape[0]),
                           "box": [np.round(lb, 6).tolist(), np.round(ub, 6).tolist()]}
    if P.dim <= 3:
        out["volume"] = float(P.volume)
    return out


def _certificate_summary(design: Design | ScheduledDesign) -> dict[str, Any]:
    by_condition: dict[str, float] = defaultdict(lambda: float("inf"))
    for c in design.certificate:
        by_condition[c.name] = min(by_condition[c.name], float(c.margin))
    return {"margin_convention": MARGIN_CONVENTION, "conditions": len(design.certificate),
            "min_margin": float(design.min_margin),
            "min_margin_by_condition": dict(sorted(by_condition.items()))}


def _volume(P: Polytope) -> float | None:
    """The volume of a bounded polytope of dimension <= 3 (else None: not computed)."""
    if P.dim > 3 or not P.is_bounded:
        return None
    return float(P.volume)


def _describe_scheduled(design: ScheduledDesign) -> dict[str, Any]:
    """describe() of a scheduled design (docs/theory.md, "Scheduled tubes"): the sets D_i,
    P_i, St_i of every stage, D_1 against X, the certificate."""
    sysm = design.system
    N = design.n_stages
    stages = []
    for st in design.stages:
        entry: dict[str, Any] = {"stage": st.index, "law": st.law.kind,
                                 "regions": int(st.law.n_regions)}
        for name in ("domain", "law_domain", "estimation_tube"):
            entry[name] = _set_summary(getattr(st, name))
        stages.append(entry)
    D1 = design.stages[0].domain
    vol_d1, vol_x, vol_xs = _volume(D1), _volume(sysm.X), _volume(design.state_region)
    L = np.asarray(design.observer_gains, dtype=float)
    return {
        "kind": design.kind, "family": "scheduled", "nx": sysm.nx, "nu": sysm.nu,
        "ny": sysm.ny, "vertices": sysm.n_vertices, "horizon": design.horizon,
        "transient": N - design.horizon - 1, "n_stages": N,
        "observer_gains": L.tolist(),
        "norm_L_2": [float(np.linalg.norm(Lj, 2)) for Lj in L],
        "stages": stages,
        "domain_of_attraction": {
            "set": "D_1", "volume": vol_d1, "X_volume": vol_x,
            "ratio_to_X": None if vol_d1 is None or not vol_x else vol_d1 / vol_x,
            "X_bounded": bool(sysm.X.is_bounded),
            "tightened_volume": vol_xs,
            "ratio_to_tightened": None if vol_d1 is None or not vol_xs else vol_d1 / vol_xs},
        "terminal_set": _set_summary(design.terminal_set),
        "certificate": _certificate_summary(design),
        "info": dict(design.info),
    }


def _describe_tracking(design: Any) -> dict[str, Any]:
    """describe() of a tracking design (docs/theory.md, "Tracking"): the stages' laws in
    (xhat, r) and tubes, the reference range, the admissible steady states Theta_s (as the
    steady states (xs, us) = (Mx, Mu) theta and tracked outputs G theta they stand for) and the
    certificate (tube conditions and TR-*)."""
    sysm = design.system
    steady = design.steady
    V = np.asarray(design.theta_set.vertices, dtype=float)
    stages = []
    for st in design.stages:
        entry: dict[str, Any] = {"stage": st.index, "L": np.asarray(st.L).tolist(),
                                 "K": np.asarray(st.K).tolist(),
                                 "norm_L_2": float(np.linalg.norm(st.L, 2)),
                                 "law": st.law.kind, "regions": int(st.law.n_regions)}
        for name in ("estimation_tube", "control_tube", "state_region", "input_region"):
            entry[name] = _set_summary(getattr(st, name))
        stages.append(entry)

    def extent(M: np.ndarray) -> list[list[float]]:
        # the box of M theta over Theta_s: Theta_s is a polytope, so its vertices bound it
        img = V @ np.asarray(M, dtype=float).T
        return [np.round(img.min(axis=0), 6).tolist(), np.round(img.max(axis=0), 6).tolist()]

    return {
        "kind": design.kind, "family": "tracking", "nx": sysm.nx, "nu": sysm.nu,
        "ny": sysm.ny, "vertices": sysm.n_vertices, "horizon": design.horizon,
        "n_stages": design.n_stages, "n_reference": design.n_reference,
        "tracked": np.asarray(steady.tracked).tolist(),
        "offset_weight": np.asarray(design.offset_weight).tolist(),
        "terminal_fraction": float(design.terminal_fraction),
        "stages": stages,
        "reference_range": _set_summary(design.reference_range),
        "admissible_steady_states": {
            "set": "Theta_s", "n_theta": int(V.shape[1]), "constraints":
                int(design.theta_set.A.shape[0]), "vertices": np.round(V, 6).tolist(),
            "tracked_output": extent(steady.G), "state": extent(steady.Mx),
            "input": extent(steady.Mu)},
        "terminal_set": _set_summary(design.terminal_set),
        "delta": _set_summary(design.delta),
        "certificate": _certificate_summary(design),
        "info": dict(design.info),
    }


def describe(design: Design | ScheduledDesign) -> dict[str, Any]:
    """A JSON-able summary of ``design`` (any family: ``family`` says which)."""
    if getattr(design, "kind", None) == "scheduled-tube":
        return _describe_scheduled(design)
    if getattr(design, "kind", None) == "tracking-tube":
        return _describe_tracking(design)
    stages = []
    for i, st in enumerate(design.stages, start=1):
        entry: dict[str, Any] = {
            "stage": i, "L": np.asarray(st.L).tolist(), "K": np.asarray(st.K).tolist(),
            "norm_L_2": float(np.linalg.norm(st.L, 2)), "law": st.law.kind,
        }
        if hasattr(st.law, "n_regions"):
            entry["regions"] = st.law.n_regions
        for name in ("estimation_tube", "control_tube", "state_region", "input_region"):
            entry[name] = _set_summary(getattr(st, name))
        stages.append(entry)
    sysm = design.system
    return {
        "kind": design.kind, "family": "tube", "nx": sysm.nx, "nu": sysm.nu, "ny": sysm.ny,
        "vertices": sysm.n_vertices, "horizon": design.horizon, "stages": stages,
        "terminal_set": _set_summary(design.terminal_set),
        "certificate": _certificate_summary(design),
        "info": dict(design.info),
    }


def _set_line(name: str, s: dict[str, Any]) -> str:
    vol = f", volume {s['volume']:.4g}" if "volume" in s else ""
    return f"    {name:16s} {s['constraints']:3d} constraints, box {s['box'][0]} .. " \
           f"{s['box'][1]}{vol}"


def _certificate_lines(cert: dict[str, Any]) -> list[str]:
    lines = [f"certificate: {cert['conditions']} inclusions, min margin "
             f"{cert['min_margin']:.3e}  (margin > 0: holds, < 0: violated)"]
    for name, margin in cert["min_margin_by_condition"].items():
        lines.append(f"  {name:8s} min margin {margin:.3e}")
    return lines


def _format_scheduled(info: dict[str, Any]) -> str:
    def num(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.4g}"

    lines = [f"design: {info['kind']}  (family scheduled; nx={info['nx']}, nu={info['nu']}, "
             f"ny={info['ny']}, {info['vertices']} vertices; {info['n_stages']} stages = "
             f"{info['transient']} transient + horizon {info['horizon']} + terminal)",
             "observer gains: |L_j|_2 = "
             + ", ".join(f"{v:.4g}" for v in info["norm_L_2"])]
    for st in info["stages"]:
        lines.append(f"  stage {st['stage']}: law {st['law']}, {st['regions']} regions")
        for name, label in (("domain", "D_i"), ("law_domain", "P_i (law)"),
                            ("estimation_tube", "St_i")):
            lines.append(_set_line(label, st[name]))
    doa = info["domain_of_attraction"]
    ratio_x = num(doa["ratio_to_X"]) if doa["X_bounded"] else "n/a (X is unbounded)"
    lines.append(f"D_1 (the feasible starts xhat0): volume {num(doa['volume'])}; ratio to X "
                 f"{ratio_x}; ratio to the tightened state region (X ∩ state_bounds) ⊖ St "
                 f"{num(doa['ratio_to_tightened'])} (above 1 when the transient tubes St_i, "
                 "smaller than St, let D_1 reach beyond it)")
    lines.append("terminal set D_N:" + _set_line("", info["terminal_set"])[20:])
    found = info.get("info", {})
    if found.get("observer") == "given":
        lines.append("observer gains: given")
    elif "observer" in found:  # chosen by the family's synthesis (tubempc.scheduled.search)
        lines.append(f"synthesis: observer {found['observer']!s} (gain scale "
                     f"{found.get('gain_scale')}), transient {found.get('transient')}, "
                     f"{found.get('candidates')} candidates, start feasible "
                     f"{found.get('start_feasible')}")
    lines += _certificate_lines(info["certificate"])
    return "\n".join(lines)


def _format_tracking(info: dict[str, Any]) -> str:
    lines = [f"design: {info['kind']}  (family tracking; nx={info['nx']}, nu={info['nu']}, "
             f"ny={info['ny']}, {info['vertices']} vertices, horizon {info['horizon']}, "
             f"{info['n_stages']} stages, {info['n_reference']} tracked output(s) "
             f"E = {info['tracked']}, T = {info['offset_weight']}, terminal fraction "
             f"{info['terminal_fraction']:.4g})"]
    for st in info["stages"]:
        lines.append(f"  stage {st['stage']}: |L|_2 = {st['norm_L_2']:.4f}, K = {st['K']}, "
                     f"law {st['law']} in (xhat, r), {st['regions']} regions")
        for name in ("estimation_tube", "control_tube", "state_region", "input_region"):
            lines.append(_set_line(name, st[name]))
    rr = info["reference_range"]
    lines.append(f"reference range: {rr['constraints']} constraints, box {rr['box'][0]} .. "
                 f"{rr['box'][1]}")
    ss = info["admissible_steady_states"]
    lines.append(f"admissible steady states Theta_s: {ss['constraints']} constraints, "
                 f"{len(ss['vertices'])} vertices; tracked output G theta in "
                 f"{ss['tracked_output'][0]} .. {ss['tracked_output'][1]}, xs in "
                 f"{ss['state'][0]} .. {ss['state'][1]}, us in {ss['input'][0]} .. "
                 f"{ss['input'][1]} (a reference outside is unreachable: the loop goes to the "
                 "closest admissible steady state)")
    lines.append("terminal set Xf:" + _set_line("", info["terminal_set"])[20:])
    lines.append("Delta (alpha Xf):" + _set_line("", info["delta"])[20:])
    lines += _certificate_lines(info["certificate"])
    return "\n".join(lines)


def format_description(info: dict[str, Any]) -> str:
    """Render :func:`describe`'s output as text."""
    if info.get("family") == "scheduled":
        return _format_scheduled(info)
    if info.get("family") == "tracking":
        return _format_tracking(info)
    lines = [f"design: {info['kind']}  (nx={info['nx']}, nu={info['nu']}, ny={info['ny']}, "
             f"{info['vertices']} vertices, horizon {info['horizon']}, "
             f"{len(info['stages'])} stage(s))"]
    for st in info["stages"]:
        regions = f", {st['regions']} regions" if "regions" in st else ""
        lines.append(f"  stage {st['stage']}: |L|_2 = {st['norm_L_2']:.4f}, K = {st['K']}, "
                     f"law {st['law']}{regions}")
        for name in ("estimation_tube", "control_tube", "state_region", "input_region"):
            s = st[name]
            vol = f", volume {s['volume']:.4g}" if "volume" in s else ""
            lines.append(f"    {name:16s} {s['constraints']:3d} constraints, box "
                         f"{s['box'][0]} .. {s['box'][1]}{vol}")
    quality = info.get("info", {}).get("quality")
    if quality:
        lines.append(f"quality: {quality['summary']}")
    lines += _certificate_lines(info["certificate"])
    return "\n".join(lines)
