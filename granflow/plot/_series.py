"""Settling series: head, departure shoulder and centre of mass against time (thesis §3.4.3).

The DEM writer stores them per snapshot under ``/observables`` (docs/h5md.rst):
``head`` (max z of the beads), ``shoulder`` (max z of the beads touching the drum) and
``centre_of_mass`` (3,), all in metres.
"""

from __future__ import annotations

import os

import numpy as np
import xarray as xr

__all__ = ["read_observables", "series"]

_UNITS = {"kinetic_energy": "J", "head": "m", "shoulder": "m", "centre_of_mass": "m",
          "contact_count": "1", "wall_contact_count": "1"}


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
    import h5py

    with h5py.File(path, "r") as f:
        if "observables" not in f:
            raise KeyError(
                f"{os.fspath(path)}: no /observables group; expected the head, shoulder and "
                "centre_of_mass series a granflow.simulate run writes (docs/h5md.rst)"
            )
        obs = f["observables"]
        data = {}
        time = None
        for name, group in obs.items():
            if not isinstance(group, h5py.Group) or "value" not in group:
                continue
            n = len(group["step"]) if "step" in group else len(group["value"])
            value = np.asarray(group["value"][:n], dtype=float)
            if time is None and "time" in group:
                time = np.asarray(group["time"][:n], dtype=float)
            dims = ("time",) if value.ndim == 1 else ("time", "i")
            unit = group["value"].attrs.get("unit", _UNITS.get(name, ""))
            if isinstance(unit, bytes):
                unit = unit.decode()
            data[name] = xr.Variable(dims, value, {"units": str(unit),
                                                    "long_name": name.replace("_", " ")})
        attrs = {}
        if "parameters" in f:
            for key in ("drum_rpm", "drum_radius", "bead_diameter"):
                if key in f["parameters"].attrs:
                    attrs[key] = float(f["parameters"].attrs[key])
    n = min(v.shape[0] for v in data.values()) if data else 0
    data = {k: v[:n] for k, v in data.items()}
    coords = {"time": ("time", (time[:n] if time is not None else np.arange(n, dtype=float)),
                       {"units": "s", "long_name": "time"})}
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
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    present = [n for n in ("head", "shoulder", "centre_of_mass") if n in observables]
    if not present:
        raise KeyError(
            "series needs the observables head, shoulder or centre_of_mass; got "
            f"{list(observables.data_vars)}"
        )
    labels = {"head": "head $H_h$", "shoulder": "departure shoulder $H_d$",
              "centre_of_mass": "centre of mass $H_c$"}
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
