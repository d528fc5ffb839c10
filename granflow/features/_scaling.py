"""Velocity-thickness scaling of the flowing layer (thesis §7.2, Table 7.1, Figure 7.8).

The scaled flux through a slice of the flowing layer follows a power law of its scaled
thickness,

    sqrt(Q*) = a (h / d)^m,     equivalently  <v_t> ∝ h^(2m - 1)   (eqs 7.3-7.4),

``m = 1`` being the linear scaling of GDR MiDi and Govender et al. The fit is ordinary
least squares of ``ln sqrt(Q*)`` on ``ln(h/d)``: ``m`` is the slope and ``ln a`` the
intercept, with standard errors from the residual variance and 95 % intervals from
Student's t with n - 2 degrees of freedom (exact for multiplicative log-normal scatter).
The interval of ``a`` is ``exp`` of that of ``ln a`` (asymmetric); its standard error is the
delta-method ``a se(ln a)``. ``rmse`` is the root-mean-square residual of ``sqrt(Q*)`` in
linear space (the reference's Table 7.1 column), ``rmse_log`` that of the log fit.

Slices whose flux is not positive or not finite (unresolved, or flowing uphill) cannot
enter a log-log fit and are left out; ``n`` counts those used.

:func:`scaling_table` computes the slices of one or several runs for every scenario — slice
orientation (``normal_to``) x velocity component x ``s`` — and fits each, pooling all runs
(Table 7.1) or per run (``per_run=True``: the exponent versus rpm, Figure 7.8).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr
from scipy import stats

from granflow.errors import FeatureError

from ._slices import ALLOWED_S, slices
from ._surfaces import equilibrium_surface, free_surface

__all__ = ["fit_power_law", "fit_scaling", "scaling_table", "format_scaling_table"]

_VELOCITY = {"tangential": "flux", "total": "flux_total"}


def fit_power_law(x, y, *, confidence: float = 0.95, where: str = "fit_power_law") -> xr.Dataset:
    """Fit ``y = a x^m`` by least squares in log-log space, with t intervals.

    Parameters
    ----------
    x, y : array-like
        Positive samples; non-finite or non-positive pairs are left out.
    confidence : float
        Level of the intervals (0-1).

    Returns
    -------
    xarray.Dataset
        ``value``, ``stderr``, ``ci_low``, ``ci_high`` on dim ``param`` (coords ``a``,
        ``m``); scalars ``rmse`` (linear-space residual of y), ``rmse_log``, ``n``;
        attrs ``law="power"``, ``formula``, ``confidence``, ``dof``.

    Raises
    ------
    FeatureError
        Fewer than 3 usable points, or no spread in x.
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise FeatureError(f"{where}: x and y differ in length ({x.size} and {y.size})")
    if not 0 < confidence < 1:
        raise FeatureError(f"{where}: confidence must lie in (0, 1), received {confidence}")
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    n = int(ok.sum())
    if n < 3:
        raise FeatureError(
            f"{where}: need at least 3 points with positive, finite values for a power-law "
            f"fit with an interval, received {n} (of {x.size}); unresolved or uphill slices "
            "are left out"
        )
    lx, ly = np.log(x[ok]), np.log(y[ok])
    sxx = float(np.sum((lx - lx.mean()) ** 2))
    if sxx <= 1e-24 * max(1.0, float(np.sum(lx**2))):
        raise FeatureError(
            f"{where}: no spread in the thickness (all {n} points have the same "
            "h/d): the exponent is undefined"
        )
    m = float(np.sum((lx - lx.mean()) * (ly - ly.mean())) / sxx)
    la = float(ly.mean() - m * lx.mean())
    res = ly - (la + m * lx)
    dof = n - 2
    s2 = float(res @ res) / dof if dof > 0 else np.nan
    se_m = np.sqrt(s2 / sxx)
    se_la = np.sqrt(s2 * (1.0 / n + lx.mean() ** 2 / sxx))
    tq = float(stats.t.ppf(0.5 + confidence / 2, dof)) if dof > 0 else np.nan
    a = float(np.exp(la))
    value = np.array([a, m])
    stderr = np.array([a * se_la, se_m])
    lo = np.array([np.exp(la - tq * se_la), m - tq * se_m])
    hi = np.array([np.exp(la + tq * se_la), m + tq * se_m])
    fitted = a * x[ok] ** m
    rmse = float(np.sqrt(np.mean((y[ok] - fitted) ** 2)))
    pct = f"{confidence:.0%}"
    out = xr.Dataset(
        {
            "value": ("param", value, {"units": "1", "long_name": "fitted parameter value"}),
            "stderr": ("param", stderr, {"units": "1", "long_name": "standard error"}),
            "ci_low": (
                "param",
                lo,
                {"units": "1", "long_name": f"lower bound of the {pct} interval"},
            ),
            "ci_high": (
                "param",
                hi,
                {"units": "1", "long_name": f"upper bound of the {pct} interval"},
            ),
            "rmse": ((), rmse, {"units": "1", "long_name": "root-mean-square residual of y"}),
            "rmse_log": (
                (),
                float(np.sqrt(np.mean(res**2))),
                {"units": "1", "long_name": "root-mean-square residual of ln y"},
            ),
            "n": ((), n, {"units": "1", "long_name": "points fitted"}),
        },
        coords={"param": ["a", "m"]},
        attrs={
            "law": "power",
            "formula": "y = a x^m (least squares of ln y on ln x)",
            "confidence": confidence,
            "dof": dof,
        },
    )
    return out


