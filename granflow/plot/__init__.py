"""Plots of granflow Datasets: field maps with the drum outline, sweep panels, series.

Every function takes labelled xarray objects and returns matplotlib objects (Axes or
Figure), so it composes with a notebook's own figures::

    import granflow as gf
    import granflow.plot

    ds = gf.open("run.h5")
    gf.plot.map(ds.pressure)                 # one (x, z) map, mean over time
    ds.granflow.map("speed")                 # the same by quantity name (accessor)
    gf.plot.panels(gf.plot.quantity(sweep, "speed"), "rpm")   # 3 x 3 test-space layout

The plots of the laws and flow features live beside their analyses in
:mod:`granflow.laws` and are re-exported here (``plot_friction``, ``plot_packing``,
``plot_features``, ``plot_scaling``, ...), imported on first use.

Importing this package registers the ``ds.granflow`` Dataset accessor; matplotlib is
imported only when something is drawn.
"""

from __future__ import annotations

import xarray as xr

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
]

# plots defined beside their analyses in granflow.laws, re-exported on first use (so that
# importing granflow.plot stays light)
_LAW_PLOTS = (
    "plot_friction",
    "plot_packing",
    "plot_coaxiality_vs_inertial",
    "plot_coaxiality_histograms",
    "plot_colinearity",
    "plot_features",
    "plot_feature",
    "plot_scaling",
    "plot_settling",
)
__all__ += list(_LAW_PLOTS)


def __getattr__(name: str):
    if name in _LAW_PLOTS:
        from granflow import laws

        return getattr(laws, name)
    raise AttributeError(f"module 'granflow.plot' has no attribute {name!r}")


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
