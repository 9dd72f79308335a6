"""Which designs ``tubempc campaign CASE`` can run: a dict other case studies extend.

``CASES[name](controller)`` returns the :class:`~tubempc.control.Design` of case ``name`` for
``controller`` (``"proposed"``, the off-line tube MPC, or ``"mayne2006"``, the baseline).
Cases whose true plant is not the design's LPV model (case 1.2: the exact ZOH CSTR; case 3:
the nonlinear fluidized bed) also name a picklable plant factory in :data:`PLANTS`
(:mod:`tubempc.sim.campaign.case_plants`); :func:`case_plant` returns it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tubempc.errors import DimensionError

__all__ = ["CASES", "CONTROLLERS", "PLANTS", "SEPARATE_CAMPAIGNS", "case_design", "case_plant"]

CONTROLLERS: tuple[str, ...] = ("proposed", "mayne2006")


def _case_1_1(controller: str) -> Any:
    from tubempc.cases.case_1_1 import build

    case = build()
    return case.proposed if controller == "proposed" else case.baseline


def _no_baseline(case: str, controller: str) -> None:
    if controller != "proposed":
        raise DimensionError(f"{case} has no {controller!r} design; use --controller proposed")


def _case_1_2(controller: str) -> Any:
    from tubempc.cases.case_1_2 import build

    _no_baseline("case-1.2", controller)
    return build().design


def _case_3(controller: str) -> Any:
    from tubempc.cases.case_3 import build

    _no_baseline("case-3", controller)
    return build(variants=False).design


def _plant_1_2() -> Any:
    from tubempc.cases import designs
    from tubempc.sim.campaign.case_plants import CSTRPlantFactory

    p = designs.CASE_1_2_ZOH
    return CSTRPlantFactory(alpha_beta=p["alpha_beta"], noise=float(p["noise"]))


def _plant_3() -> Any:
    from tubempc.cases import designs
    from tubempc.sim.campaign.case_plants import BedPlantFactory

    return BedPlantFactory(bed_model=designs.case_3_model(),
                           inlet_K=float(designs.CASE_3["inlet_K"]))


def _case_3_transition(controller: str) -> Any:
    from tubempc.cases.designs_transition import transition_design

    _no_baseline("case-3-transition", controller)
    return transition_design()


def _plant_3_transition() -> Any:
    from tubempc.cases.designs_transition import TRANSITION, transition_model
    from tubempc.sim.campaign.case_plants import BedPlantFactory

    # the twin with the 70-C feedforward, as case 3; the transition's own (enlarged) model box
    return BedPlantFactory(bed_model=transition_model(), inlet_K=float(TRANSITION["inlet_K"]))


#: case name -> function(controller) -> Design (case-3-transition: a tracking design, so its
#: campaign draws random reference steps: the bed's grade transitions in the range).
CASES: dict[str, Callable[[str], Any]] = {"case-1.1": _case_1_1, "case-1.2": _case_1_2,
                                          "case-3": _case_3,
                                          "case-3-transition": _case_3_transition}

#: Cases whose controller is not a Design and that run a campaign of their own, in-process
#: and vectorised (case name -> module with ``run_cli(args)``): the bed's offset-free
#: `estimated` designs (tubempc.sim.campaign.bed_estimated).
SEPARATE_CAMPAIGNS: dict[str, str] = {
    "case-3.1-estimated": "tubempc.sim.campaign.bed_estimated",
    "case-3.2-estimated": "tubempc.sim.campaign.bed_estimated"}

#: case name -> function() -> picklable plant factory (tubempc.sim.campaign.case_plants):
#: the case's true plant, for the cases whose truth is not the design's LPV model. A factory
#: ``f`` gives ``f(batch_model)`` (a plant with step_batch/output_batch) and ``f.sampler(s)``
#: (the family sampler ``s`` made consistent with that plant).
PLANTS: dict[str, Callable[[], Any]] = {"case-1.2": _plant_1_2, "case-3": _plant_3,
                                         "case-3-transition": _plant_3_transition}


def case_design(case: str, controller: str = "proposed") -> Any:
    """The design of ``case`` for ``controller``.

    Raises
    ------
    DimensionError
        If the case or the controller is unknown.
    """
    if case not in CASES:
        raise DimensionError(f"unknown case {case!r}; campaigns know {', '.join(sorted(CASES))}"
                             " (or pass --design path/design.json)")
    if controller not in CONTROLLERS:
        raise DimensionError(f"unknown controller {controller!r}; choose from "
                             f"{', '.join(CONTROLLERS)}")
    return CASES[case](controller)


def case_plant(case: str) -> Any:
    """The picklable plant factory of ``case``'s true plant, or ``None`` when the case's truth
    is its design's LPV model (case 1.1).

    Raises
    ------
    DimensionError
        If the case is unknown.
    """
    if case not in CASES:
        raise DimensionError(f"unknown case {case!r}; campaigns know {', '.join(sorted(CASES))}")
    return PLANTS[case]() if case in PLANTS else None
