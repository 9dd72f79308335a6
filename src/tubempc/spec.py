"""TOML design specs: a system and a controller design, read with errors that name key and line.

A spec looks like::

    [system]
    A = [[[1, 1], [0, 0.9]], [[1, 1], [0, 1.1]]]   # one matrix per vertex
    B = [[1], [1]]                                 # one matrix: the same at every vertex
    C = [[1, 0], [0, 1]]
    X = { lower = [-50, -50], upper = [3, 3] }     # a box, or { A = [...], b = [...] }
    U = { lower = [-3], upper = [3] }
    W = { lower = [-0.1, -0.1], upper = [0.1, 0.1] }
    V = { lower = [-0.01, -0.01], upper = [0.01, 0.01] }

    [design]
    method = "offline-tube"        # or "mayne2006"
    Q = [[1, 0], [0, 1]]
    R = [[0.01]]
    horizon = 10
    stages = 5                     # offline-tube only
    initial_error = { lower = [-0.5, -0.5], upper = [0.5, 0.5] }

    [tubes]                        # optional: keyword options of tubempc.tubes.design_tubes

The scheduled family (:class:`tubempc.ScheduledTubeMPC`, docs/theory.md "Scheduled tubes")
is asked for with ``family = "scheduled"`` in ``[design]`` (the default, ``"tube"``, is the
family above); its ``[design]`` has Q, R, initial_error and optionally safe_input (no method,
horizon or stages), and its own keys live in ``[scheduled]``::

    [design]
    family = "scheduled"
    Q = [[1, 0], [0, 1]]
    R = [[0.01]]
    initial_error = { lower = [-0.01, -0.01], upper = [0.01, 0.01] }

    [scheduled]
    observer_gains = [[[0.05, 0], [0, 0]], ...]   # optional: (J, n, p) per vertex, or (n, p)
    transient = 8                                  # optional, >= 0 (default: searched)
    horizon = 0                                    # optional, >= 0 (default 0)
    state_bounds = { lower = [-1, -60], upper = [1, 2] }   # optional (required if X unbounded)
    terminal_region = { lower = [...], upper = [...] }     # optional
    starts = [[-0.3, -1.0]]                        # optional: estimates to make feasible

Without ``observer_gains`` (or ``transient``) the design is asked for with
``observer_gains=None`` (``transient=None``): chosen by the family's own synthesis
(:mod:`tubempc.scheduled.search`), which aims at making ``starts`` feasible.

The tracking family (:class:`tubempc.tracking.TrackingTubeMPC`, docs/theory.md "Tracking") is
asked for with ``family = "tracking"``; its ``[design]`` has Q (positive definite), R,
initial_error and optionally safe_input, the tubes are designed by
:func:`tubempc.tubes.design_tubes` with the ``[tubes]`` options as for the tube family, and its
own keys live in ``[tracking]``::

    [design]
    family = "tracking"
    Q = [[1, 0], [0, 1]]
    R = [[0.01]]
    initial_error = { lower = [-0.5, -0.5], upper = [0.5, 0.5] }

    [tracking]
    reference_range = { lower = [-30], upper = [3] }   # a bounded box or { A, b } in R^nr
    offset_weight = [[10]]                 # T (nr, nr), positive definite
    tracked = [[1, 0]]                     # optional: E (nr, nx) (default: C at the nominal)
    stages = 5                             # 1..MAX_HORIZON
    horizon = 10                           # optional (default 10)
    terminal_fraction = 0.5                # optional, in (0, 1] (default 0.5)
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tubempc.errors import EmptySetError, SpecError, TubeMPCError
from tubempc.tolerances import MAX_HORIZON

__all__ = ["DesignSpec", "read_spec", "parse_spec", "FAMILIES", "METHOD_SCHEDULED",
           "METHOD_TRACKING"]

_SECTIONS = {"system", "design", "tubes", "scheduled", "tracking"}
_SYSTEM_KEYS = {"A", "B", "C", "X", "U", "W", "V", "nominal"}
_DESIGN_KEYS = {"family", "method", "Q", "R", "horizon", "stages", "initial_error",
                "safe_input"}
_METHODS = ("offline-tube", "mayne2006")
#: ``[design] family``: the tube family (OfflineTubeMPC / the Mayne baseline, by ``method``)
#: or the scheduled family (ScheduledTubeMPC, options in ``[scheduled]``) or the tracking
#: family (TrackingTubeMPC, options in ``[tracking]``, tube options in ``[tubes]``).
FAMILIES = ("tube", "scheduled", "tracking")
_SCHEDULED_KEYS = ("observer_gains", "transient", "horizon", "state_bounds", "terminal_region",
                   "starts")
#: What ``DesignSpec.method`` holds for the scheduled family (its design kind).
METHOD_SCHEDULED = "scheduled-tube"
_TRACKING_KEYS = ("reference_range", "offset_weight", "tracked", "horizon", "stages",
                  "terminal_fraction")
#: What ``DesignSpec.method`` holds for the tracking family (its design kind).
METHOD_TRACKING = "tracking-tube"


@dataclass(frozen=True)
class DesignSpec:
    """A parsed spec: the system, the design keywords and the family's options.

    ``family`` is ``"tube"`` (``method`` ``"offline-tube"`` or ``"mayne2006"``, options in
    ``tube_options``) or ``"scheduled"`` (``method`` ``"scheduled-tube"``, options in
    ``scheduled_options``: the keyword arguments of :meth:`tubempc.ScheduledTubeMPC.design`)
    or ``"tracking"`` (``method`` ``"tracking-tube"``, options in ``tracking_options``: the
    keyword arguments of :meth:`tubempc.tracking.TrackingTubeMPC.design`, tube options in
    ``tube_options``).
    """

    system: Any
    method: str
    design: dict[str, Any]
    tube_options: dict[str, Any]
    family: str = "tube"
    scheduled_options: dict[str, Any] = field(default_factory=dict)
    tracking_options: dict[str, Any] = field(default_factory=dict)

    def build(self, progress: Any = None, synthesis_progress: Any = None,
              mapper: Any = None) -> Any:
        """Run the off-line design the spec describes and return the Design.

        ``progress`` reports the mpQP solves, ``synthesis_progress`` the tube synthesis (one
        line of text per step); ``mapper`` spreads the synthesis's candidate screening (e.g.
        over Dask, ``tubempc design --scheduler``).
        """
        from tubempc.control import MayneTubeMPC, OfflineTubeMPC

        d = self.design
        if self.family == "scheduled":
            # the family's design is one pass (sets, laws, certificate), no progress hooks
            from tubempc.scheduled import ScheduledTubeMPC

            opts = dict(self.scheduled_options)
            opts.setdefault("observer_gains", None)  # None: the family chooses the gains
            if synthesis_progress is not None:
                opts["progress"] = synthesis_progress
            return ScheduledTubeMPC.design(self.system, d["Q"], d["R"], d["initial_error"],
                                           safe_input=d.get("safe_input"), **opts)
        if self.family == "tracking":
            from tubempc.tracking import TrackingTubeMPC

            tube_options = dict(self.tube_options)
            if mapper is not None:
                tube_options["search_options"] = dict(tube_options.get("search_options")
                                                      or {}, mapper=mapper)
            # TrackingTubeMPC.design's own ``progress`` is the mpQP one: design_tubes's
            # synthesis progress cannot reach through its **tube_options (same name)
            return TrackingTubeMPC.design(self.system, d["Q"], d["R"], d["initial_error"],
                                          safe_input=d.get("safe_input"), progress=progress,
                                          **self.tracking_options, **tube_options)
        common = dict(safe_input=d.get("safe_input"), **self.tube_options)
        if mapper is not None:
            common["search_options"] = dict(common.get("search_options") or {}, mapper=mapper)
        if self.method != "mayne2006" and synthesis_progress is not None:
            common["synthesis_progress"] = synthesis_progress
        if self.method == "mayne2006":
            return MayneTubeMPC.design(self.system, d["Q"], d["R"], d["horizon"],
                                       d["initial_error"], **common)
        return OfflineTubeMPC.design(self.system, d["Q"], d["R"], d["horizon"], d["stages"],
                                     d["initial_error"], progress=progress, **common)


def _line_of(text: str, key: str, section: str | None = None) -> int | None:
    """The 1-based line where ``key`` is assigned (inside ``section`` if given)."""
    current = None
    pattern = re.compile(rf"^\s*{re.escape(key)}\s*=")
    # a table header is a whole line "[name]" (the continuation lines of a multi-line
    # array, "  [[0.1, 0.2], ...", are not)
    header = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-]+)\s*\]\s*(#.*)?$")
    for number, line in enumerate(text.splitlines(), start=1):
        m = header.match(line)
        if m:
            current = m.group(1).strip()
            if section is None and current == key:
                return number
            continue
        if pattern.match(line) and (section is None or current == section):
            return number
    return None


def _error(text: str, path: str, key: str, section: str | None, message: str) -> SpecError:
    line = _line_of(text, key, section)
    where = f"{path}:{line}" if line else path
    full = f"{section}.{key}" if section else key
    return SpecError(f"{where}: key '{full}': {message}")


def _polytope(value: Any, name: str) -> Any:
    from tubempc.sets import Polytope

    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a table {{ lower = [...], upper = [...] }} or "
                        "{ A = [...], b = [...] }")
    keys = set(value)
    if keys == {"lower", "upper"}:
        P = Polytope.box(value["lower"], value["upper"])
        if P.is_empty:
            lo, hi = value["lower"], value["upper"]
            bad = [i for i, (a, b) in enumerate(zip(lo, hi, strict=False)) if a > b]
            where = f" in coordinate {bad[0] + 1} (lower {lo[bad[0]]!r} > upper " \
                    f"{hi[bad[0]]!r})" if bad else ""
            raise EmptySetError(f"{name} is empty{where}: lower = {lo!r}, upper = {hi!r}")
        return P
    if keys == {"A", "b"}:
        P = Polytope(value["A"], value["b"])
        if P.is_empty:
            raise EmptySetError(f"{name} is empty: no point satisfies A x <= b "
                                f"(A = {value['A']!r}, b = {value['b']!r})")
        return P
    raise TypeError(f"{name} has keys {sorted(keys)}; expected lower/upper or A/b")


def _vertex_list(value: Any) -> Any:
    # A list of matrices (3 levels of nesting) is one matrix per vertex; else one matrix.
    if isinstance(value, list) and value and isinstance(value[0], list) and value[0] \
            and isinstance(value[0][0], list):
        return value
    return [value]


def parse_spec(text: str, path: str = "<spec>") -> DesignSpec:
    """Parse the TOML ``text`` of a spec; ``path`` is only used in messages."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from exc
    for key in data:
        if key not in _SECTIONS:
            raise _error(text, path, key, None,
                         f"unknown section; expected one of {sorted(_SECTIONS)}")
    for section, allowed in (("system", _SYSTEM_KEYS), ("design", _DESIGN_KEYS)):
        if section not in data:
            raise SpecError(f"{path}: missing section [{section}]")
        for key in data[section]:
            if key not in allowed:
                raise _error(text, path, key, section,
                             f"unknown key; expected one of {sorted(allowed)}")
    system_data, design_data = data["system"], dict(data["design"])
    for key in ("A", "B", "C", "X", "U", "W", "V"):
        if key not in system_data:
            raise SpecError(f"{path}: [system] is missing key '{key}'")
    family = design_data.pop("family", "tube")
    if family not in FAMILIES:
        raise _error(text, path, "family", "design", f"must be one of {FAMILIES}, got "
                     f"{family!r}")
    if family == "scheduled":
        _check_scheduled_layout(text, path, data, design_data)
        method = METHOD_SCHEDULED
        needed = ["Q", "R", "initial_error"]
    elif family == "tracking":
        _check_tracking_layout(text, path, data, design_data)
        method = METHOD_TRACKING
        needed = ["Q", "R", "initial_error"]
    else:
        for other in ("scheduled", "tracking"):
            if other in data:
                raise _error(text, path, other, None, f"the [{other}] section needs "
                             f'family = "{other}" in [design]')
        method = design_data.pop("method", "offline-tube")
        if method not in _METHODS:
            raise _error(text, path, "method", "design", f"must be one of {_METHODS}, got "
                         f"{method!r}")
        needed = ["Q", "R", "horizon", "initial_error"] + (["stages"] if method != "mayne2006"
                                                            else [])
    for key in needed:
        if key not in design_data:
            raise SpecError(f"{path}: [design] is missing key '{key}'")
    if method == "mayne2006" and "stages" in design_data:
        raise _error(text, path, "stages", "design", "the mayne2006 baseline has one stage")
    for key in ("horizon", "stages"):
        if key in design_data and (not isinstance(design_data[key], int)
                                   or isinstance(design_data[key], bool)
                                   or not 1 <= design_data[key] <= MAX_HORIZON):
            raise _error(text, path, key, "design",
                         f"must be an integer in 1..{MAX_HORIZON}, got {design_data[key]!r}")
    from tubempc.systems import LPVSystem

    sets = {}
    for key in ("X", "U", "W", "V"):
        try:
            sets[key] = _polytope(system_data[key], key)
        except (TypeError, TubeMPCError) as exc:
            raise _error(text, path, key, "system", str(exc)) from exc
    try:
        design_data["initial_error"] = _polytope(design_data["initial_error"], "initial_error")
    except (TypeError, TubeMPCError) as exc:
        raise _error(text, path, "initial_error", "design", str(exc)) from exc
    try:
        system = LPVSystem(A=_vertex_list(system_data["A"]), B=_vertex_list(system_data["B"]),
                           C=_vertex_list(system_data["C"]), nominal=system_data.get("nominal"),
                           **sets)
    except TubeMPCError as exc:
        raise SpecError(f"{path}: [system] is not a valid LPV system: {exc}") from exc
    from tubempc.control.design import check_weight

    # the tracking family's convergence argument needs Q positive definite (docs/theory.md)
    for key, size, definite in (("Q", system.nx, family == "tracking"),
                                ("R", system.nu, True)):
        try:
            design_data[key] = check_weight(design_data[key], key, size, definite=definite)
        except TubeMPCError as exc:
            raise _error(text, path, key, "design", str(exc)) from exc
    scheduled_options = _scheduled_options(text, path, data.get("scheduled", {}), system) \
        if family == "scheduled" else {}
    tracking_options = _tracking_options(text, path, data.get("tracking", {}), system) \
        if family == "tracking" else {}
    tube_options = dict(data.get("tubes", {}))
    if tube_options:
        import inspect

        from tubempc.tubes import design_tubes

        params = inspect.signature(design_tubes).parameters
        # Given by [design] (horizon is both a design and a tube option: one place only).
        fixed = {"system", "Q", "R", "stages", "initial_error", "horizon", "progress"}
        for key in tube_options:
            if key not in params or key in fixed:
                allowed = sorted(set(params) - fixed)
                raise _error(text, path, key, "tubes",
                             f"unknown tube option; expected one of {allowed}")
    return DesignSpec(system=system, method=method, design=design_data,
                      tube_options=tube_options, family=family,
                      scheduled_options=scheduled_options,
                      tracking_options=tracking_options)


