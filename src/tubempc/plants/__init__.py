"""Case-study plant models: the CSTR of case 1.2 and the pilot fluidized-bed LDPE twin.

Each model comes as plain vertex arrays and set bounds (the source of truth) plus thin wrappers
into :class:`tubempc.systems.LPVSystem` (:mod:`tubempc.plants.lpv`).  See docs/plants.md.

CSTR (report eq. 4.5; Wan & Kothare 2002; Marlin 2000):
    :mod:`~tubempc.plants.cstr` design and plant models, :mod:`~tubempc.plants.cstr_error` the
    Euler model's error bound, :mod:`~tubempc.plants.cstr_ode` the nonlinear ODE.
Fluidized bed (report eqs. 3.16-3.17, Tables 3.1, 4.2):
    :mod:`~tubempc.plants.fluidized_bed` the nonlinear twin, :mod:`~tubempc.plants.bed_analysis`
    open-loop analysis, :mod:`~tubempc.plants.fluidized_bed_lpv` the LPV design model and the
    bounds that make it cover the plant, :mod:`~tubempc.plants.bed_feedforward` the
    equilibrium feedforward of the case-3 loop and the bound of its residual;
    :mod:`~tubempc.plants.intervals` and :mod:`~tubempc.plants.bed_enclosure` prove those
    bounds (interval arithmetic on the RK4 map); :mod:`~tubempc.plants.bed_offset_free` and
    :mod:`~tubempc.plants.bed_offset_free_loop` the loop without the oracle (theta estimated);
    :mod:`~tubempc.plants.bed_instrumentation` and :mod:`~tubempc.plants.bed_instrumentation_loop`
    the +-2 % noise cases (noise threshold; the heater-power variant, certified).
"""

from tubempc.plants.bed_analysis import (
    OpenLoopRun,
    critical_factor,
    open_loop_trajectories,
    time_constants,
)
from tubempc.plants.bed_feedforward import (
    bed_feedforward_input,
    bed_theta_from_weights,
    feedforward_residual,
    feedforward_residual_bound,
)
from tubempc.plants.cstr import (
    CSTR_DT_MIN,
    CSTRCaseSets,
    CSTRParameters,
    cstr_affine_terms,
    cstr_case_sets,
    cstr_continuous,
    cstr_continuous_vertices,
    cstr_euler,
    cstr_euler_vertices,
    cstr_parameter_box,
    cstr_spectral_radii,
    cstr_weights,
    cstr_zoh,
    cstr_zoh_vertices,
)
from tubempc.plants.cstr_error import (
    EulerErrorBound,
    cstr_error_matrix,
    cstr_euler_error,
    cstr_euler_error_at,
    cstr_euler_error_bound,
)
from tubempc.plants.cstr_ode import (
    cstr_ode_rhs,
    cstr_steady_states,
    cstr_ua,
    simulate_cstr_ode,
)
from tubempc.plants.fluidized_bed import (
    DEFAULT_FLUIDIZED_BED,
    FluidizedBedParameters,
    FluidizedBedPlant,
    fluidized_bed_steady_states,
)
from tubempc.plants.fluidized_bed_lpv import (
    BED_DT_S,
    BedDesignModel,
    BedErrorBound,
    bed_design_model,
    bed_parameter_box,
    equilibrium_map,
    equilibrium_offset_bound,
    linearisation_error,
    linearisation_error_bound,
)
from tubempc.plants.lpv import bed_lpv_system, box_sum, cstr_lpv_system

__all__ = [
    "bed_feedforward_input", "bed_theta_from_weights", "feedforward_residual",
    "feedforward_residual_bound",
    "BED_DT_S", "BedDesignModel", "BedErrorBound", "CSTRCaseSets", "CSTRParameters",
    "CSTR_DT_MIN", "DEFAULT_FLUIDIZED_BED", "EulerErrorBound", "FluidizedBedParameters",
    "FluidizedBedPlant", "OpenLoopRun", "bed_design_model", "bed_lpv_system",
    "bed_parameter_box", "box_sum", "critical_factor", "cstr_affine_terms", "cstr_case_sets",
    "cstr_continuous", "cstr_continuous_vertices", "cstr_error_matrix", "cstr_euler",
    "cstr_euler_error", "cstr_euler_error_at", "cstr_euler_error_bound", "cstr_euler_vertices",
    "cstr_lpv_system", "cstr_ode_rhs", "cstr_parameter_box", "cstr_spectral_radii",
    "cstr_steady_states", "cstr_ua", "cstr_weights", "cstr_zoh",
    "cstr_zoh_vertices", "equilibrium_map",
    "equilibrium_offset_bound", "fluidized_bed_steady_states", "linearisation_error",
    "linearisation_error_bound", "open_loop_trajectories", "simulate_cstr_ode", "time_constants",
]
