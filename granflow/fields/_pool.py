"""Exact pooling of snapshots and window averages with standard errors.

The reference pools 10 snapshots into each bin (the particles of all 10 together),
computes the fields, and averages the 40 pooled results (thesis §5.2). Here:

- :func:`pool` sums the ``moment_*`` variables over windows of consecutive snapshots and
  re-derives every field from the sums: exactly the fields of binning the concatenated
  particles of each window (the moments are extensive).
- :func:`average` takes the mean of each field over the windows and its standard error of
  the mean, ``<name>_sem = std(ddof=1) / sqrt(n)``, over the ``n`` windows where the field is
  defined (NaN where n < 2), so maps come with error bars. ``pool(ds, time=10,
  average=True)`` does both.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import xarray as xr

from ._derive import FIELD_ATTRS, derive

__all__ = ["pool", "average"]


def pool(
    ds: xr.Dataset,
    time: int | None = None,
    *,
    average: bool = False,
    boundary: Literal["trim", "exact"] = "trim",
    method: str | None = None,
    min_count: int | None = None,
    kinetic_stress: str | None = None,
    shear_rate: str | None = None,
    bead_diameter: float | None = None,
    particle_density: float | None = None,
    **windows: int,
) -> xr.Dataset:
    """Pool windows of snapshots exactly (sums of moments) and re-derive the fields.

    Parameters
    ----------
    ds : xarray.Dataset
        A Dataset with ``moment_*`` variables (from :func:`granflow.open`,
        :func:`moments_to_dataset` or :func:`derive`), numpy- or dask-backed.
    time : int
        Snapshots per window along ``time``. Other dims (not x, z) pool by keyword,
        e.g. ``pool(ds, run=3)``.
    average : bool
        Also average the pooled fields over the windows (:func:`average`): the result has
        no windowed dim and carries ``<name>_sem``.
    boundary : {"trim", "exact"}
        "trim" drops an incomplete last window (and says so in ``attrs["notes"]``);
        "exact" raises unless the windows tile the dim.
    method, min_count, kinetic_stress, shear_rate, bead_diameter, particle_density
        Passed to :func:`derive`; by default those recorded in ``ds.attrs`` by a previous
        :func:`derive` (else derive's defaults).

    Returns
    -------
    xarray.Dataset
        Fields and summed moments per window. The ``time`` coord is the mean time of the
        window, ``step`` its first step, ``time_first``/``time_last`` its first and last
        snapshot times (s).

    Examples
    --------
    >>> import numpy as np
    >>> from granflow.fields import Grid, frame_moments, moments_to_dataset
    >>> g = Grid(np.array([0.0, 1.0]), np.array([0.0, 1.0]), 1.0)
    >>> rng = np.random.default_rng(0)
    >>> frames = [frame_moments(g, rng.random((20, 3)), rng.normal(size=(20, 3)), None,
    ...                         np.ones(20)) for _ in range(4)]
    >>> ds = moments_to_dataset(frames, g, np.arange(4.0), np.arange(4))
    >>> pool(ds, time=2).sizes["time"], int(pool(ds, time=4)["bead_count"].item())
    (2, 80)
    >>> mean = pool(ds, time=2, average=True)
    >>> sorted(v for v in mean.data_vars if v.startswith("density"))
    ['density', 'density_sem']
    """
    if not isinstance(ds, xr.Dataset):
        raise TypeError(
            f"pool: expected an xarray.Dataset with moment_* variables; received {type(ds).__name__}."
        )
    if time is not None:
        windows = {"time": time, **windows}
    if not windows:
        raise ValueError(
            "pool: give a window size, e.g. pool(ds, time=10) for 10 snapshots per window."
        )
    moments = [v for v in ds.data_vars if v.startswith("moment_")]
    if not moments:
        raise ValueError(
            "pool: the Dataset has no moment_* variables, so it cannot be pooled exactly "
            "(were they dropped?). Open the file with granflow.open, which keeps them."
        )
    if boundary not in ("trim", "exact"):
        raise ValueError(f"pool: boundary must be 'trim' or 'exact'; received {boundary!r}.")
    notes = dict(ds.attrs)
    for dim, size in windows.items():
        if dim in ("x", "z", "i", "j"):
            raise ValueError(
                f"pool: cannot pool along {dim!r}: moments are taken relative to each bin's "
                "centre, so merging bins is not a plain sum. Bin on a coarser Grid instead."
            )
        if dim not in ds.dims:
            raise ValueError(
                f"pool: the Dataset has no dim {dim!r}; its dims are {tuple(ds.dims)}."
            )
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise ValueError(
                f"pool: the window along {dim!r} must be a positive integer; received {size!r}."
            )
        n = ds.sizes[dim]
        if size > n:
            raise ValueError(
                f"pool: a window of {size} along {dim!r} is longer than the {n} entries there."
            )
        if n % size:
            if boundary == "exact":
                raise ValueError(
                    f"pool: {n} entries along {dim!r} do not split into windows of {size}; "
                    "use boundary='trim' to drop the incomplete last window or choose a divisor."
                )
            from ._derive import _add_note

            _add_note(
                notes,
                f"pool: the last {n % size} of {n} entries along {dim!r} did not fill a window of {size} and were dropped.",
            )

    sub = ds[moments]
    coord_func: dict[str, Any] = {}
    extra = {}
    if "time" in windows:
        coord_func = {"time": "mean"}
        if "step" in ds.coords:
            coord_func["step"] = "min"
        tcoarse = ds["time"].coarsen(time=windows["time"], boundary="trim")
        extra = {
            "time_first": (
                "time",
                tcoarse.min().values,
                {"units": "s", "long_name": "first snapshot time of the window"},
            ),
            "time_last": (
                "time",
                tcoarse.max().values,
                {"units": "s", "long_name": "last snapshot time of the window"},
            ),
        }
    summed = sub.coarsen(windows, boundary="trim", coord_func=coord_func or "mean").reduce(
        np.sum
    )  # no NaN scan
    if extra:
        summed = summed.assign_coords(extra)
    for v in moments:
        summed[v].attrs = dict(ds[v].attrs)
    summed.attrs = notes
    kwargs = {
        "method": method if method is not None else ds.attrs.get("fields_method", "full"),
        "min_count": min_count if min_count is not None else ds.attrs.get("fields_min_count", 4),
        "kinetic_stress": kinetic_stress
        if kinetic_stress is not None
        else ds.attrs.get("fields_kinetic_stress", "mean"),
        "shear_rate": shear_rate
        if shear_rate is not None
        else ds.attrs.get("fields_shear_rate", "in_plane"),
        "bead_diameter": bead_diameter,
        "particle_density": particle_density,
    }
    pooled = derive(summed, **kwargs)
    pooled.attrs["pooled"] = ", ".join(f"{k}={v}" for k, v in windows.items())
    if average:
        return _average(pooled, dim=tuple(windows))
    return pooled


def average(ds: xr.Dataset, dim: str | tuple[str, ...] = "time") -> xr.Dataset:
    """Mean of each field over windows, with its standard error of the mean.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields per window (typically ``pool(ds, time=10)``).
    dim : str or tuple of str
        The dim(s) the windows run along.

    Returns
    -------
    xarray.Dataset
        For each field ``<name>`` of the contract: the mean over the windows where it is
        defined (NaN-skipping) and ``<name>_sem = std(ddof=1) / sqrt(n)``, NaN where fewer
        than 2 windows define it; ``n_windows`` the number of windows. The ``moment_*``
        variables are dropped (a mean of pooled fields is not a pooled moment; for the
        fields of all windows pooled together use ``pool(ds, time=ds.sizes["time"])``).

    Notes
    -----
    The standard error assumes independent windows. Snapshots of a steady flow are
    correlated over some time; make the windows longer than that correlation time (or
    treat ``_sem`` as a lower bound).
    """
    dims = (dim,) if isinstance(dim, str) else tuple(dim)
    for d in dims:
        if d not in ds.dims:
            raise ValueError(
                f"average: the Dataset has no dim {d!r}; its dims are {tuple(ds.dims)}."
            )
    fields = [v for v in ds.data_vars if v in FIELD_ATTRS]
    if not fields:
        raise ValueError(
            "average: the Dataset has no fields; derive them first (granflow.fields.derive or pool)."
        )
    out = {}
    with np.errstate(all="ignore"):
        for name in fields:
            a = ds[name].astype(np.float64)
            n = a.notnull().sum(dims)
            mean = a.mean(dims, skipna=True)
            sem = (a.std(dims, ddof=1, skipna=True) / np.sqrt(n)).where(n >= 2)
            units = ds[name].attrs.get("units", "1")
            long_name = ds[name].attrs.get("long_name", name)
            mean.attrs = {"units": units, "long_name": f"window mean of {long_name}"}
            sem.attrs = {"units": units, "long_name": f"standard error of the mean of {long_name}"}
            out[name] = mean
            out[f"{name}_sem"] = sem
    res = xr.Dataset(out)
    nwin = int(np.prod([ds.sizes[d] for d in dims]))
    res = res.assign_coords(n_windows=nwin)
    res["n_windows"].attrs = {"units": "1", "long_name": "number of windows averaged"}
    res.attrs = dict(ds.attrs)
    res.attrs["averaged_over"] = ", ".join(dims)
    return res


_average = average  # pool() has a parameter named average
