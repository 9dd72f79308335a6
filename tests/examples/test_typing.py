"""The public API is typed (issue 16): no bare ``Any`` in a public signature of the set, system,
tube, synthesis and control layers or of SimulationResult; ``py.typed`` ships; Design,
SimulationResult and TubeMPCController have one-line reprs.

A bare ``Any`` says "no type is known". Where one must stay it is in ALLOWED, with the reason.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import typing
from pathlib import Path

import numpy as np
import pytest

import tubempc

#: The layers whose public signatures are checked (control/storage.py is the design file
#: format, typed with its own JSON types elsewhere; it is left out, as the issue says).
PACKAGES = ("tubempc.sets", "tubempc.systems", "tubempc.tubes", "tubempc.synthesis",
            "tubempc.control")
MODULES = ("tubempc.sim.result",)
SKIPPED_MODULES = {"tubempc.control.storage"}

#: (qualified name, parameter) -> why a bare Any stays. ``**kw`` forwarded to matplotlib or to
#: another function's keyword options carries heterogeneous values (a TypedDict per callee
#: would restate the callee's signature); ``__getattr__`` delegates to an arbitrary object.
ALLOWED = {
    ("tubempc.sets.polytope.Polytope.plot", "kw"): "matplotlib Polygon keyword arguments",
    ("tubempc.tubes.search.design_baseline_tubes", "kwargs"): "search_design's options",
    ("tubempc.tubes.quality.design_quality", "bound_options"): "maximal_rci_outer's options",
    ("tubempc.control.design.OfflineTubeMPC.design", "tube_options"): "design_tubes' options",
    ("tubempc.control.design.MayneTubeMPC.design", "tube_options"): "design_tubes' options",
    ("tubempc.control.timing.TimedController.__getattr__", "return"):
        "any attribute of the wrapped controller",
}


def _is_bare_any(annotation: object) -> bool:
    return annotation is typing.Any or annotation in ("Any", "typing.Any")


def _modules() -> list[str]:
    names = list(MODULES)
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        names.append(pkg_name)
        for info in pkgutil.iter_modules(pkg.__path__, prefix=f"{pkg_name}."):
            if not info.name.rsplit(".", 1)[1].startswith("_"):
                names.append(info.name)
    return [n for n in names if n not in SKIPPED_MODULES]


def _public_names(module: object) -> list[str]:
    exported = getattr(module, "__all__", None)
    if exported is not None:
        return list(exported)
    return [n for n, obj in vars(module).items() if not n.startswith("_")
            and getattr(obj, "__module__", None) == module.__name__]


def _callables_of(cls: type) -> typing.Iterator[tuple[str, object]]:
    """Public methods, properties and dunders of ``cls`` and of its tubempc base classes."""
    seen: set[str] = set()
    for base in cls.__mro__:
        if not base.__module__.startswith("tubempc"):
            continue
        for name, attr in vars(base).items():
            if name in seen or (name.startswith("_") and not name.endswith("__")):
                continue
            seen.add(name)
            if isinstance(attr, (staticmethod, classmethod)):
                attr = attr.__func__
            elif isinstance(attr, property):
                attr = attr.fget
            if inspect.isfunction(attr) and attr.__module__.startswith("tubempc"):
                yield f"{cls.__module__}.{cls.__qualname__}.{name}", attr


def _public_callables() -> dict[str, object]:
    found: dict[str, object] = {}
    for module_name in _modules():
        module = importlib.import_module(module_name)
        for name in _public_names(module):
            obj = getattr(module, name)
            if inspect.isclass(obj) and obj.__module__.startswith("tubempc"):
                found.update(_callables_of(obj))
            elif inspect.isfunction(obj) and obj.__module__.startswith("tubempc"):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return found


def test_the_scan_sees_the_public_api():
    found = _public_callables()
    # a scan that found nothing would pass vacuously: name some of what it must see
    for name in ("tubempc.sets.polytope.Polytope.box", "tubempc.sets._ops.inclusion_margin",
                 "tubempc.systems.lpv.LPVSystem.__init__", "tubempc.tubes.design.design_tubes",
                 "tubempc.synthesis.lmi.dlqr", "tubempc.control.design.OfflineTubeMPC.design",
                 "tubempc.control.online.TubeMPCController.design",
                 "tubempc.sim.result.SimulationResult.plot"):
        assert name in found, name
    assert len(found) > 150, len(found)


def test_no_bare_any_in_public_signatures():
    offenders = []
    used = set()
    for qualname, fn in _public_callables().items():
        for param, annotation in getattr(fn, "__annotations__", {}).items():
            if not _is_bare_any(annotation):
                continue
            if (qualname, param) in ALLOWED:
                used.add((qualname, param))
                continue
            offenders.append(f"{qualname}: {param}")
    assert not offenders, ("bare Any where a type is known (give the real type, or add it to "
                           "ALLOWED with the reason):\n  " + "\n  ".join(sorted(offenders)))
    stale = set(ALLOWED) - used
    assert not stale, f"ALLOWED entries no longer needed: {sorted(stale)}"


def test_the_check_can_fail():
    def typed_badly(x: typing.Any) -> int:
        return 0

    assert _is_bare_any(typed_badly.__annotations__["x"])
    assert _is_bare_any("Any") and not _is_bare_any("list[Any]")
    assert not _is_bare_any("ArrayLike")


def test_py_typed_ships():
    root = Path(tubempc.__file__).parent
    assert (root / "py.typed").is_file()
    pyproject = (root.parents[1] / "pyproject.toml").read_text()
    assert 'tubempc = ["py.typed"]' in pyproject


# ------------------------------------------------------------------------------- reprs
def _cart():
    """A cart with friction and an uncertain actuator gain (0.8..1.2), sampled at 0.2 s,
    position measured: a system that is not in the repository."""
    from tubempc.sets import Polytope
    from tubempc.systems import LPVSystem

    A = np.array([[1.0, 0.2], [0.0, 0.96]])
    B = [np.array([[0.02 * g], [0.2 * g]]) for g in (0.8, 1.2)]
    return LPVSystem([A, A], B, np.array([[1.0, 0.0]]), X=Polytope.box([-4, -2], [4, 2]),
                     U=Polytope.box([-1], [1]), W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                     V=Polytope.box([-0.01], [0.01]))


@pytest.fixture(scope="module")
def cart_design():
    from tubempc.sets import Polytope

    start = np.array([-1.0, 0.3])
    design = tubempc.OfflineTubeMPC.design(
        _cart(), np.eye(2), [[0.1]], horizon=5, stages=2,
        initial_error=Polytope.box([-0.05, -0.05], [0.05, 0.05]), starts=[start],
        quality=False)
    return design, start


def test_short_reprs(cart_design):
    from tubempc.sim import LPVPlant
    from tubempc.sim.scenarios import RandomUniform

    design, start = cart_design
    text = repr(design)
    assert "\n" not in text and len(text) < 200, text
    for part in ("Design(offline-tube", "nx=2", "nu=1", "ny=1", "stages=2", "horizon=5",
                 f"min_margin={design.min_margin:.3e}"):
        assert part in text, (part, text)

    ctrl = design.controller(start)
    text = repr(ctrl)
    assert "\n" not in text and len(text) < 200, text
    for part in ("TubeMPCController(offline-tube", "nx=2", "nu=1", "stages=2", "k=0",
                 "stage=1"):
        assert part in text, (part, text)

    result = tubempc.simulate(LPVPlant(design.system), ctrl, start + np.array([0.03, -0.02]),
                              start, 12, RandomUniform(design.system),
                              rng=np.random.default_rng(5))
    assert repr(ctrl).count("k=12") == 1 and "stage=2" in repr(ctrl)
    text = repr(result)
    assert text == "SimulationResult(steps=12/12, nx=2, nu=1, all hold)", text
