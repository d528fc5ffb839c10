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
# the flow-features section below appends its names: __all__ += _FEATURE_NAMES
__all__ = list(_LAW_NAMES)
# --- end mu(I) and phi(I) laws ---

# --- flow features: settling, surfaces, slices, fluxes, ellipse, repose, scaling ---
from ._ellipse import dynamic_repose, fit_ellipse  # noqa: E402
from ._errors import FeatureError  # noqa: E402
from ._feature_plots import plot_feature, plot_features, plot_scaling, plot_settling  # noqa: E402
from ._flux import rising_flux  # noqa: E402
from ._scaling import fit_power_law, fit_scaling, format_scaling_table, scaling_table  # noqa: E402
from ._settling import settling, settling_from_positions, steady_state  # noqa: E402
from ._slices import slices  # noqa: E402
from ._surfaces import (  # noqa: E402
    centre_of_circulation,
    equilibrium_surface,
    free_surface,
    head_and_toe,
)

_FEATURE_NAMES = [
    "FeatureError", "centre_of_circulation", "dynamic_repose", "equilibrium_surface",
    "fit_ellipse", "fit_power_law", "fit_scaling", "format_scaling_table", "free_surface",
    "head_and_toe",
    "plot_feature", "plot_features", "plot_scaling", "plot_settling", "rising_flux",
    "scaling_table", "settling", "settling_from_positions", "slices", "steady_state",
]
__all__ += _FEATURE_NAMES
# --- end flow features ---