def _pooled(sl) -> xr.Dataset:
    if isinstance(sl, xr.Dataset):
        return sl
    if isinstance(sl, Sequence) and len(sl) and all(isinstance(s, xr.Dataset) for s in sl):
        return xr.concat(
            [s.reset_coords(drop=True) for s in sl], dim="slice", combine_attrs="drop_conflicts"
        )
    raise FeatureError(
        f"fit_scaling: expected a slices Dataset (granflow.features.slices) or a "
        f"list of them, received {type(sl).__name__}"
    )


def fit_scaling(sl, *, velocity: str = "tangential", confidence: float = 0.95) -> xr.Dataset:
    """Fit ``sqrt(Q*) = a (h/d)^m`` to slices through the flowing layer.

    Parameters
    ----------
    sl : xarray.Dataset or list of Dataset
        Slices from :func:`granflow.features.slices` (any extra dims, e.g. ``rpm``, are
        pooled), or a list of them (pooled).
    velocity : {"tangential", "total"}
        Fit ``Q*`` (the tangential velocity) or ``Q*_tot`` (the speed).
    confidence : float
        Level of the intervals.

    Returns
    -------
    xarray.Dataset
        As :func:`fit_power_law`, with attrs ``velocity``, ``s``, ``normal_to`` where the
        slices agree on them, and ``formula = "sqrt(Q*) = a (h/d)^m"``.

    Notes
    -----
    Each slice is one sample: :func:`slices` collapses the time dim first, so no window
    of one slice counts twice (the pseudo-replication that :func:`fit_friction` avoids by
    averaging each bin over its windows cannot arise here); ``n`` counts slices.

    Examples
    --------
    >>> fit = fit_scaling(slices(ds, s=10))                       # doctest: +SKIP
    >>> float(fit.value.sel(param="m"))                           # doctest: +SKIP
    """
    if velocity not in _VELOCITY:
        raise FeatureError(
            f"fit_scaling: velocity must be 'tangential' or 'total', received {velocity!r}"
        )
    ds = _pooled(sl)
    for v in ("thickness", _VELOCITY[velocity]):
        if v not in ds:
            raise FeatureError(
                f"fit_scaling: the slices lack {v!r}; pass the output of granflow.features.slices"
            )
    d = ds.attrs.get("bead_diameter")
    if d is None:
        raise FeatureError(
            "fit_scaling: the slices have no 'bead_diameter' attribute to scale "
            "h by; pass the output of granflow.features.slices"
        )
    if "resolved" in ds and int(ds["resolved"].sum()) < 3:
        hmin = ds.attrs.get("min_thickness", np.nan)
        raise FeatureError(
            f"fit_scaling: only {int(ds['resolved'].sum())} of {ds['resolved'].size} slices "
            f"are resolved (thicker than min_thickness = {hmin:.3g} m, two bin sides by "
            "default, with velocity data); need at least 3: use smaller bins or pass "
            "min_thickness to slices"
        )
    hd = np.asarray(ds["thickness"].values, dtype=float) / float(d)
    q = np.asarray(ds[_VELOCITY[velocity]].values, dtype=float)
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(np.where(q > 0, q, np.nan))
    out = fit_power_law(hd, sq, confidence=confidence, where="fit_scaling")
    out.attrs.update(
        formula=f"sqrt(Q{'*' if velocity == 'tangential' else '*_tot'}) = a (h/d)^m",
        velocity=velocity,
    )
    for key in ("s", "normal_to", "drum_rpm"):
        if key in ds.attrs:
            out.attrs[key] = ds.attrs[key]
    return out


