"""Plots of the constitutive-law assessment (the reference's Figures 6.7-6.14).

Each function takes the contract Dataset (or fit results), draws on ``ax`` (a new figure
when None) and returns the matplotlib Axes; matplotlib is imported only when drawing.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import xarray as xr

from granflow.laws import (
    FitError,
    evaluate,
    fit_friction,
    fit_packing,
    get_law,
    law_names,
    select_samples,
)

from ._common import axes

__all__ = [
    "plot_friction",
    "plot_packing",
    "plot_coaxiality_vs_inertial",
    "coaxiality_histograms",
    "plot_coaxiality_histograms",
    "plot_colinearity",
]

_SELECT = ("I_range", "max_coaxiality", "inside_only", "min_count")


#: a new figure for one of these plots
_FIGURE = {"figsize": (6.0, 4.2), "layout": "constrained"}


def _fits_for(ds, fits, kind, selection):
    """Normalise ``fits`` to a {label: fit Dataset} dict ("all" fits every law)."""
    if fits is None:
        return {}
    if isinstance(fits, str) and fits == "all":
        fitter = fit_friction if kind == "friction" else fit_packing
        out = {}
        for nm in law_names(kind):
            try:
                out[nm] = fitter(ds, nm, **selection)
            except FitError:
                continue  # a law that cannot be fitted is simply not drawn
        return out
    if isinstance(fits, xr.Dataset):
        return {fits.attrs.get("law", "fit"): fits}
    if isinstance(fits, Mapping):
        return dict(fits)
    return {f.attrs.get("law", f"fit {k}"): f for k, f in enumerate(fits)}


def _law_label(fit) -> str:
    lobj = get_law(fit.attrs["law"], fit.attrs["kind"])
    return f"{lobj.title}, RMSE {float(fit['rmse']):.3g}"


def _scatter_vs_I(ds, yname, ylabel, kind, fits, ax, xscale, color_by, selection, norm, samples):
    if samples not in ("bin", "flat"):
        raise ValueError(
            f"plot: samples must be 'bin' (one point per bin, the mean over its windows, as "
            f"the fits use by default) or 'flat' (every window); got {samples!r}."
        )
    # the points drawn are the samples fitted: one per bin by default, as fit_friction and
    # fit_packing average each bin over its windows before fitting
    s = select_samples(ds, norm=norm, samples=samples, **selection)
    if yname not in s:
        raise ValueError(
            f"plot: ds has no {yname!r} to plot; got variables {sorted(ds.data_vars)}."
        )
    I = s["inertial_number"].values
    y = s[yname].values
    ok = np.isfinite(y) & ((I > 0) if xscale == "log" else np.ones_like(I, bool))
    ax = axes(ax, **_FIGURE)
    if color_by is not None and color_by in s:
        c = s[color_by].values[ok]
        sc = ax.scatter(I[ok], y[ok], c=c, s=6, cmap="viridis", alpha=0.8, linewidths=0)
        units = s[color_by].attrs.get("units", "")
        ax.figure.colorbar(sc, ax=ax, label=f"{color_by} [{units}]" if units else color_by)
    else:
        ax.scatter(I[ok], y[ok], s=6, color="0.3", alpha=0.6, linewidths=0)
    sel = {**selection, "samples": samples}
    fdict = _fits_for(ds, fits, kind, {**sel, **({"norm": norm} if kind == "friction" else {})})
    if ok.any():
        lo, hi = I[ok].min(), I[ok].max()
        xs = np.geomspace(max(lo, 1e-12), hi, 300) if xscale == "log" else np.linspace(lo, hi, 300)
        for _label, fit in fdict.items():
            ax.plot(xs, evaluate(fit, xs), lw=1.8, label=_law_label(fit))
    ax.set_xscale(xscale)
    ax.set_xlabel("inertial number I")
    ax.set_ylabel(ylabel)
    if fdict:
        ax.legend(fontsize="small")
    return ax


def plot_friction(
    ds: xr.Dataset,
    fits="all",
    *,
    ax=None,
    xscale: str = "log",
    color_by: str | None = "coaxiality",
    norm: str = "jop",
    samples: str = "bin",
    **selection,
):
    """μ against I, one point per selected bin, coloured by θ, with fitted laws (Figs 6.11-6.12).

    The points are the samples :func:`~granflow.laws.fit_friction` fits: each bin's mean
    over the windows that pass the selection (``samples="bin"``), so their number is the
    fit's ``n``.

    Parameters
    ----------
    ds : xarray.Dataset
        Contract Dataset (``inertial_number``, ``friction`` or ``shear_stress`` +
        ``pressure``; ``coaxiality`` for the colours).
    fits : "all", fit Dataset, sequence or mapping of them, or None
        Laws to draw; "all" fits every friction law to the same bins (laws that fail are
        skipped).
    ax : matplotlib Axes, optional
    xscale : {"log", "linear"}
    color_by : str or None
        Sample variable for the colours (``"coaxiality"``, ``"packing_fraction"``).
    norm : {"jop", "frobenius"}
    samples : {"bin", "flat"}
        "bin" (default): one point per bin, its mean over the windows, and the laws of
        ``fits="all"`` fitted to those; "flat": every window of every bin, and the laws
        fitted to every window (see :func:`~granflow.laws.select_samples`).
    **selection
        ``I_range``, ``max_coaxiality``, ``inside_only``, ``min_count`` as in
        :func:`~granflow.laws.fit_friction`.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> ax = gf.plot.plot_friction(pooled, xscale="log")               # doctest: +SKIP
    >>> ax = gf.plot.plot_friction(sweep, fits=None, color_by="rpm")   # doctest: +SKIP
    """
    ylabel = "friction μ = |τ|_J / p" if norm == "jop" else "friction μ = |τ| / p"
    return _scatter_vs_I(
        ds, "friction", ylabel, "friction", fits, ax, xscale, color_by, selection, norm, samples
    )


def plot_packing(
    ds: xr.Dataset,
    fits="all",
    *,
    ax=None,
    xscale: str = "log",
    color_by: str | None = "coaxiality",
    samples: str = "bin",
    **selection,
):
    """φ against I, one point per selected bin, coloured by θ, with fitted laws (Figs 6.13-6.14).

    Parameters are those of :func:`plot_friction` (packing laws): the points are the
    samples :func:`~granflow.laws.fit_packing` fits. Returns the Axes.
    """
    return _scatter_vs_I(
        ds,
        "packing_fraction",
        "packing fraction φ",
        "packing",
        fits,
        ax,
        xscale,
        color_by,
        selection,
        "jop",
        samples,
    )


def plot_coaxiality_vs_inertial(
    ds: xr.Dataset,
    *,
    ax=None,
    color_by: str | None = "packing_fraction",
    **selection,
):
    """θ against I (log), coloured by φ (the reference's Figure 6.7). Returns the Axes."""
    s = select_samples(ds, **selection)
    if "coaxiality" not in s:
        raise ValueError(
            "plot_coaxiality_vs_inertial: ds has no 'coaxiality'. Fix: "
            "ds['coaxiality'] = granflow.fields.coaxiality(ds.shear_stress, ds.strain_rate)."
        )
    I = s["inertial_number"].values
    th = s["coaxiality"].values
    ok = np.isfinite(th) & (I > 0)
    ax = axes(ax, **_FIGURE)
    if color_by is not None and color_by in s:
        sc = ax.scatter(I[ok], th[ok], c=s[color_by].values[ok], s=6, cmap="viridis", linewidths=0)
        ax.figure.colorbar(sc, ax=ax, label=color_by)
    else:
        ax.scatter(I[ok], th[ok], s=6, color="0.3", linewidths=0)
    ax.set_xscale("log")
    ax.set_xlabel("inertial number I")
    ax.set_ylabel("coaxiality θ [degree]")
    ax.set_ylim(0, 45)
    return ax


def _runs(runs, dim):
    if isinstance(runs, xr.Dataset):
        runs = runs["coaxiality"] if dim not in runs.dims else runs
        if isinstance(runs, xr.Dataset):
            return {runs[dim].values[k].item(): runs.isel({dim: k}) for k in range(runs.sizes[dim])}
        return {"run": runs}
    if isinstance(runs, xr.DataArray):
        if dim in runs.dims:
            return {
                runs[dim].values[k].item() if dim in runs.coords else k: runs.isel({dim: k})
                for k in range(runs.sizes[dim])
            }
        return {"run": runs}
    if isinstance(runs, Mapping):
        return dict(runs)
    return {k: r for k, r in enumerate(runs)}


def coaxiality_histograms(
    runs,
    *,
    dim: str = "rpm",
    bins: int = 50,
    theta_range: tuple[float, float] = (1e-2, 45.0),
    inside_only: bool = True,
    min_count: int = 0,
) -> xr.DataArray:
    """Normalised histograms of θ per run on log-spaced bins (data of Figure 6.8).

    Parameters
    ----------
    runs : Dataset with dim ``dim``, DataArray, mapping {label: Dataset or DataArray}, or list
        Where a run is a Dataset, its ``coaxiality`` is used, restricted to ``inside``
        bins (if ``inside_only``) with ``count >= min_count``.
    dim : str
        Dim that separates runs in a single Dataset (default ``"rpm"``).
    bins : int
        Number of log-spaced θ bins (the reference uses 50).
    theta_range : (float, float)
        θ range [degree]; θ outside it (including θ = 0) is not counted.

    Returns
    -------
    xarray.DataArray
        Dims (``run``, ``theta``): fraction of each run's counted bins in each θ bin (rows
        sum to 1, NaN for a run with none); coords ``theta`` (geometric bin centres),
        ``theta_edges`` is in the attrs.
    """
    lo, hi = (float(v) for v in theta_range)
    if not (0 < lo < hi):
        raise ValueError(
            f"coaxiality_histograms: theta_range must satisfy 0 < low < high; got {theta_range!r}."
        )
    edges = np.geomspace(lo, hi, int(bins) + 1)
    rows, labels = [], []
    for label, r in _runs(runs, dim).items():
        if isinstance(r, xr.Dataset):
            if "coaxiality" not in r:
                raise ValueError(f"coaxiality_histograms: run {label!r} has no 'coaxiality'.")
            th = r["coaxiality"]
            keep = xr.ones_like(th, dtype=bool)
            if inside_only and "inside" in r.coords:
                keep = keep & r["inside"].astype(bool)
            if min_count > 0 and "bead_count" in r:
                keep = keep & (r["bead_count"] >= min_count)
            v = th.where(keep).values.ravel()
        else:
            v = np.asarray(r.values if isinstance(r, xr.DataArray) else r, dtype=float).ravel()
        v = v[np.isfinite(v)]
        h, _ = np.histogram(v, bins=edges)
        tot = h.sum()
        rows.append(h / tot if tot else np.full(h.shape, np.nan))
        labels.append(label)
    centres = np.sqrt(edges[:-1] * edges[1:])
    return xr.DataArray(
        np.array(rows),
        dims=("run", "theta"),
        coords={"run": labels, "theta": ("theta", centres, {"units": "degree"})},
        name="coaxiality_histogram",
        attrs={
            "units": "1",
            "long_name": "fraction of bins per log-spaced coaxiality interval",
            "theta_edges": edges,
            "run_dim": dim,
        },
    )


def plot_coaxiality_histograms(
    runs,
    *,
    ax=None,
    dim: str = "rpm",
    bins: int = 50,
    theta_range: tuple[float, float] = (1e-2, 45.0),
    **kwargs,
):
    """One row per run, θ on log bins, colour = normalised frequency (Figure 6.8).

    Parameters are those of :func:`coaxiality_histograms`; returns the Axes.

    Examples
    --------
    >>> ax = gf.plot.plot_coaxiality_histograms(gf.open_sweep("sweep/"))  # doctest: +SKIP
    """
    H = coaxiality_histograms(runs, dim=dim, bins=bins, theta_range=theta_range, **kwargs)
    ax = axes(ax, **_FIGURE)
    edges = H.attrs["theta_edges"]
    yed = np.arange(H.sizes["run"] + 1) - 0.5
    mesh = ax.pcolormesh(edges, yed, np.ma.masked_invalid(H.values), cmap="viridis", shading="flat")
    ax.figure.colorbar(mesh, ax=ax, label="normalised frequency")
    ax.set_xscale("log")
    ax.set_yticks(np.arange(H.sizes["run"]))
    ax.set_yticklabels([str(v) for v in H["run"].values])
    ax.set_xlabel("coaxiality θ [degree]")
    ax.set_ylabel(dim)
    return ax


def plot_colinearity(
    ds,
    *,
    ax=None,
    gridsize: int = 40,
    deviatoric: bool = False,
    inside_only: bool = True,
    min_count: int = 0,
    log: bool | None = None,
):
    """Hexbin of ζ1/δ1 against ζ2/δ2 with the colinear line ζ1/δ1 = ζ2/δ2 (Figure 6.10).

    Parameters
    ----------
    ds : xarray.Dataset or xarray.DataArray
        A Dataset with ``shear_stress`` and ``strain_rate`` (ratios computed with
        :func:`granflow.fields.colinearity`), or the ratios themselves (dim ``k``).
    gridsize : int
        Hexagons across.
    deviatoric : bool
        Use D_dev.
    inside_only, min_count
        Bin selection when ``ds`` is a Dataset.
    log : bool, optional
        Log axes; default: when every ratio is positive.

    Returns
    -------
    matplotlib.axes.Axes
    """
    from granflow.fields import colinearity

    if isinstance(ds, xr.Dataset):
        for v in ("shear_stress", "strain_rate"):
            if v not in ds:
                raise ValueError(f"plot_colinearity: ds has no {v!r}; got {sorted(ds.data_vars)}.")
        r = colinearity(ds["shear_stress"], ds["strain_rate"], deviatoric=deviatoric)
        keep = xr.ones_like(r.isel(k=0), dtype=bool)
        if inside_only and "inside" in ds.coords:
            keep = keep & ds["inside"].astype(bool)
        if min_count > 0 and "bead_count" in ds:
            keep = keep & (ds["bead_count"] >= min_count)
        r = r.where(keep)
    elif isinstance(ds, xr.DataArray) and "k" in ds.dims:
        r = ds
    else:
        raise TypeError(
            "plot_colinearity: pass a Dataset with shear_stress and strain_rate or the "
            f"colinearity DataArray (dim 'k'); got {type(ds).__name__}."
        )
    a = r.sel(k=1).values.ravel()
    b = r.sel(k=2).values.ravel()
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if log is None:
        log = bool(a.size) and bool(np.all(a > 0) and np.all(b > 0))
    ax = axes(ax, **_FIGURE)
    scale = "log" if log else "linear"
    hb = ax.hexbin(
        a, b, gridsize=gridsize, xscale=scale, yscale=scale, mincnt=1, cmap="viridis", bins="log"
    )
    ax.figure.colorbar(hb, ax=ax, label="bins")
    if a.size:
        lo = min(a.min(), b.min())
        hi = max(a.max(), b.max())
        ax.plot([lo, hi], [lo, hi], color="k", lw=1.0, label="ζ1/δ1 = ζ2/δ2")
        ax.legend(fontsize="small")
    u = r.attrs.get("units", "")
    ax.set_xlabel(f"ζ1/δ1 [{u}]")
    ax.set_ylabel(f"ζ2/δ2 [{u}]")
    return ax
