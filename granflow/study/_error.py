"""Error against the reference cell in units of the seed noise.

For an outcome x measured on seeds k = 1..n of each cell c (tc, dt_ratio, D/d):

* the cell mean x̄_c and the seed variance s_c² = Σ_k (x_ck - x̄_c)² / (n_c - 1);
* the **noise** σ: the pooled seed-to-seed standard deviation,
  σ² = Σ_c (n_c - 1) s_c² / Σ_c (n_c - 1), over the cells of one D/d. With two seeds a
  cell's own spread is one degree of freedom; pooled over the eight cells of the matrix
  it has eight, and the spread does not visibly depend on tc in our runs;
* the **error** e_c = x̄_c - x̄_ref against the reference cell (the stiffest tc and the
  largest dt_ratio of the same D/d), in the outcome's units, and ``error_noise`` = e_c / σ;
* the standard error of that difference, σ √(1/n_c + 1/n_ref), and ``free``: whether
  |e_c| ≤ 2 σ √(1/n_c + 1/n_ref), i.e. the change cannot be told from seed noise at
  about 95 %. With two seeds in both cells the bound is |e_c| ≤ 2 σ.

NaN seeds are left out (a cell with fewer than 2 measured seeds adds nothing to σ).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ._outcomes import OUTCOMES

__all__ = ["error_in_noise", "speedup"]


def error_in_noise(ds: xr.Dataset, outcomes=None, *, threshold: float = 2.0) -> xr.Dataset:
    """Each cell's error against the reference, in outcome units and in seed-noise units.

    Parameters
    ----------
    ds : xarray.Dataset
        The results of :func:`granflow.study.accuracy` (dims ``tc``, ``dt_ratio``,
        ``seed``, ``diameter_ratio``).
    outcomes : sequence of str, optional
        Default: every outcome of :data:`OUTCOMES` in ``ds`` except the cost.
    threshold : float
        Standard errors of the difference within which a change is "free" (default 2).

    Returns
    -------
    xarray.Dataset
        On dims ``outcome``, ``tc``, ``dt_ratio``, ``diameter_ratio``: ``mean``,
        ``error`` (outcome units, see ``units``), ``error_noise`` (1), ``free`` (bool);
        on ``outcome``, ``diameter_ratio``: ``noise`` (σ) and ``units``.

    Examples
    --------
    >>> err = error_in_noise(ds)                                    # doctest: +SKIP
    >>> err["error_noise"].sel(outcome="repose_ellipse")            # doctest: +SKIP
    """
    if outcomes is None:
        outcomes = [o for o in OUTCOMES if o in ds and o != "cpu_per_second"]
    means, errors, znoise, free, noises = [], [], [], [], []
    for name in outcomes:
        x = ds[name]
        n = x.notnull().sum("seed")
        mean = x.mean("seed", skipna=True)
        dev2 = ((x - mean) ** 2).sum("seed", skipna=True)
        dof = (n - 1).clip(min=0)
        sigma = np.sqrt(dev2.sum(("tc", "dt_ratio")) / dof.sum(("tc", "dt_ratio")))
        sigma = sigma.where(dof.sum(("tc", "dt_ratio")) > 0)
        ref = dict(tc=ds["tc"].min(), dt_ratio=ds["dt_ratio"].max())
        err = mean - mean.sel(ref)
        se = sigma * np.sqrt(1.0 / n.where(n > 0) + 1.0 / n.sel(ref).where(n.sel(ref) > 0))
        means.append(mean)
        errors.append(err)
        znoise.append(err / sigma)
        free.append(np.abs(err) <= threshold * se)
        noises.append(sigma)
    dim = xr.DataArray(list(outcomes), dims="outcome", name="outcome")
    out = xr.Dataset(
        {
            "mean": xr.concat(means, dim),
            "error": xr.concat(errors, dim),
            "error_noise": xr.concat(znoise, dim),
            "free": xr.concat(free, dim),
            "noise": xr.concat(noises, dim),
            "units": ("outcome", [OUTCOMES.get(o, ("1", ""))[0] for o in outcomes]),
        }
    )
    out["error"].attrs = {
        "long_name": "cell mean minus reference mean",
        "units": "see the units variable",
    }
    out["error_noise"].attrs = {"long_name": "error / seed noise", "units": "1"}
    out["free"].attrs = {
        "long_name": f"|error| within {threshold:g} standard errors of the difference (seed noise)",
        "units": "1",
    }
    out["noise"].attrs = {
        "long_name": "pooled seed-to-seed standard deviation",
        "units": "see the units variable",
    }
    out.attrs["threshold"] = threshold
    return out


def speedup(ds: xr.Dataset) -> xr.DataArray:
    """Speed-up of each cell over the reference: the reference's CPU s per simulated s
    over the cell's, averaged over seeds (1)."""
    cost = ds["cpu_per_second"].mean("seed")
    out = cost.sel(tc=ds["tc"].min(), dt_ratio=ds["dt_ratio"].max()) / cost
    out.attrs = {"units": "1", "long_name": "speed-up over the reference cell"}
    return out