def _shown(value: Any) -> str:
    """The value as the message quotes it (long arrays cut)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _check_scheduled_layout(text: str, path: str, data: dict[str, Any],
                            design_data: dict[str, Any]) -> None:
    """The keys of the tube family are not keys of the scheduled one (say where they go)."""
    where = {"method": "the scheduled family has no method (family = \"scheduled\" is it)",
             "horizon": "the scheduled family's horizon goes in [scheduled]",
             "stages": "the scheduled family's stages are [scheduled] transient + horizon + 1"}
    for key, why in where.items():
        if key in design_data:
            raise _error(text, path, key, "design", f"not a key of the scheduled family "
                         f"(got {_shown(design_data[key])}): {why}")
    if "tubes" in data:
        raise _error(text, path, "tubes", None, "the [tubes] options belong to the tube "
                     "family; the scheduled family reads [scheduled]")
    if "tracking" in data:
        raise _error(text, path, "tracking", None, "the [tracking] section belongs to the "
                     "tracking family; the scheduled family reads [scheduled]")


def _scheduled_options(text: str, path: str, section: Any, system: Any) -> dict[str, Any]:
    """The keyword arguments of ScheduledTubeMPC.design from ``[scheduled]``, checked."""
    import numpy as np

    if not isinstance(section, dict):
        raise _error(text, path, "scheduled", None, "must be a section [scheduled]")
    for key in section:
        if key not in _SCHEDULED_KEYS:
            raise _error(text, path, key, "scheduled",
                         f"unknown key; expected one of {sorted(_SCHEDULED_KEYS)}")
    out: dict[str, Any] = {}
    for key in ("transient", "horizon"):
        if key in section:
            value = section[key]
            if not isinstance(value, int) or isinstance(value, bool) \
                    or not 0 <= value <= MAX_HORIZON:
                raise _error(text, path, key, "scheduled",
                             f"must be an integer in 0..{MAX_HORIZON}, got {_shown(value)}")
            out[key] = value
    if "observer_gains" in section:
        value = section["observer_gains"]
        J, n, p = system.n_vertices, system.nx, system.ny
        try:
            L = np.array(value, dtype=float)
        except (TypeError, ValueError):
            L = None
        if L is None or L.shape not in ((J, n, p), (n, p)):
            got = "not a numeric array" if L is None else f"shape {L.shape}"
            raise _error(text, path, "observer_gains", "scheduled",
                         f"must be one ({n}, {p}) gain or one per vertex ({J}, {n}, {p}); "
                         f"got {got}: {_shown(value)}")
        if not np.all(np.isfinite(L)):
            raise _error(text, path, "observer_gains", "scheduled",
                         f"must be finite, got {_shown(value)}")
        out["observer_gains"] = L
    if "starts" in section:
        value = section["starts"]
        try:
            S = np.array(value, dtype=float)
        except (TypeError, ValueError):
            S = None
        if S is None or S.ndim not in (1, 2) or S.shape[-1] != system.nx or S.size == 0 \
                or not np.all(np.isfinite(S)):
            raise _error(text, path, "starts", "scheduled",
                         f"must be one estimate ({system.nx},) or a list of them (k, "
                         f"{system.nx}) of finite numbers; got {_shown(value)}")
        out["starts"] = S
    for key in ("state_bounds", "terminal_region"):
        if key in section:
            try:
                P = _polytope(section[key], key)
            except (TypeError, TubeMPCError) as exc:
                raise _error(text, path, key, "scheduled", str(exc)) from exc
            if P.dim != system.nx:
                raise _error(text, path, key, "scheduled",
                             f"must be a set in R^{system.nx} (the state), got one in "
                             f"R^{P.dim}: {_shown(section[key])}")
            out[key] = P
    return out


def read_spec(path: str | Path) -> DesignSpec:
    """Read and parse a spec file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise SpecError(f"cannot read spec file {p}: {exc}") from exc
    return parse_spec(text, str(p))


