"""Maps of binned fields on the (x, z) plane of the drum, with the drum outline.

The reference's figures (thesis §5, §6) show each field as a map of the bins of one run,
and the test space as a 3 × 3 layout of the nine speeds with one colour scale. ``map``
draws one panel, ``panels`` the layout; both take labelled xarray objects and return
matplotlib objects, so they compose with the rest of a notebook.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

from ._common import edges, pyplot
from ._quantities import QUANTITIES, quantity

__all__ = ["map", "panels", "drum_outline"]


def _label(da: xr.DataArray) -> str:
    name = da.attrs.get("long_name", da.name or "")
    sym = da.attrs.get("symbol")
    units = da.attrs.get("units", "")
    text = f"{name} {sym}" if sym and sym not in name else str(name)
    return f"{text} ({units})" if units and units != "1" else text


def _reduce_time(da: xr.DataArray, time: Any) -> xr.DataArray:
    if "time" not in da.dims:
        return da
    if time == "mean":
        attrs = da.attrs
        with np.errstate(invalid="ignore"):
            out = da.mean("time", skipna=True)
        return out.assign_attrs(attrs)
    if isinstance(time, (int, np.integer)):
        return da.isel(time=int(time))
    raise ValueError(f"time must be 'mean' or a frame index (int), got {time!r}")


def _prepare(da: xr.DataArray, time: Any, inside_only: bool) -> xr.DataArray:
    if not isinstance(da, xr.DataArray):
        raise TypeError(
            f"map expects an xarray.DataArray on dims (x, z), got {type(da).__name__}; "
            "for a Dataset use ds.granflow.map(name)"
        )
    da = _reduce_time(da, time)
    for dim in ("x", "z"):
        if dim not in da.dims:
            raise ValueError(
                f"map needs a DataArray with dims x and z (bin centres, m); {da.name!r} has "
                f"dims {da.dims}"
            )
    extra = [d for d in da.dims if d not in ("x", "z")]
    if extra:
        raise ValueError(
            f"map draws one (x, z) panel but {da.name!r} has the extra dims {extra}: select "
            "one entry (e.g. da.sel(rpm=35)), reduce the tensor components (a norm, "
            "granflow.plot.quantity) or draw a layout with granflow.plot.panels"
        )
    if inside_only and "inside" in da.coords:
        da = da.where(da.coords["inside"])
    return da.transpose("x", "z").compute()


def _limits(values: list[np.ndarray], log: bool, diverging: bool, vmin, vmax):
    flat = np.concatenate([np.ravel(v) for v in values]) if values else np.array([])
    flat = flat[np.isfinite(flat)]
    if log:
        flat = flat[flat > 0]
    if flat.size == 0:
        return vmin, vmax, False
    if diverging:
        m = float(np.percentile(np.abs(flat), 99)) or float(np.max(np.abs(flat))) or 1.0
        return (-m if vmin is None else vmin), (m if vmax is None else vmax), True
    lo = float(np.min(flat)) if vmin is None else vmin
    hi = float(np.max(flat)) if vmax is None else vmax
    if hi <= lo:
        hi = lo * 1.01 + (1e-30 if lo == 0 else 0)
    return lo, hi, True


def _norm(log: bool, lo, hi):
    from matplotlib.colors import LogNorm, Normalize

    return LogNorm(vmin=lo, vmax=hi) if log else Normalize(vmin=lo, vmax=hi)


def drum_outline(ax, drum_radius: float, centre=(0.0, 0.0), **kwargs):
    """Draw the drum wall, a circle of radius ``drum_radius`` (m), on ``ax``.

    Returns the matplotlib ``Circle`` patch.
    """
    from matplotlib.patches import Circle

    style = {"fill": False, "color": "0.2", "linewidth": 1.0}
    style.update(kwargs)
    circle = Circle(centre, drum_radius, **style)
    ax.add_patch(circle)
    return circle


def _draw(ax, da: xr.DataArray, norm, cmap, drum_radius):
    x = np.asarray(da["x"].values, dtype=float)
    z = np.asarray(da["z"].values, dtype=float)
    values = np.asarray(da.values, dtype=float)
    if isinstance(norm, type(None)):
        masked = np.ma.masked_invalid(values)
    else:
        bad = ~np.isfinite(values)
        from matplotlib.colors import LogNorm

        if isinstance(norm, LogNorm):
            bad |= values <= 0
        masked = np.ma.masked_array(values, mask=bad)
    mesh = ax.pcolormesh(edges(x), edges(z), masked.T, norm=norm, cmap=cmap, shading="flat")
    if drum_radius:
        drum_outline(ax, float(drum_radius))
        ax.set_xlim(-1.04 * drum_radius, 1.04 * drum_radius)
        ax.set_ylim(-1.04 * drum_radius, 1.04 * drum_radius)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    return mesh


def _style_for(da: xr.DataArray, log, cmap, vmin, vmax):
    q = QUANTITIES.get(str(da.name)) if da.name is not None else None
    if log is None:
        log = q.log if q else False
    if cmap is None:
        cmap = q.cmap if q else "viridis"
    diverging = q.diverging if q else False
    # a quantity bounded by its definition (the alignment cosine) keeps its whole range,
    # so maps of different runs read the same colour the same way
    if q is not None and q.limits is not None:
        vmin = q.limits[0] if vmin is None else vmin
        vmax = q.limits[1] if vmax is None else vmax
    return log, cmap, diverging, vmin, vmax


def map(
    da: xr.DataArray,
    ax=None,
    *,
    time: str | int = "mean",
    log: bool | None = None,
    cmap: str | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
    drum_radius: float | None = None,
    inside_only: bool = True,
    colorbar: bool = True,
    title: str | None = None,
):
    """Map of a binned scalar field on the (x, z) plane, with the drum outline.

    Parameters
    ----------
    da : xarray.DataArray
        A scalar field on dims (x, z), optionally with ``time`` (averaged or selected, see
        ``time``), e.g. ``ds.pressure`` or ``granflow.plot.quantity(ds, "speed")``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; a new figure is made when None.
    time : "mean" or int
        ``"mean"`` averages over ``time`` ignoring NaN (one value per bin, the mean of the
        snapshots or pooled windows); an int selects that frame.
    log : bool, optional
        Logarithmic colour scale (non-positive bins are left blank). Default: the
        quantity's own (|σk|, I, |S_L|/|L| and |D_vol|/|D_dev| are logarithmic).
    cmap : str, optional
        Colour map name; a diverging one, symmetric about 0, for the divergence.
    vmin, vmax : float, optional
        Colour limits, in the field's units. Default: the quantity's own range where its
        definition bounds it (the alignment: −1 to 1), else the finite range of the data.
    drum_radius : float, optional
        Drum radius (m) for the outline; default ``da.attrs["drum_radius"]`` when present.
    inside_only : bool
        Blank the bins that cross the drum wall (coordinate ``inside``), as the
        reference does.
    colorbar : bool
        Draw a colour bar labelled with ``long_name`` and ``units``.
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib.axes.Axes
        The axes; ``ax.collections[0]`` is the ``QuadMesh`` of the bins.

    Examples
    --------
    >>> import granflow.plot
    >>> ax = granflow.plot.map(ds.pressure)  # doctest: +SKIP
    """
    plt = pyplot()
    if drum_radius is None:
        drum_radius = da.attrs.get("drum_radius")
    attrs = dict(da.attrs)
    field = _prepare(da, time, inside_only)
    field.attrs = attrs
    log, cmap, diverging, vmin, vmax = _style_for(da, log, cmap, vmin, vmax)
    lo, hi, ok = _limits([field.values], log, diverging, vmin, vmax)
    if ax is None:
        _, ax = plt.subplots(figsize=(5.2, 4.4), layout="constrained")
    norm = _norm(log, lo, hi) if ok else None
    mesh = _draw(ax, field, norm, cmap, drum_radius)
    if not ok:
        ax.text(
            0.5,
            0.5,
            "no finite" + (" positive" if log else "") + " values",
            transform=ax.transAxes,
            ha="center",
            va="center",
        )
    if colorbar and ok:
        ax.figure.colorbar(mesh, ax=ax, label=_label(field))
    if title is not None:
        ax.set_title(title)
    return ax


def panels(
    da: xr.DataArray,
    dim: str = "rpm",
    *,
    ncols: int = 3,
    time: str | int = "mean",
    log: bool | None = None,
    cmap: str | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
    drum_radius: float | None = None,
    inside_only: bool = True,
    panel_size: float = 3.0,
):
    """The reference's panel layout: one map per entry of ``dim``, one shared colour scale.

    Parameters
    ----------
    da : xarray.DataArray
        A scalar field on (dim, x, z) and optionally ``time``, e.g. the speed of a sweep
        opened with :func:`granflow.open_sweep`.
    dim : str
        The dimension laid out in panels (``"rpm"`` for the test space).
    ncols : int
        Panels per row (3 gives the reference's 3 × 3 layout for nine speeds).
    time, log, cmap, vmin, vmax, drum_radius, inside_only
        As in :func:`map`; the colour limits are shared by all panels.
    panel_size : float
        Width of one panel in inches.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; its axes are ``fig.axes[:n]`` in the order of ``dim``, the colour bar
        last.
    """
    plt = pyplot()
    if dim not in da.dims:
        raise ValueError(
            f"panels lays out the dim {dim!r} but {da.name!r} has dims {da.dims}; open several "
            "runs with granflow.open_sweep to get an 'rpm' dim, or pass dim="
        )
    if drum_radius is None:
        drum_radius = da.attrs.get("drum_radius")
    attrs = dict(da.attrs)
    keys = list(da[dim].values)
    fields = []
    for k in range(len(keys)):
        f = _prepare(da.isel({dim: k}).drop_vars(dim, errors="ignore"), time, inside_only)
        f.attrs = attrs
        fields.append(f)
    log, cmap, diverging, vmin, vmax = _style_for(da, log, cmap, vmin, vmax)
    lo, hi, ok = _limits([f.values for f in fields], log, diverging, vmin, vmax)
    norm = _norm(log, lo, hi) if ok else None
    n = len(keys)
    ncols = max(1, min(ncols, n))
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(
        nrows,
        ncols,
        figsize=(panel_size * ncols + 1.2, panel_size * nrows),
        squeeze=False,
        sharex=True,
        sharey=True,
        layout="constrained",
    )
    units = da[dim].attrs.get("units", "")
    mesh = None
    for k, (ax, f) in enumerate(zip(axes.flat, fields)):
        mesh = _draw(ax, f, norm, cmap, drum_radius)
        label = f"{keys[k]:g}" if isinstance(keys[k], (int, float, np.number)) else str(keys[k])
        ax.set_title(f"{dim} = {label} {units}".strip() if dim != "rpm" else f"{label} rpm")
        if k % ncols:
            ax.set_ylabel("")
        if k < n - ncols:
            ax.set_xlabel("")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    if ok and mesh is not None:
        f0 = fields[0]
        fig.colorbar(mesh, ax=axes, label=_label(f0), shrink=0.8)
    return fig


def occupied(ds: xr.Dataset, da: xr.DataArray) -> xr.DataArray:
    """``da`` blank (NaN) where the bin holds no particle centre (``ds["bead_count"] == 0``).

    An empty bin has no material: its stresses and pressure are 0 by the sums, not a
    measurement, and would otherwise paint the space above the bed as "zero stress".
    """
    if "bead_count" not in ds.variables:
        return da
    attrs = dict(da.attrs)
    return da.where(ds["bead_count"] > 0).assign_attrs(attrs)


def quantity_map(ds: xr.Dataset, name: str, ax=None, *, occupied_only: bool = True, **kwargs):
    """Map of a quantity of ``ds`` by name (see :func:`granflow.plot.quantity`).

    Keyword arguments are those of :func:`map`; the drum outline comes from
    ``ds.attrs["drum_radius"]``. With ``occupied_only`` (default) bins (and windows)
    without particles are blank.
    """
    kwargs.setdefault("drum_radius", ds.attrs.get("drum_radius"))
    da = quantity(ds, name)
    return map(occupied(ds, da) if occupied_only else da, ax, **kwargs)


def quantity_panels(
    ds: xr.Dataset, name: str, dim: str = "rpm", *, occupied_only: bool = True, **kwargs
):
    """Panel layout of a quantity of ``ds`` by name (see :func:`panels`)."""
    kwargs.setdefault("drum_radius", ds.attrs.get("drum_radius"))
    da = quantity(ds, name)
    return panels(occupied(ds, da) if occupied_only else da, dim, **kwargs)
