"""Plots of the flow features: surfaces and slices over a field map, scaling, settling.

Every function draws on ``ax`` (a new figure when None) and returns the Axes.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from granflow.errors import FeatureError
from granflow.features import steady_field

from ._common import axes, edges

__all__ = ["plot_features", "plot_feature", "plot_scaling", "plot_settling"]


#: figure size of a new figure (a square: the maps are drawn at equal aspect)
_FIGURE = {"figsize": (6, 6)}


def plot_feature(feature: xr.Dataset, ax=None, **kwargs):
    """Draw one feature (a surface, head and toe, centre, slices, ellipse) on ``ax``.

    The kind is read from ``feature.attrs["feature"]``; keyword arguments go to
    matplotlib.
    """
    ax = axes(ax, **_FIGURE)
    kind = feature.attrs.get("feature")
    if kind in ("free_surface", "equilibrium_surface"):
        style = {
            "color": "tab:red" if kind == "free_surface" else "tab:cyan",
            "lw": 2,
            "label": kind.replace("_", " "),
        }
        style.update(kwargs)
        ax.plot(feature["x"].values, feature["z"].values, **style)
    elif kind == "head_and_toe":
        style = {"color": "k", "marker": "^", "ls": "none", "ms": 8}
        style.update(kwargs)
        ax.plot(feature["x"].values, feature["z"].values, **style)
        for p in feature["point"].values:
            ax.annotate(
                str(p),
                (float(feature.x.sel(point=p)), float(feature.z.sel(point=p))),
                textcoords="offset points",
                xytext=(4, 4),
            )
    elif kind == "centre_of_circulation":
        style = {
            "color": "k",
            "marker": "x",
            "ms": 10,
            "mew": 2,
            "ls": "none",
            "label": "centre of circulation",
        }
        style.update(kwargs)
        ax.plot([float(feature["x"])], [float(feature["z"])], **style)
    elif kind == "slices":
        style = {"color": "0.2", "lw": 1}
        style.update(kwargs)
        for q in range(feature.sizes["slice"]):
            ax.plot(
                [float(feature.x0[q]), float(feature.x1[q])],
                [float(feature.z0[q]), float(feature.z1[q])],
                **style,
            )
    elif kind in ("ellipse", "dynamic_repose"):
        a, b = float(feature.semi_major), float(feature.semi_minor)
        ang = np.radians(float(feature.angle)) if np.isfinite(feature.angle) else 0.0
        th = np.linspace(0, 2 * np.pi, 361)
        cx, cz = float(feature.center_x), float(feature.center_z)
        x = cx + a * np.cos(th) * np.cos(ang) - b * np.sin(th) * np.sin(ang)
        z = cz + a * np.cos(th) * np.sin(ang) + b * np.sin(th) * np.cos(ang)
        style = {"color": "tab:purple", "ls": "--", "lw": 1.5, "label": "fitted ellipse"}
        style.update(kwargs)
        ax.plot(x, z, **style)
        ax.plot(
            [cx - a * np.cos(ang), cx + a * np.cos(ang)],
            [cz - a * np.sin(ang), cz + a * np.sin(ang)],
            color=style["color"],
            lw=0.8,
        )
    else:
        raise FeatureError(
            f"plot_feature: unknown feature {kind!r}; expected the output of "
            "free_surface, equilibrium_surface, head_and_toe, "
            "centre_of_circulation, slices or fit_ellipse"
        )
    ax.set_aspect("equal")
    return ax


def plot_features(
    ds: xr.Dataset,
    *features: xr.Dataset,
    background: str = "speed",
    ax=None,
    cmap: str = "viridis",
    legend: bool = True,
):
    """Map of ``background`` (``"speed"`` or a variable on x, z) with features drawn over it.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run (its time dim is collapsed as for the features).
    *features : xarray.Dataset
        Outputs of the feature functions, drawn in order.
    background : str
        ``"speed"`` (|v|, m s-1), ``"bead_count"``, or any variable on (x, z) / (time, x, z).
    """
    ax = axes(ax, **_FIGURE)
    field = steady_field(ds, who="plot_features", need_velocity="velocity" in ds)
    if background == "speed":
        val, label = field.speed, "|v| (m s-1)"
    elif background == "bead_count":
        val, label = np.where(field.occupied, field.count, np.nan), "bead count"
    elif background in ds:
        da = ds[background]
        if "time" in da.dims:
            da = da.mean("time")
        val = np.asarray(da.transpose("x", "z").values, float)
        label = f"{da.attrs.get('long_name', background)} ({da.attrs.get('units', '')})"
    else:
        raise FeatureError(
            f"plot_features: background {background!r} is neither 'speed', "
            "'bead_count' nor a variable of the Dataset"
        )
    m = ax.pcolormesh(edges(field.x), edges(field.z), val.T, cmap=cmap, shading="flat")
    ax.figure.colorbar(m, ax=ax, label=label, shrink=0.8)
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(
        field.centre[0] + field.drum_radius * np.cos(th),
        field.centre[1] + field.drum_radius * np.sin(th),
        color="k",
        lw=1,
    )
    for f in features:
        plot_feature(f, ax=ax)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal")
    if legend and features:
        ax.legend(loc="upper right", fontsize="small")
    return ax


def plot_scaling(sl, fit: xr.Dataset | None = None, *, velocity: str = "tangential", ax=None):
    """``sqrt(Q*)`` against ``h/d`` for slices (one Dataset or a list), with a fitted law."""
    ax = axes(ax, **_FIGURE)
    items = sl if isinstance(sl, (list, tuple)) else [sl]
    var = "flux" if velocity == "tangential" else "flux_total"
    for s_ in items:
        d = float(s_.attrs["bead_diameter"])
        lab = f"{s_.attrs['drum_rpm']:g} rpm" if "drum_rpm" in s_.attrs else None
        with np.errstate(invalid="ignore"):
            ax.plot(s_.thickness / d, np.sqrt(s_[var].where(s_[var] > 0)), "o", ms=4, label=lab)
    if fit is not None:
        a, m = (float(fit.value.sel(param=p)) for p in ("a", "m"))
        lo, hi = ax.get_xlim()
        hh = np.linspace(max(lo, 1e-3), hi, 100)
        ax.plot(hh, a * hh**m, "k-", label=f"a = {a:.3g}, m = {m:.3g}")
    ax.set_xlabel("h / d")
    ax.set_ylabel("sqrt(Q*)" if velocity == "tangential" else "sqrt(Q*_tot)")
    ax.legend(fontsize="small")
    return ax


def plot_settling(series: xr.Dataset, steady: xr.Dataset | None = None, ax=None):
    """Head, shoulder and centre-of-mass height against time, with the steady start."""
    ax = axes(ax, **_FIGURE)
    t = series["time"].values
    for name in ("head", "shoulder", "centre_of_mass"):
        if name in series:
            y = series[name]
            if "i" in y.dims:
                y = y.sel(i="z")
            ax.plot(t, y.values, label=name.replace("_", " "))
    if steady is not None:
        ax.axvline(float(steady.first_time), color="k", ls=":", label="steady from")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height (m)")
    ax.legend(fontsize="small")
    return ax
