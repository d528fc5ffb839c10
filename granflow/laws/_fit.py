r"""Least-squares fits of the μ(I) and φ(I) laws to binned fields.

:func:`fit_friction` and :func:`fit_packing` select bins from a Dataset of the contract
(``granflow.open`` / ``granflow.fields.pool``), flatten every dimension into samples, and fit
one law by non-linear least squares (unweighted, one point per bin, as the reference's §6.5).

Method
------
1. **Start** without user input: for fixed values of the law's log-parameter (``I0``, ``c``
   or ``f``) the model is linear in the others, so a grid of 97 log-spaced values of it,
   each with an exact linear solve, finds the global basin (variable projection).
   Linear laws are solved exactly.
2. **Polish** with :func:`scipy.optimize.least_squares` (trust-region reflective, analytic
   Jacobian) in the internal parameters, log-parameters as logarithms within bounds.
3. **Errors** from the Jacobian at the optimum, :math:`C = s^2 (J^TJ)^{-1}`,
   :math:`s^2 = \mathrm{SSE}/(n-p)`; 95 % intervals :math:`\hat\theta \pm t_{0.975,n-p}\,
   \mathrm{se}`. For log-parameters the interval is built on the log scale and mapped back
   (positive and asymmetric) and ``stderr`` is the delta-method value.
4. **Failure** raises :class:`FitError` saying why: too few bins for the parameters, no
   spread in I, a parameter driven to its bound (the data do not constrain it), a
   rank-deficient Jacobian, or no convergence.

``RMSE = sqrt(SSE / n)``, the reference's measure.
"""

from __future__ import annotations

from typing import Literal, Sequence

import numpy as np
import xarray as xr
from scipy import optimize, stats

from granflow.errors import FitError

from ._laws import Law, Kind, get_law, law_names

__all__ = [
    "FitError",
    "fit_law",
    "fit_friction",
    "fit_packing",
    "select_samples",
    "comparison_table",
    "format_comparison",
]

Norm = Literal["jop", "frobenius"]
_GRID = 97


# ------------------------------------------------------------------ starts
def _lstsq(A, y):
    """Least squares of a tall, narrow A: normal equations (fast), lstsq if singular."""
    G = A.T @ A
    try:
        coef = np.linalg.solve(G, A.T @ y)
        if not np.all(np.isfinite(coef)) or np.linalg.cond(G) > 1e12:
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = A @ coef - y
    return coef, float(r @ r)


_START_SAMPLES = 20_000


def _grid(law: Law, name: str) -> np.ndarray:
    lo, hi = law.bounds[name]
    g = np.geomspace(lo, hi, _GRID + 2)
    return g[1:-1]  # strictly inside the bounds


