"""Settling series: head, departure shoulder and centre of mass against time (thesis §3.4.3).

The DEM writer stores them per snapshot under ``/observables`` (docs/h5md.rst):
``head`` (max z of the beads), ``shoulder`` (max z of the beads touching the drum) and
``centre_of_mass`` (3,), all in metres.
"""

from __future__ import annotations

import os

import numpy as np
import xarray as xr

from ._common import axes

__all__ = ["read_observables", "series"]


def read_observables(path: str | os.PathLike) -> xr.Dataset:
    """The ``/observables`` time series of a granflow H5MD file as a Dataset.

    Parameters
    ----------
    path : str or path-like
        An H5MD file written by :func:`granflow.simulate`.

    Returns
    -------
    xarray.Dataset
        One variable per observable on dim ``time`` (s) (``centre_of_mass`` on
        (time, i)), with ``units`` and ``long_name``; attrs ``drum_rpm`` and
        ``drum_radius`` when the file has them.

    Raises
    ------
    KeyError
        When the file has no ``/observables`` group.
    """
    from granflow.h5md import read_observables as read_series
    from granflow.h5md import read_parameters

    series = read_series(path)
    data = {
        name: xr.Variable(
            ("time",) if value.ndim == 1 else ("time", "i"),
            np.asarray(value, dtype=float),
            {"units": series.units[name], "long_name": name.replace("_", " ")},
        )
        for name, value in series.values.items()
    }
    time = series.time
    params = read_parameters(path)
    attrs = {
        key: float(params[key])
        for key in ("drum_rpm", "drum_radius", "bead_diameter")
        if key in params
    }
    n = min(v.shape[0] for v in data.values()) if data else 0
    data = {k: v[:n] for k, v in data.items()}
    coords = {
        "time": (
            "time",
            (time[:n] if time is not None else np.arange(n, dtype=float)),
            {"units": "s", "long_name": "time"},
        )
    }
    if any(v.ndim == 2 for v in data.values()):
        coords["i"] = ["x", "y", "z"]
    return xr.Dataset(data, coords=coords, attrs=attrs)


def series(observables: xr.Dataset, ax=None):
    """Head, departure shoulder and centre-of-mass height against time.

    Parameters
    ----------
    observables : xarray.Dataset
        From :func:`read_observables` (variables ``head``, ``shoulder``,
        ``centre_of_mass``).
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; a new figure is made when None.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = axes(ax, figsize=(6.4, 4.0), layout="constrained")
    present = [n for n in ("head", "shoulder", "centre_of_mass") if n in observables]
    if not present:
        raise KeyError(
            "series needs the observables head, shoulder or centre_of_mass; got "
            f"{list(observables.data_vars)}"
        )
    labels = {
        "head": "head $H_h$",
        "shoulder": "departure shoulder $H_d$",
        "centre_of_mass": "centre of mass $H_c$",
    }
    styles = {"head": "-", "shoulder": "--", "centre_of_mass": ":"}
    t = observables["time"].values
    for name in present:
        da = observables[name]
        if "i" in da.dims:
            da = da.sel(i="z")
        ax.plot(t, np.asarray(da.values, dtype=float), styles[name], label=labels[name])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height z (m)")
    ax.legend(loc="best", fontsize="small")
    return ax
