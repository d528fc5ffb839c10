"""The Pareto picture of the accuracy study: cost against error, one panel per outcome."""

from __future__ import annotations

import numpy as np
import xarray as xr

__all__ = ["plot_pareto"]


def plot_pareto(
    ds: xr.Dataset,
    outcomes=None,
    *,
    diameter_ratio: float | None = None,
    axes=None,
    threshold: float = 2.0,
):
    """Draw CPU seconds per simulated second against |error| / noise for each outcome.

    Each cell (tc, dt_ratio) is one point, labelled ``tc/dt``; the band
    ``|error| / noise ≤ threshold`` (free changes, for two seeds per cell) is shaded.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :func:`granflow.study.accuracy`.
    outcomes : sequence of str, optional
        Default: the repose angles, thickness, surface velocity, μ1 and φ_max.
    diameter_ratio : float, optional
        The D/d to draw (default the first).
    axes : sequence of matplotlib Axes, optional
        One per outcome; default a new figure.
    threshold : float
        As for :func:`granflow.study.error_in_noise`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    from ._error import error_in_noise

    outcomes = list(
        outcomes
        or ["repose_ellipse", "repose_linear", "thickness", "surface_velocity", "mu1", "phi_max"]
    )
    r = float(ds["diameter_ratio"][0]) if diameter_ratio is None else float(diameter_ratio)
    sub = ds.sel(diameter_ratio=[r])
    err = error_in_noise(sub, outcomes, threshold=threshold).sel(diameter_ratio=r)
    cost = sub["cpu_per_second"].mean("seed").sel(diameter_ratio=r)
    if axes is None:
        ncol = min(3, len(outcomes))
        nrow = -(-len(outcomes) // ncol)
        fig, axes = plt.subplots(
            nrow, ncol, figsize=(4.0 * ncol, 3.3 * nrow), layout="constrained", squeeze=False
        )
        axes = axes.ravel()
    else:
        fig = axes[0].figure
    for ax, name in zip(axes, outcomes):
        z = np.abs(err["error_noise"].sel(outcome=name))
        ax.axvspan(0, threshold, color="0.9", label="inside the seed noise")
        for q, marker in zip(sub["dt_ratio"].values, "os^v"):
            zz = z.sel(dt_ratio=q).values
            cc = cost.sel(dt_ratio=q).values
            ax.plot(zz, cc, marker=marker, ls="-", label=f"dt = tc/{q:g}")
            for t, a, b in zip(sub["tc"].values, zz, cc):
                if np.isfinite(a) and np.isfinite(b):
                    ax.annotate(
                        f"{t * 1e4:g}",
                        (a, b),
                        textcoords="offset points",
                        xytext=(3, 3),
                        fontsize="x-small",
                    )
        finite = z.values[np.isfinite(z.values)]
        ax.set_xlim(0, max(1.5 * threshold, 1.1 * finite.max() if finite.size else 0.0))
        ax.set_yscale("log")
        ax.set_xlabel(f"|error| / seed noise ({name})")
        ax.set_ylabel("CPU s per simulated s")
        ax.set_title(f"{name} (D/d = {r:g}); labels: tc / 1e-4 s", fontsize="small")
    axes[0].legend(fontsize="x-small")
    for ax in axes[len(outcomes) :]:
        ax.set_visible(False)
    return fig