def _check_tracking_layout(text: str, path: str, data: dict[str, Any],
                           design_data: dict[str, Any]) -> None:
    """The tube family's [design] keys that the tracking family reads from [tracking]."""
    for key in ("method", "horizon", "stages"):
        if key in design_data:
            why = ("the tracking family has no method (family = \"tracking\" is it)"
                   if key == "method" else f"the tracking family's {key} goes in [tracking]")
            raise _error(text, path, key, "design", f"not a key of the tracking family "
                         f"(got {_shown(design_data[key])}): {why}")
    if "scheduled" in data:
        raise _error(text, path, "scheduled", None, "the [scheduled] section belongs to the "
                     "scheduled family; the tracking family reads [tracking] and [tubes]")
    if "tracking" not in data:
        raise SpecError(f"{path}: missing section [tracking] (family = \"tracking\" needs "
                        "reference_range, offset_weight and stages there)")


def _tracking_options(text: str, path: str, section: Any, system: Any) -> dict[str, Any]:
    """The keyword arguments of TrackingTubeMPC.design from ``[tracking]``, checked."""
    import numpy as np

    from tubempc.control.design import check_weight
    from tubempc.tracking.steady import steady_state_map

    if not isinstance(section, dict):
        raise _error(text, path, "tracking", None, "must be a section [tracking]")
    for key in section:
        if key not in _TRACKING_KEYS:
            raise _error(text, path, key, "tracking",
                         f"unknown key; expected one of {sorted(_TRACKING_KEYS)}")
    for key in ("reference_range", "offset_weight", "stages"):
        if key not in section:
            raise SpecError(f"{path}: [tracking] is missing key '{key}'")
    out: dict[str, Any] = {}
    for key in ("horizon", "stages"):
        if key in section:
            value = section[key]
            if not isinstance(value, int) or isinstance(value, bool) \
                    or not 1 <= value <= MAX_HORIZON:
                raise _error(text, path, key, "tracking",
                             f"must be an integer in 1..{MAX_HORIZON}, got {_shown(value)}")
            out[key] = value
    if "terminal_fraction" in section:
        value = section["terminal_fraction"]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 < value <= 1.0:
            raise _error(text, path, "terminal_fraction", "tracking",
                         f"must be a number in (0, 1], got {_shown(value)}")
        out["terminal_fraction"] = float(value)
    E = np.asarray(system.C_nominal, dtype=float)
    if "tracked" in section:
        value = section["tracked"]
        try:
            E = np.array(value, dtype=float)
        except (TypeError, ValueError):
            E = None
        if E is None or E.ndim != 2 or E.shape[1] != system.nx or E.shape[0] < 1 \
                or not np.all(np.isfinite(E)):
            got = "not a numeric matrix" if E is None else f"shape {E.shape}"
            raise _error(text, path, "tracked", "tracking",
                         f"must be a finite (nr, {system.nx}) matrix (one row per tracked "
                         f"output); got {got}: {_shown(value)}")
        try:
            steady_state_map(system.A_nominal, system.B_nominal, E)
        except TubeMPCError as exc:
            raise _error(text, path, "tracked", "tracking", str(exc)) from exc
        out["tracked"] = E
    nr = E.shape[0]
    try:
        out["offset_weight"] = check_weight(section["offset_weight"], "offset_weight", nr,
                                            definite=True)
    except TubeMPCError as exc:
        raise _error(text, path, "offset_weight", "tracking", str(exc)) from exc
    try:
        P = _polytope(section["reference_range"], "reference_range")
    except (TypeError, TubeMPCError) as exc:
        raise _error(text, path, "reference_range", "tracking", str(exc)) from exc
    if P.dim != nr:
        raise _error(text, path, "reference_range", "tracking",
                     f"must be a set in R^{nr} (the tracked outputs), got one in R^{P.dim}: "
                     f"{_shown(section['reference_range'])}")
    if not P.is_bounded:
        raise _error(text, path, "reference_range", "tracking",
                     f"must be bounded (the laws are solved over it); got "
                     f"{_shown(section['reference_range'])}")
    out["reference_range"] = P
    return out
