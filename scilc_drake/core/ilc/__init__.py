"""Pure-NumPy core of period-varying ILC: no Drake import, runs on logged data."""

from scilc_drake.core.ilc.learning import (
    DTypeLaw,
    ImpedanceInverseLaw,
    LearningState,
    PeriodVaryingILC,
    check_filter_cutoff,
    convergence_bound,
    grid_derivative,
    iteration_average,
)
from scilc_drake.core.ilc.mapping import (
    ALIGNMENTS,
    LearningGrid,
    StretchCompress,
    Variation,
    ZeroFill,
    evaluate_spline_derivatives,
    make_alignment,
    play_at,
    spline_coefficients,
    spline_rows,
    trial_length,
)
from scilc_drake.core.ilc.periods import (
    TABLE_I_EVEN_PERIODS_S,
    gaussian_periods,
    table1_periods,
)
from scilc_drake.core.ilc.phase import (
    OnlinePhaseEstimator,
    PhaseAlignment,
    estimate_warp,
)
from scilc_drake.core.ilc.warps import (
    TimeWarp,
    padded,
    warp_coefficients,
    warp_from_parameter,
)

__all__ = [
    "check_filter_cutoff",
    "ALIGNMENTS",
    "DTypeLaw",
    "ImpedanceInverseLaw",
    "LearningGrid",
    "LearningState",
    "OnlinePhaseEstimator",
    "PhaseAlignment",
    "PeriodVaryingILC",
    "StretchCompress",
    "TABLE_I_EVEN_PERIODS_S",
    "TimeWarp",
    "Variation",
    "ZeroFill",
    "convergence_bound",
    "estimate_warp",
    "evaluate_spline_derivatives",
    "gaussian_periods",
    "grid_derivative",
    "iteration_average",
    "make_alignment",
    "play_at",
    "spline_coefficients",
    "spline_rows",
    "trial_length",
    "table1_periods",
    "padded",
    "warp_coefficients",
    "warp_from_parameter",
]
