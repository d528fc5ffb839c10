"""Constitutive laws of dense granular flow: μ(I) and φ(I), their fits and predictions.

Public names:

* the laws: :class:`Law`, :data:`FRICTION_LAWS`, :data:`PACKING_LAWS`, :func:`get_law`,
  :func:`law_names`, :func:`evaluate`;
* fits to the binned fields: :func:`fit_friction`, :func:`fit_packing`, :func:`fit_law`,
  :func:`select_samples`, :func:`comparison_table`, :func:`format_comparison`,
  :class:`FitError` (also :class:`granflow.errors.FitError`);
* published constants: :func:`literature`, :func:`citations`,
  :func:`compare_with_literature`, :func:`format_literature_comparison`;
* the constitutive prediction: :func:`predict_shear_stress`, :func:`constitutive_misfit`.

The flow features (surfaces, slices, fluxes, repose, scaling, settling) are in
:mod:`granflow.features`, and every figure is in :mod:`granflow.plot`.
"""

from ._constitutive import constitutive_misfit, predict_shear_stress
from ._fit import (
    FitError,
    comparison_table,
    fit_friction,
    fit_law,
    fit_packing,
    format_comparison,
    select_samples,
)
from ._laws import FRICTION_LAWS, PACKING_LAWS, Law, evaluate, get_law, law_names
from ._literature import (
    citations,
    compare_with_literature,
    format_literature_comparison,
    literature,
)

__all__ = [
    "Law",
    "FRICTION_LAWS",
    "PACKING_LAWS",
    "get_law",
    "law_names",
    "evaluate",
    "fit_friction",
    "fit_packing",
    "fit_law",
    "select_samples",
    "comparison_table",
    "format_comparison",
    "FitError",
    "literature",
    "citations",
    "compare_with_literature",
    "format_literature_comparison",
    "predict_shear_stress",
    "constitutive_misfit",
]

# names that lived here before the flow features and the figures got their own packages
_MOVED = {
    **dict.fromkeys(
        (
            "FeatureError",
            "free_surface",
            "equilibrium_surface",
            "head_and_toe",
            "centre_of_circulation",
            "slices",
            "rising_flux",
            "fit_ellipse",
            "dynamic_repose",
            "fit_power_law",
            "fit_scaling",
            "scaling_table",
            "format_scaling_table",
            "settling",
            "settling_from_positions",
            "steady_state",
        ),
        "granflow.features",
    ),
    **dict.fromkeys(
        (
            "plot_friction",
            "plot_packing",
            "plot_coaxiality_vs_inertial",
            "coaxiality_histograms",
            "plot_coaxiality_histograms",
            "plot_colinearity",
            "plot_feature",
            "plot_features",
            "plot_scaling",
            "plot_settling",
        ),
        "granflow.plot",
    ),
}


def __getattr__(name: str):
    # a moved name says where it lives now; forwarding it would make laws import its
    # sibling features and plot, which sits above it
    if name in _MOVED:
        raise AttributeError(f"granflow.laws.{name} moved to {_MOVED[name]}.{name}")
    raise AttributeError(f"module 'granflow.laws' has no attribute {name!r}")
