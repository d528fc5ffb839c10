"""Constitutive laws and flow features of the rotating drum."""

# --- mu(I) and phi(I) laws, fits, literature constants, constitutive prediction ---
from ._constitutive import constitutive_misfit, predict_shear_stress  # noqa: E402
from ._fit import (  # noqa: E402
    FitError,
    comparison_table,
    fit_friction,
    fit_law,
    fit_packing,
    format_comparison,
    select_samples,
)
from ._law_plots import (  # noqa: E402
    coaxiality_histograms,
    plot_coaxiality_histograms,
    plot_coaxiality_vs_inertial,
    plot_colinearity,
    plot_friction,
    plot_packing,
)
from ._laws import FRICTION_LAWS, PACKING_LAWS, Law, evaluate, get_law, law_names  # noqa: E402
from ._literature import (  # noqa: E402
    citations,
    compare_with_literature,
    format_literature_comparison,
    literature,
)

_LAW_NAMES = [
    "FRICTION_LAWS", "PACKING_LAWS", "Law", "FitError", "citations", "coaxiality_histograms",
    "compare_with_literature",
    "comparison_table", "constitutive_misfit", "evaluate", "fit_friction", "fit_law",
    "fit_packing", "format_comparison", "format_literature_comparison", "get_law",
    "law_names", "literature", "plot_coaxiality_histograms", "plot_coaxiality_vs_inertial",
    "plot_colinearity", "plot_friction", "plot_packing", "predict_shear_stress",
    "select_samples",
]
# --- end mu(I) and phi(I) laws ---

# --- flow features: settling, surfaces, slices, fluxes, ellipse, repose, scaling ---
