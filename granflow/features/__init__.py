"""Flow features of the rotating drum: surfaces, slices, fluxes, repose, scaling, settling.

The features take the fields of one run (a Dataset of the granflow contract, see
:doc:`/dataset`; :func:`settling` reads the trajectory file) and return small labelled
Datasets. Nothing here draws: the figures are :func:`granflow.plot.plot_features`,
:func:`granflow.plot.plot_scaling` and :func:`granflow.plot.plot_settling`.

Public names:

* surfaces: :func:`free_surface`, :func:`equilibrium_surface`, :func:`head_and_toe`,
  :func:`centre_of_circulation`;
* the flowing layer: :func:`slices`, :func:`rising_flux`;
* the dynamic angle of repose: :func:`fit_ellipse`, :func:`dynamic_repose`;
* the flowing-layer scaling: :func:`fit_power_law`, :func:`fit_scaling`,
  :func:`scaling_table`, :func:`format_scaling_table`;
* settling to steady flow: :func:`settling`, :func:`settling_from_positions`,
  :func:`steady_state`;
* the steady (x, z) map the features are measured on: :func:`steady_field` and its
  :class:`Field`;
* :class:`FeatureError` (also :class:`granflow.errors.FeatureError`).
"""

from granflow.errors import FeatureError

from ._ellipse import dynamic_repose, fit_ellipse
from ._flux import rising_flux
from ._geometry import Field, steady_field
from ._scaling import fit_power_law, fit_scaling, format_scaling_table, scaling_table
from ._settling import settling, settling_from_positions, steady_state
from ._slices import slices
from ._surfaces import centre_of_circulation, equilibrium_surface, free_surface, head_and_toe

__all__ = [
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
    "steady_field",
    "Field",
    "FeatureError",
]