def _runs(runs) -> list[tuple[float, xr.Dataset]]:
    if isinstance(runs, xr.Dataset):
        if "rpm" in runs.dims:
            return [
                (float(r), runs.sel(rpm=r).assign_attrs(drum_rpm=float(r)))
                for r in runs["rpm"].values
            ]
        return [(float(runs.attrs.get("drum_rpm", np.nan)), runs)]
    if isinstance(runs, Sequence) and len(runs) and all(isinstance(r, xr.Dataset) for r in runs):
        return [(float(r.attrs.get("drum_rpm", np.nan)), r) for r in runs]
    raise FeatureError(
        f"scaling_table: expected a Dataset (optionally with an 'rpm' dim) or "
        f"a list of Datasets, received {type(runs).__name__}"
    )


def scaling_table(
    runs,
    *,
    s: Sequence[int] = ALLOWED_S,
    normal_to: Sequence[str] = ("free", "equilibrium"),
    velocity: Sequence[str] = ("total", "tangential"),
    n: int = 20,
    per_run: bool = False,
    confidence: float = 0.95,
    surface_kwargs: dict | None = None,
) -> xr.Dataset:
    """The reference's Table 7.1: power-law fits for every slice scenario.

    Parameters
    ----------
    runs : xarray.Dataset or list of Dataset
        One run, several runs stacked on an ``rpm`` dim, or a list of runs (rpm from their
        ``drum_rpm`` attribute).
    s, normal_to, velocity
        The scenarios (defaults: all of the reference's).
    n : int
        Slices per run and scenario.
    per_run : bool
        False: pool the slices of all runs in each fit (Table 7.1). True: one fit per run
        (the exponent versus rpm, the reference's Figure 7.8) on a new dim ``rpm``; a run
        whose fit fails gets NaN.
    surface_kwargs : dict, optional
        Passed to :func:`free_surface` (e.g. ``method``) for every run.

    Returns
    -------
    xarray.Dataset
        ``value``, ``stderr``, ``ci_low``, ``ci_high`` on (normal_to, velocity, s,
        [rpm,] param); ``rmse``, ``n`` on the same dims without ``param``.
    """
    items = _runs(runs)
    fkw = dict(surface_kwargs or {})
    surfaces = []
    for rpm, ds in items:
        fs = free_surface(ds, **fkw)
        es = equilibrium_surface(ds, free=fs)
        surfaces.append((rpm, ds, fs, es))
    s = [int(v) for v in s]
    normal_to, velocity = list(normal_to), list(velocity)
    rpms = [r for r, *_ in surfaces]
    shape = (len(normal_to), len(velocity), len(s)) + ((len(rpms),) if per_run else ())
    arr = {k: np.full(shape + (2,), np.nan) for k in ("value", "stderr", "ci_low", "ci_high")}
    rmse = np.full(shape, np.nan)
    cnt = np.zeros(shape, dtype=int)
    for a, nt in enumerate(normal_to):
        for c, sv in enumerate(s):
            sls = [
                slices(ds, s=sv, n=n, normal_to=nt, free=fs, equilibrium=es)
                for _, ds, fs, es in surfaces
            ]
            for b, vel in enumerate(velocity):
                groups = [(idx, [sl]) for idx, sl in enumerate(sls)] if per_run else [(None, sls)]
                for idx, group in groups:
                    key = (a, b, c) + ((idx,) if per_run else ())
                    try:
                        f = fit_scaling(group, velocity=vel, confidence=confidence)
                    except FeatureError:
                        if not per_run:
                            raise
                        continue
                    for k in arr:
                        arr[k][key] = f[k].values
                    rmse[key] = float(f["rmse"])
                    cnt[key] = int(f["n"])
    dims = ("normal_to", "velocity", "s") + (("rpm",) if per_run else ())
    coords = {"normal_to": normal_to, "velocity": velocity, "s": s, "param": ["a", "m"]}
    if per_run:
        coords["rpm"] = ("rpm", rpms, {"units": "rpm", "long_name": "drum speed"})
    pct = f"{confidence:.0%}"
    out = xr.Dataset(
        {
            "value": (dims + ("param",), arr["value"], {"units": "1", "long_name": "fitted value"}),
            "stderr": (
                dims + ("param",),
                arr["stderr"],
                {"units": "1", "long_name": "standard error"},
            ),
            "ci_low": (
                dims + ("param",),
                arr["ci_low"],
                {"units": "1", "long_name": f"lower {pct} bound"},
            ),
            "ci_high": (
                dims + ("param",),
                arr["ci_high"],
                {"units": "1", "long_name": f"upper {pct} bound"},
            ),
            "rmse": (
                dims,
                rmse,
                {"units": "1", "long_name": "root-mean-square residual of sqrt(Q*)"},
            ),
            "n": (dims, cnt, {"units": "1", "long_name": "slices fitted"}),
        },
        coords=coords,
        attrs={
            "formula": "sqrt(Q*) = a (h/d)^m",
            "confidence": confidence,
            "slices": n,
            "per_run": bool(per_run),
        },
    )
    return out


