"""Every figure of granflow: field maps, sweep panels, series, the laws and the features.

Every function takes labelled xarray objects and returns matplotlib objects (Axes or
Figure), so it composes with a notebook's own figures::

    import granflow as gf
    import granflow.plot

    ds = gf.open("run.h5")
    gf.plot.map(ds.pressure)                 # one (x, z) map, mean over time
    ds.granflow.map("speed")                 # the same by quantity name (accessor)
    gf.plot.panels(gf.plot.quantity(sweep, "speed"), "rpm")   # 3 x 3 test-space layout

Public names:

* field maps: :func:`map`, :func:`panels`, :func:`quantity_map`, :func:`quantity_panels`,
  :func:`drum_outline`, :func:`occupied`, and the map quantities :func:`quantity`,
  :class:`Quantity`, :data:`QUANTITIES`;
* settling series: :func:`read_observables`, :func:`series`;
* the constitutive laws (:mod:`granflow.laws`): :func:`plot_friction`,
  :func:`plot_packing`, :func:`plot_coaxiality_vs_inertial`,
  :func:`plot_coaxiality_histograms` and its data :func:`coaxiality_histograms`,
  :func:`plot_colinearity`;
* the flow features (:mod:`granflow.features`): :func:`plot_features`,
  :func:`plot_feature`, :func:`plot_scaling`, :func:`plot_settling`;
* the ``ds.granflow`` accessor, :class:`GranflowAccessor`.

Importing this package registers the accessor; matplotlib is imported only when
something is drawn.
"""

from __future__ import annotations

import xarray as xr

from ._features import plot_feature, plot_features, plot_scaling, plot_settling
from ._laws import (
    coaxiality_histograms,
    plot_coaxiality_histograms,
    plot_coaxiality_vs_inertial,
    plot_colinearity,
    plot_friction,
    plot_packing,
)
from ._maps import drum_outline, map, occupied, panels, quantity_map, quantity_panels
from ._quantities import QUANTITIES, Quantity, quantity
from ._series import read_observables, series

__all__ = [
    "QUANTITIES",
    "Quantity",
    "GranflowAccessor",
    "drum_outline",
    "map",
    "occupied",
    "panels",
    "quantity",
    "quantity_map",
    "quantity_panels",
    "read_observables",
    "series",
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
]


@xr.register_dataset_accessor("granflow")
class GranflowAccessor:
    """``ds.granflow``: granflow's plots and quantities on a contract Dataset.

    Examples
    --------
    >>> import granflow.plot
    >>> ax = ds.granflow.map("pressure")          # doctest: +SKIP
    >>> fig = sweep.granflow.panels("speed")      # doctest: +SKIP
    """

    def __init__(self, ds: xr.Dataset):
        self._ds = ds

    def quantity(self, name: str) -> xr.DataArray:
        """The named map quantity, see :func:`granflow.plot.quantity`."""
        return quantity(self._ds, name)

    def map(self, name: str, ax=None, **kwargs):
        """Map of the named quantity (|v|, p, φ, ...), see :func:`granflow.plot.map`.

        Returns the matplotlib Axes.
        """
        return quantity_map(self._ds, name, ax, **kwargs)

    def panels(self, name: str, dim: str = "rpm", **kwargs):
        """Panel layout (one map per ``dim`` entry, shared colour scale).

        See :func:`granflow.plot.panels`; returns the matplotlib Figure.
        """
        return quantity_panels(self._ds, name, dim, **kwargs)