def _start(law: Law, I: np.ndarray, y: np.ndarray) -> np.ndarray:
    key = (law.kind, law.name)
    if not law.log_params:
        coef, _ = _lstsq(law.jac(I, *np.ones(law.n_params)), y)
        return coef
    if I.size > _START_SAMPLES:
        # the grid only has to find the basin: a strided subsample (sorted by I, so it
        # keeps the whole range) does that at a fraction of the cost; the polish uses all
        o = np.argsort(I, kind="stable")[:: -(-I.size // _START_SAMPLES)]
        I, y = I[o], y[o]
    best, best_sse = None, np.inf
    if key == ("friction", "jop"):
        for I0 in _grid(law, "I0"):
            w = I / (I0 + I)
            (mu1, mu2), sse = _lstsq(np.stack([1.0 - w, w], axis=-1), y)
            if sse < best_sse:
                best, best_sse = np.array([mu1, mu2, I0]), sse
    elif key == ("packing", "power"):
        for c in _grid(law, "c"):
            (pm, b), sse = _lstsq(np.stack([np.ones_like(I), -(I**c)], axis=-1), y)
            if sse < best_sse:
                best, best_sse = np.array([pm, b, c]), sse
    elif key == ("packing", "exponential"):
        ly = np.log(y)
        for f in _grid(law, "f"):
            x = I**f
            # ln y = ln phi_max - d x, rows weighted by y: the same residuals to first order
            A = np.stack([np.ones_like(I), -x], axis=-1) * y[:, None]
            (lp, d), _ = _lstsq(A, ly * y)
            r = np.exp(lp) * np.exp(-d * x) - y
            sse = float(r @ r)
            if np.isfinite(sse) and sse < best_sse:
                best, best_sse = np.array([np.exp(lp), d, f]), sse
    else:  # pragma: no cover - every law with log-parameters has a start above
        raise NotImplementedError(key)
    if best is None:
        raise FitError(f"{law.kind} law {law.name!r}: no finite start value on the grid.",
                       reason="no_start")
    return best


# ------------------------------------------------------------------ core fit
def _internal(law: Law):
    idx = np.array([p in law.log_params for p in law.params])
    lo = np.full(law.n_params, -np.inf)
    hi = np.full(law.n_params, np.inf)
    for k, p in enumerate(law.params):
        if p in law.bounds:
            lo[k], hi[k] = np.log(law.bounds[p][0]), np.log(law.bounds[p][1])
    return idx, lo, hi


def fit_law(
    law: str | Law,
    I,
    y,
    *,
    kind: Kind = "friction",
    confidence: float = 0.95,
    selection: dict | None = None,
) -> xr.Dataset:
    """Fit one law to samples (I, y) by least squares.

    Parameters
    ----------
    law : str or Law
        Law name (see :func:`~granflow.laws.law_names`) or object.
    I, y : array_like
        Inertial numbers [1] and μ or φ [1], any shape (flattened); non-finite pairs are
        an error here (select first, e.g. with :func:`select_samples`).
    kind : {"friction", "packing"}
    confidence : float
        Level of the t intervals (default 0.95).
    selection : dict, optional
        Recorded in the attrs (what :func:`fit_friction` selected).

    Returns
    -------
    xarray.Dataset
        ``value``, ``stderr``, ``ci_low``, ``ci_high`` on dim ``param`` (the law's parameter
        names); ``covariance`` (param, param2); scalars ``rmse``, ``n``, ``I_min``,
        ``I_max``; the samples ``I``, ``observed``, ``fitted`` on dim ``sample``; attrs
        ``law``, ``kind``, ``formula``, ``title``, ``confidence``, ``dof``, ``sse`` and
        the selection.

    Raises
    ------
    FitError
        Too few samples, no spread in I, an unconstrained parameter, a rank-deficient
        problem, or no convergence.

    Examples
    --------
    >>> import numpy as np
    >>> I = np.geomspace(1e-4, 1, 40)
    >>> fit = fit_law("linear", I, 0.3 + 1.2 * I)
    >>> fit["value"].round(6).values.tolist()
    [0.3, 1.2]
    """
    law = get_law(law, kind)
    kind = law.kind
    where = f"fit of the {kind} law {law.name!r} ({law.formula})"
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"{where}: confidence must be in (0, 1); got {confidence}.")
    I = np.asarray(I, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if I.shape != y.shape:
        raise ValueError(f"{where}: I has {I.size} values and y has {y.size}; they must match.")
    if not (np.all(np.isfinite(I)) and np.all(np.isfinite(y))):
        raise ValueError(
            f"{where}: I and y must be finite; got {int(np.sum(~np.isfinite(I)))} non-finite I and "
            f"{int(np.sum(~np.isfinite(y)))} non-finite y. Fix: select finite bins first "
            "(fit_friction / fit_packing / select_samples do)."
        )
    if np.any(I < 0) or (law.needs_positive_I and np.any(I <= 0)):
        need = "I > 0" if law.needs_positive_I else "I >= 0"
        raise ValueError(f"{where}: the law needs {need}; got min(I) = {I.min():.3g}.")
    if kind == "packing" and law.name == "exponential" and np.any(y <= 0):
        raise FitError(f"{where}: the exponential law needs phi > 0; got min(phi) = {y.min():.3g}.",
                       reason="invalid_data")
    n, p = I.size, law.n_params
    sel_txt = _selection_text(selection)
    if n <= p:
        raise FitError(
            f"{where}: too few bins: {n} selected{sel_txt}, need at least {p + 1} for "
            f"{p} parameters and an error estimate. Fix: relax the selection (I_range, "
            "max_coaxiality, min_count) or pool fewer snapshots per window.",
            reason="too_few_bins",
        )
    distinct = np.unique(I).size
    span = float(I.max() - I.min())
    if distinct < p or span <= 1e-12 * max(float(np.abs(I).max()), 1e-300):
        raise FitError(
            f"{where}: no spread in I: {distinct} distinct value(s) of I in [{I.min():.3g}, "
            f"{I.max():.3g}] among {n} bins, but the law has {p} parameters. Fix: widen "
            "I_range or combine runs at several drum speeds.",
            reason="no_spread",
        )
    x0 = _start(law, I, y)
    idx, lo, hi = _internal(law)

    def nat(q):
        return np.where(idx, np.exp(np.where(idx, q, 0.0)), q)

    def resid(q):
        return law.func(I, *nat(q)) - y

    def jac(q):
        v = nat(q)
        return law.jac(I, *v) * np.where(idx, v, 1.0)

    q0 = np.where(idx, np.log(np.where(idx, x0, 1.0)), x0)
    with np.errstate(all="ignore"):
        res = optimize.least_squares(
            resid, q0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
            ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=400 * p,
        )
    if res.status <= 0 or not np.all(np.isfinite(res.x)):
        raise FitError(
            f"{where}: did not converge ({res.message}; {res.nfev} evaluations). Fix: "
            "restrict I_range to where the law applies, or try another law.",
            reason="not_converged",
        )
    q = res.x
    for k in np.flatnonzero(idx):
        width = hi[k] - lo[k]
        if min(q[k] - lo[k], hi[k] - q[k]) < 1e-6 * width:
            b = law.bounds[law.params[k]]
            raise FitError(
                f"{where}: parameter {law.params[k]} ran to its bound ({np.exp(q[k]):.3g}, bounds "
                f"{b[0]:g}..{b[1]:g}): the data in I = [{I.min():.3g}, {I.max():.3g}] do not "
                "constrain it. Fix: widen I_range or use a law with fewer parameters.",
                reason="at_bound",
            )
    values = nat(q)
    J = jac(q)
    r = resid(q)
    sse = float(r @ r)
    dof = n - p
    s2 = sse / dof
    _, S, Vt = np.linalg.svd(J, full_matrices=False)
    if not np.all(np.isfinite(S)) or S[-1] <= S[0] * 1e-12 * np.sqrt(n):
        raise FitError(
            f"{where}: parameters not identifiable from these bins (singular values of the "
            f"Jacobian {S[0]:.3g} ... {S[-1]:.3g}). Fix: widen I_range or fit a simpler law.",
            reason="not_identifiable",
        )
    cov_int = (Vt.T / S**2) @ Vt * s2
    g = np.where(idx, values, 1.0)
    se_int = np.sqrt(np.diag(cov_int))
    stderr = g * se_int
    cov = cov_int * np.outer(g, g)
    t = float(stats.t.ppf(0.5 + confidence / 2.0, dof))
    with np.errstate(over="ignore"):  # an unconstrained log-parameter: interval to inf
        ci_low = np.where(idx, np.exp(q - t * se_int), values - t * stderr)
        ci_high = np.where(idx, np.exp(q + t * se_int), values + t * stderr)
    fitted = law.func(I, *values)
    pnames = list(law.params)
    qty = "effective friction" if kind == "friction" else "packing fraction"
    out = xr.Dataset(
        {
            "value": ("param", values, {"units": "1", "long_name": "fitted parameter value"}),
            "stderr": ("param", stderr, {"units": "1", "long_name": "standard error of the parameter"}),
            "ci_low": ("param", ci_low, {"units": "1", "long_name": f"lower bound of the {confidence:.0%} confidence interval"}),
            "ci_high": ("param", ci_high, {"units": "1", "long_name": f"upper bound of the {confidence:.0%} confidence interval"}),
            "covariance": (("param", "param2"), cov, {"units": "1", "long_name": "parameter covariance"}),
            "rmse": ((), np.sqrt(sse / n), {"units": "1", "long_name": "root-mean-square error sqrt(SSE / n)"}),
            "n": ((), n, {"units": "1", "long_name": "number of bins fitted"}),
            "I_min": ((), float(I.min()), {"units": "1", "long_name": "smallest inertial number fitted"}),
            "I_max": ((), float(I.max()), {"units": "1", "long_name": "largest inertial number fitted"}),
            "I": ("sample", I, {"units": "1", "long_name": "inertial number of each fitted bin"}),
            "observed": ("sample", y, {"units": "1", "long_name": f"{qty} of each fitted bin"}),
            "fitted": ("sample", fitted, {"units": "1", "long_name": f"{qty} from the fitted law"}),
        },
        coords={"param": pnames, "param2": pnames},
        attrs={
            "law": law.name,
            "kind": kind,
            "formula": law.formula,
            "title": law.title,
            "confidence": confidence,
            "dof": dof,
            "sse": sse,
            "interval": "t distribution with n - p dof"
            + (f"; on the log scale for {', '.join(law.log_params)}" if law.log_params else ""),
            "method": "variable-projection grid start + scipy.optimize.least_squares (trf)",
            "nfev": int(res.nfev),
        },
    )
    if selection:
        out.attrs.update({k: _attr(v) for k, v in selection.items()})
    return out


def _attr(v):
    if v is None:
        return "none"
    if isinstance(v, (tuple, list)):
        return [float(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return v


def _selection_text(selection) -> str:
    if not selection:
        return ""
    keys = [k for k in selection if k.startswith("n_")]
    parts = [f"{k[2:]}: {selection[k]}" for k in keys]
    return " (bins passing each cut in turn: " + ", ".join(parts) + ")" if parts else ""


# ------------------------------------------------------------------ selection
def _norm_factor(norm: str, func: str) -> float:
    if norm == "jop":
        return 1.0
    if norm == "frobenius":
        return float(np.sqrt(2.0))
    raise ValueError(
        f"{func}: norm must be 'jop' (mu = |tau|_J / p, Jop et al. 2006, the default) or "
        f"'frobenius' (mu = |tau| / p, the reference's eq 6.12, sqrt(2) larger); got {norm!r}."
    )


def _friction_of(ds: xr.Dataset, norm: str, func: str) -> xr.DataArray:
    k = _norm_factor(norm, func)
    if "friction" in ds:
        return ds["friction"] * k
    if "shear_stress" in ds and "pressure" in ds:
        tau = ds["shear_stress"]
        jn = np.sqrt((tau**2).sum(("i", "j")) / 2.0)
        p = ds["pressure"]
        return xr.where(p > 0, jn / p.where(p > 0), np.nan) * k
    raise ValueError(
        f"{func}: ds has neither 'friction' nor 'shear_stress' and 'pressure'; got variables "
        f"{sorted(ds.data_vars)}. Fix: pass the Dataset of granflow.open (or "
        "granflow.fields.pool), which derives them."
    )


def select_samples(
    ds: xr.Dataset,
    *,
    norm: Norm = "jop",
    I_range: tuple[float, float] | None = None,
    max_coaxiality: float | None = None,
    inside_only: bool = True,
    min_count: int = 10,
    _func: str = "select_samples",
) -> xr.Dataset:
    """Bins of a field Dataset as flat samples, after the fit selection.

    Parameters
    ----------
    ds : xarray.Dataset
        The contract Dataset: ``inertial_number`` and at least one of ``friction`` (or
        ``shear_stress`` + ``pressure``) and ``packing_fraction``; optional ``coaxiality``,
        ``count``, coord ``inside``. Any dims (time, x, z, rpm, ...) are flattened.
    norm : {"jop", "frobenius"}
        μ = |τ|_J / p (default) or |τ| / p = √2 |τ|_J / p.
    I_range : (float, float), optional
        Keep lo ≤ I ≤ hi.
    max_coaxiality : float, optional
        Keep θ < max_coaxiality [degree] (bins with undefined θ are dropped), e.g. 10.
    inside_only : bool
        Keep bins entirely inside the drum (coord ``inside``).
    min_count : int
        Keep bins with ``count >= min_count`` (particle centres, summed over pooled
        snapshots).

    Returns
    -------
    xarray.Dataset
        Variables ``inertial_number``, ``friction``, ``packing_fraction``, ``coaxiality``
        (those present) on dim ``sample``; attrs record each cut and how many bins passed.
    """
    func = _func
    if not isinstance(ds, xr.Dataset):
        raise TypeError(
            f"{func}: ds must be an xarray.Dataset of binned fields (granflow.open); got "
            f"{type(ds).__name__}. Fix: for plain arrays use granflow.laws.fit_law(law, I, y)."
        )
    if "inertial_number" not in ds:
        raise ValueError(
            f"{func}: ds has no 'inertial_number'; got variables {sorted(ds.data_vars)}. Fix: "
            "pass the Dataset of granflow.open or granflow.fields.pool."
        )
    # load only what the selection reads (one compute for a dask-backed Dataset)
    use = ["inertial_number", "packing_fraction", "coaxiality", "count", "inside"]
    if "friction" not in ds:
        use += ["shear_stress", "pressure"]
    else:
        use.append("friction")
    ds = ds[[v for v in use if v in ds.data_vars]].assign_coords(
        {c: ds.coords[c] for c in ("inside",) if c in ds.coords}
    ).compute()
    I = ds["inertial_number"]
    cols = {"inertial_number": I}
    if "friction" in ds or ("shear_stress" in ds and "pressure" in ds):
        cols["friction"] = _friction_of(ds, norm, func)
    else:
        _norm_factor(norm, func)
    if "packing_fraction" in ds:
        cols["packing_fraction"] = ds["packing_fraction"]
    if "coaxiality" in ds:
        cols["coaxiality"] = ds["coaxiality"]
    sel = {"norm": norm, "I_range": I_range, "max_coaxiality": max_coaxiality,
           "inside_only": bool(inside_only), "min_count": int(min_count)}
    mask = xr.ones_like(I, dtype=bool)
    counts = {"n_bins": int(mask.size)}
    if inside_only:
        if "inside" not in ds.coords and "inside" not in ds:
            raise ValueError(
                f"{func}: inside_only=True but ds has no 'inside' coordinate (bool on x, z: bin "
                "entirely inside the drum). Fix: pass inside_only=False."
            )
        mask = mask & ds["inside"].astype(bool)
        counts["n_inside"] = int(mask.sum())
    if min_count > 0:
        if "count" not in ds:
            raise ValueError(
                f"{func}: min_count={min_count} but ds has no 'count' variable. Fix: pass min_count=0."
            )
        mask = mask & (ds["count"] >= min_count)
        counts[f"n_count_ge_{min_count}"] = int(mask.sum())
    if max_coaxiality is not None:
        if "coaxiality" not in ds:
            raise ValueError(
                f"{func}: max_coaxiality={max_coaxiality} but ds has no 'coaxiality'. Fix: derive "
                "it with granflow.fields.coaxiality(ds.shear_stress, ds.strain_rate) or pass "
                "max_coaxiality=None."
            )
        mask = mask & (ds["coaxiality"] < float(max_coaxiality))
        counts["n_coaxial"] = int(mask.sum())
    mask = mask & np.isfinite(I) & (I >= 0)
    counts["n_finite_I"] = int(mask.sum())
    if I_range is not None:
        try:
            lo, hi = (float(v) for v in I_range)
        except (TypeError, ValueError):
            raise ValueError(f"{func}: I_range must be (low, high); got {I_range!r}.") from None
        if not lo < hi:
            raise ValueError(f"{func}: I_range must have low < high; got {I_range!r}.")
        mask = mask & (I >= lo) & (I <= hi)
        counts["n_in_I_range"] = int(mask.sum())
    mask, *arrays = xr.broadcast(mask, *cols.values())
    dims = mask.dims
    m = np.asarray(mask.values, dtype=bool).ravel()
    data = {}
    for name, a in zip(cols, arrays):
        v = np.asarray(a.transpose(*dims).values, dtype=np.float64).ravel()[m]
        attrs = dict(ds[name].attrs) if name in ds else {
            "units": "1", "long_name": f"effective friction ({'|tau|_J' if norm == 'jop' else '|tau|'} / p)"}
        data[name] = ("sample", v, attrs)
    # where each sample came from (time, x, z, rpm, ...): colour or group by any of them
    where = {}
    for k, d in enumerate(dims):
        if d in mask.coords:
            shape = [1] * len(dims)
            shape[k] = mask.sizes[d]
            full = np.broadcast_to(mask[d].values.reshape(shape), mask.shape)
            where[d] = ("sample", full.ravel()[m], dict(mask[d].attrs))
    out = xr.Dataset(data, coords=where)
    out.attrs.update({k: _attr(v) for k, v in {**sel, **counts}.items()})
    return out


def _fit_by(ds, by, func, **kw):
    """One fit per entry of dim ``by``, stacked on it (samples dropped: they are ragged)."""
    if by not in ds.dims:
        raise ValueError(f"{func}: by={by!r} is not a dimension of ds; got dims {tuple(ds.dims)}.")
    fits, errors = [], []
    for k in range(ds.sizes[by]):
        try:
            f = _fit_from_ds(ds.isel({by: k}), func=func, by=None, **kw)
            fits.append(f.drop_dims("sample"))
            errors.append("")
        except FitError as exc:
            fits.append(None)
            errors.append(str(exc))
    good = [f for f in fits if f is not None]
    if not good:
        raise FitError(f"{func}: no entry of {by!r} could be fitted: " + " | ".join(errors),
                       reason="all_failed")
    template = good[0]
    nan = template.copy()
    for v in nan.data_vars:
        nan[v] = xr.full_like(template[v], np.nan if template[v].dtype.kind == "f" else 0)
    rows = [f if f is not None else nan for f in fits]
    coord = ds[by] if by in ds.coords else xr.DataArray(np.arange(ds.sizes[by]), dims=by)
    out = xr.concat(rows, dim=by, combine_attrs="drop_conflicts").assign_coords({by: coord.values})
    out["error"] = (by, np.array(errors, dtype=object))
    out.attrs.update(template.attrs)
    out.attrs["by"] = by
    for k in [k for k in out.attrs if k.startswith("n_") or k in ("dof", "sse", "nfev")]:
        del out.attrs[k]  # per-entry numbers: see n and rmse on the dim
    return out


def _fit_from_ds(ds, law, kind, yname, *, norm, I_range, max_coaxiality, inside_only,
                 min_count, confidence, func, by=None):
    if by is not None:
        return _fit_by(ds, by, func, law=law, kind=kind, yname=yname, norm=norm,
                       I_range=I_range, max_coaxiality=max_coaxiality,
                       inside_only=inside_only, min_count=min_count, confidence=confidence)
    lobj = get_law(law, kind)
    s = select_samples(ds, norm=norm, I_range=I_range, max_coaxiality=max_coaxiality,
                       inside_only=inside_only, min_count=min_count, _func=func)
    if yname not in s:
        need = "'friction' (or 'shear_stress' and 'pressure')" if kind == "friction" else "'packing_fraction'"
        raise ValueError(f"{func}: ds has no {need}; got variables {sorted(ds.data_vars)}.")
    I = s["inertial_number"].values
    y = s[yname].values
    ok = np.isfinite(y) & (I > 0 if lobj.needs_positive_I else np.ones_like(I, bool))
    if kind == "packing" and lobj.name == "exponential":
        ok &= y > 0
    selection = dict(s.attrs)
    selection[f"n_finite_{'mu' if kind == 'friction' else 'phi'}"] = int(ok.sum())
    selection["I_range_requested"] = I_range
    fit = fit_law(lobj, I[ok], y[ok], confidence=confidence, selection=selection)
    fit.attrs["norm"] = norm if kind == "friction" else "none"
    fit.attrs["selection"] = (
        f"inside_only={inside_only}, min_count={min_count}, max_coaxiality={max_coaxiality}, "
        f"I_range={I_range}" + (f", norm={norm}" if kind == "friction" else "")
    )
    return fit


def fit_friction(
    ds: xr.Dataset,
    law: str = "jop",
    *,
    norm: Norm = "jop",
    I_range: tuple[float, float] | None = None,
    max_coaxiality: float | None = None,
    inside_only: bool = True,
    min_count: int = 10,
    confidence: float = 0.95,
    by: str | None = None,
) -> xr.Dataset:
    r"""Fit a μ(I) law to the bins of a field Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of the contract (``granflow.open``, ``granflow.fields.pool``): variables
        ``inertial_number`` and ``friction`` (or ``shear_stress`` and ``pressure``);
        optional ``coaxiality``, ``count``, coord ``inside``. All dims are flattened.
    law : {"linear", "jop", "loglinear"}
        See :mod:`granflow.laws._laws`.
    norm : {"jop", "frobenius"}
        μ = |τ|_J / p (Jop et al. 2006; default) or |τ| / p (the reference's eq 6.12,
        √2 larger; use it to compare with the reference's numbers).
    I_range : (float, float), optional
        Fit lo ≤ I ≤ hi only.
    max_coaxiality : float, optional
        Fit bins with θ < max_coaxiality [degree] only, e.g. 10 (the isotropic ones).
    inside_only : bool
        Drop bins that cross the drum wall (default True).
    min_count : int
        Drop bins with fewer particle centres (default 10).
    confidence : float
        Level of the intervals (default 0.95).
    by : str, optional
        Fit each entry of this dimension separately (e.g. ``"rpm"`` of
        ``granflow.open_sweep``): the result gains that dimension, an entry that cannot be
        fitted is NaN with its reason in ``error``, and the per-bin samples are dropped.

    Returns
    -------
    xarray.Dataset
        As :func:`fit_law`: ``value``, ``stderr``, ``ci_low``, ``ci_high`` on ``param``
        (``mu_min, b`` | ``mu1, mu2, I0`` | ``c, d, e``), ``rmse``, ``n``, ``I_min``,
        ``I_max``; attrs ``law``, ``formula``, ``norm``, ``selection``.

    Raises
    ------
    FitError
        Too few bins, no spread in I, unconstrained parameters, non-convergence.

    Examples
    --------
    >>> import granflow as gf                               # doctest: +SKIP
    >>> fit = gf.laws.fit_friction(ds, law="jop", max_coaxiality=10)  # doctest: +SKIP
    >>> fit["value"].sel(param="I0")                        # doctest: +SKIP
    """
    return _fit_from_ds(ds, law, "friction", "friction", norm=norm, I_range=I_range,
                        max_coaxiality=max_coaxiality, inside_only=inside_only,
                        min_count=min_count, confidence=confidence, func="fit_friction", by=by)


def fit_packing(
    ds: xr.Dataset,
    law: str = "power",
    *,
    I_range: tuple[float, float] | None = None,
    max_coaxiality: float | None = None,
    inside_only: bool = True,
    min_count: int = 10,
    confidence: float = 0.95,
    by: str | None = None,
) -> xr.Dataset:
    """Fit a φ(I) law to the bins of a field Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of the contract: ``inertial_number``, ``packing_fraction``; optional
        ``coaxiality``, ``count``, coord ``inside``.
    law : {"linear", "power", "exponential"}
    I_range, max_coaxiality, inside_only, min_count, confidence, by
        As :func:`fit_friction`.

    Returns
    -------
    xarray.Dataset
        ``param`` = ``phi_max, a`` | ``phi_max, b, c`` | ``phi_max, d, f``; otherwise as
        :func:`fit_friction`.
    """
    return _fit_from_ds(ds, law, "packing", "packing_fraction", norm="jop", I_range=I_range,
                        max_coaxiality=max_coaxiality, inside_only=inside_only,
                        min_count=min_count, confidence=confidence, func="fit_packing", by=by)


# ------------------------------------------------------------------ comparison table
def comparison_table(
    ds: xr.Dataset,
    kind: Kind = "friction",
    laws: Sequence[str] | None = None,
    **selection,
) -> xr.Dataset:
    """Fit every law of one kind to the same bins and tabulate them (the reference's §6.5-6.6).

    Parameters
    ----------
    ds : xarray.Dataset
        As :func:`fit_friction`.
    kind : {"friction", "packing"}
    laws : sequence of str, optional
        Default: all laws of ``kind``.
    **selection
        Passed to :func:`fit_friction` / :func:`fit_packing` (``I_range``,
        ``max_coaxiality``, ``inside_only``, ``min_count``, ``norm``).

    Returns
    -------
    xarray.Dataset
        Dims ``law`` and ``param`` (the union of the laws' parameter names): ``value``,
        ``stderr``, ``ci_low``, ``ci_high`` (NaN where a law has no such parameter),
        ``rmse``, ``n`` and ``formula`` on ``law``; a law that failed has NaN everywhere
        and its reason in ``error``. :func:`format_comparison` renders it as text.

    Examples
    --------
    >>> table = gf.laws.comparison_table(pooled, "friction", max_coaxiality=10)  # doctest: +SKIP
    >>> print(gf.laws.format_comparison(table))                                # doctest: +SKIP
    """
    names = list(laws) if laws is not None else law_names(kind)
    fitter = fit_friction if kind == "friction" else fit_packing
    params: list[str] = []
    for nm in names:
        for p in get_law(nm, kind).params:
            if p not in params:
                params.append(p)
    shape = (len(names), len(params))
    arr = {k: np.full(shape, np.nan) for k in ("value", "stderr", "ci_low", "ci_high")}
    rmse = np.full(len(names), np.nan)
    n = np.zeros(len(names), dtype=np.int64)
    errors, formulas = [], []
    attrs = {}
    for a, nm in enumerate(names):
        lobj = get_law(nm, kind)
        formulas.append(lobj.formula)
        try:
            fit = fitter(ds, nm, **selection)
        except FitError as exc:
            errors.append(str(exc))
            continue
        errors.append("")
        for p in lobj.params:
            b = params.index(p)
            for k in arr:
                arr[k][a, b] = float(fit[k].sel(param=p))
        rmse[a] = float(fit["rmse"])
        n[a] = int(fit["n"])
        attrs = {k: v for k, v in fit.attrs.items() if k in ("selection", "norm", "confidence")}
    out = xr.Dataset(
        {
            **{k: (("law", "param"), v, {"units": "1"}) for k, v in arr.items()},
            "rmse": ("law", rmse, {"units": "1", "long_name": "root-mean-square error"}),
            "n": ("law", n, {"units": "1", "long_name": "bins fitted"}),
            "formula": ("law", np.array(formulas, dtype=object)),
            "error": ("law", np.array(errors, dtype=object)),
        },
        coords={"law": names, "param": params},
        attrs={"kind": kind, **attrs},
    )
    return out


def format_comparison(table: xr.Dataset) -> str:
    """Text rendering of :func:`comparison_table`: law, formula, parameters ± stderr, RMSE.

    Friction coefficients also show their angle, ``tan^-1`` in degrees (the reference
    quotes μ as tan of an angle).
    """
    kind = table.attrs.get("kind", "friction")
    lines = [f"{kind} laws" + (f"  (norm {table.attrs['norm']})" if kind == "friction" and "norm" in table.attrs else "")]
    width = max(len(str(f)) for f in table["formula"].values) if table.sizes["law"] else 10
    lines.append(f"{'law':<12} {'formula':<{width}}  {'n':>6}  {'RMSE':>9}  parameters (value ± stderr)")
    for nm in table["law"].values:
        row = table.sel(law=nm)
        if str(row["error"].values):
            lines.append(f"{nm:<12} {str(row['formula'].values):<{width}}  failed: {row['error'].values}")
            continue
        parts = []
        for p in table["param"].values:
            v = float(row["value"].sel(param=p))
            if not np.isfinite(v):
                continue
            se = float(row["stderr"].sel(param=p))
            txt = f"{p} = {v:.4g} ± {se:.2g}"
            if kind == "friction" and p in ("mu_min", "mu1", "mu2"):
                txt += f" (tan {np.degrees(np.arctan(v)):.1f}°)"
            parts.append(txt)
        lines.append(
            f"{nm:<12} {str(row['formula'].values):<{width}}  {int(row['n']):>6}  "
            f"{float(row['rmse']):>9.4g}  " + ", ".join(parts)
        )
    return "\n".join(lines)