def format_scaling_table(table: xr.Dataset) -> str:
    """The scaling table as text, one row per scenario, like the reference's Table 7.1.

    Columns: slices relative to surface, velocity component, s, m with the half-width of
    its interval, a, rmse, n (and rpm for a per-run table).

    Examples
    --------
    >>> print(format_scaling_table(scaling_table(runs)))         # doctest: +SKIP
    """
    per_run = "rpm" in table.dims
    head = f"{'surface':12s} {'velocity':10s} {'s':>3s} " + (f"{'rpm':>6s} " if per_run else "")
    head += f"{'m':>14s} {'a':>9s} {'rmse':>8s} {'n':>4s}"
    lines = [head, "-" * len(head)]
    pct = f"{table.attrs.get('confidence', 0.95):.0%}"
    for nt in table["normal_to"].values:
        for vel in table["velocity"].values:
            for sv in table["s"].values:
                rows = table.sel(normal_to=nt, velocity=vel, s=sv)
                for r in rows["rpm"].values if per_run else [None]:
                    row = rows.sel(rpm=r) if per_run else rows
                    m = float(row["value"].sel(param="m"))
                    hw = 0.5 * float(row["ci_high"].sel(param="m") - row["ci_low"].sel(param="m"))
                    a = float(row["value"].sel(param="a"))
                    text = f"{nt:12s} {vel:10s} {int(sv):3d} " + (f"{r:6g} " if per_run else "")
                    text += (
                        f"{m:7.2f} ± {hw:4.2f} {a:9.3g} {float(row['rmse']):8.3f} "
                        f"{int(row['n']):4d}"
                    )
                    lines.append(text)
    lines.append(f"m with the half-width of its {pct} interval; sqrt(Q*) = a (h/d)^m")
    return "\n".join(lines)
