r"""Least-squares fits of the μ(I) and φ(I) laws to binned fields.

:func:`fit_friction` and :func:`fit_packing` select bins from a Dataset of the contract
(``granflow.open`` / ``granflow.fields.pool``), average each bin over the windows (``time``)
that pass the selection, and fit one law to the bin means by non-linear least squares
(unweighted, one point per bin, as the reference's §6.5). A bin seen in 40 windows is one
sample, not 40: its own deviation from the law repeats in every window, so counting the
windows as independent made the 95 % intervals cover the truth in only ~30 % of seeds
(``tests/laws/test_fit_coverage.py``). ``samples="cluster"`` keeps every window with a
covariance cluster-robust by bin; ``samples="flat"`` is the old, overconfident fit.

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
   \mathrm{se}`. Options: the HC3 sandwich (scatter changing with I), the cluster-robust
   sandwich (CR1, t with G - 1 dof for G bins), weights 1/sem² (relative). For log-parameters the interval is built on the log scale and mapped back
   (positive and asymmetric) and ``stderr`` is the delta-method value.
4. **Failure** raises :class:`FitError` saying why: too few bins for the parameters, no
   spread in I, a parameter driven to its bound (the data do not constrain it), a
   rank-deficient Jacobian, or no convergence.

``RMSE = sqrt(SSE / n)``, the reference's measure.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import xarray as xr
from scipy import optimize, stats

from granflow.errors import FitError

from ._laws import Kind, Law, get_law, law_names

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
Samples = Literal["bin", "cluster", "flat"]
Covariance = Literal["classical", "hc3", "cluster"]
#: dims along which one bin is seen again (windows of a run); every other dim tells bins apart
WINDOW_DIMS = ("time", "window")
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
        raise FitError(
            f"{law.kind} law {law.name!r}: no finite start value on the grid.", reason="no_start"
        )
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
    sigma=None,
    covariance: Covariance = "classical",
    groups=None,
) -> xr.Dataset:
    r"""Fit one law to samples (I, y) by least squares.

    The samples are taken as independent (``covariance="classical"`` or ``"hc3"``) unless
    ``groups`` says which of them share a bin (``covariance="cluster"``). For a field
    Dataset with windows use :func:`fit_friction` / :func:`fit_packing`, which average each
    bin over its windows first.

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
    sigma : array_like, optional
        Standard error of each y [1]: weighted least squares with weights 1/sigma². The
        weights are relative -- the residual variance still sets the scale of the
        covariance (as ``curve_fit(absolute_sigma=False)``) -- because a standard error
        over windows misses the bin's own deviation from the law.
    covariance : {"classical", "hc3", "cluster"}
        "classical": :math:`s^2 (J^TJ)^{-1}`, t with n - p dof. "hc3": the
        heteroscedasticity-robust sandwich of MacKinnon & White (1985),
        :math:`(J^TJ)^{-1} J^T \operatorname{diag}(r_i^2/(1-h_{ii})^2) J (J^TJ)^{-1}`,
        for scatter that changes along I (the hook at low I); t with n - p dof.
        "cluster": the sandwich with scores summed per group (Liang & Zeger 1986; CR1
        factor :math:`G/(G-1)\,(n-1)/(n-p)`), t with G - 1 dof: samples of one group may
        be correlated in any way, groups are independent.
    groups : array_like, optional
        One label per sample (e.g. the bin), needed by ``covariance="cluster"``.

    Returns
    -------
    xarray.Dataset
        ``value``, ``stderr``, ``ci_low``, ``ci_high`` on dim ``param`` (the law's parameter
        names); ``covariance`` (param, param2); scalars ``rmse`` (unweighted, over the
        samples), ``n`` (the independent units the intervals assume: the groups for
        "cluster", else the samples), ``n_samples``, ``I_min``, ``I_max``; the samples
        ``I``, ``observed``, ``fitted`` (and ``sigma``) on dim ``sample``; attrs ``law``,
        ``kind``, ``formula``, ``title``, ``confidence``, ``dof``, ``sse``,
        ``covariance``, ``weights`` and the selection.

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
        raise FitError(
            f"{where}: the exponential law needs phi > 0; got min(phi) = {y.min():.3g}.",
            reason="invalid_data",
        )
    if covariance not in ("classical", "hc3", "cluster"):
        raise ValueError(
            f"{where}: covariance must be 'classical', 'hc3' or 'cluster'; got {covariance!r}."
        )
    if sigma is not None:
        sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64).ravel(), I.shape)
        bad = ~(np.isfinite(sigma) & (sigma > 0))
        if bad.any():
            raise ValueError(
                f"{where}: sigma must be finite and positive; got {int(bad.sum())} of {sigma.size} "
                "that are not. Fix: drop those samples (a bin seen in one window has no standard "
                "error) or fit unweighted."
            )
    n_groups = None
    if covariance == "cluster":
        if groups is None:
            raise ValueError(
                f"{where}: covariance='cluster' needs groups (one label per sample, e.g. the bin)."
            )
        groups = np.asarray(groups).ravel()
        if groups.shape != I.shape:
            raise ValueError(
                f"{where}: groups has {groups.size} labels for {I.size} samples; they must match."
            )
        _, gcode = np.unique(groups, return_inverse=True)
        n_groups = int(gcode.max()) + 1 if gcode.size else 0
    n, p = I.size, law.n_params
    sel_txt = _selection_text(selection)
    if n <= p:
        raise FitError(
            f"{where}: too few bins: {n} selected{sel_txt}, need at least {p + 1} for "
            f"{p} parameters and an error estimate. Fix: relax the selection (I_range, "
            "max_coaxiality, min_count) or pool fewer snapshots per window.",
            reason="too_few_bins",
        )
    if n_groups is not None and n_groups <= p:
        raise FitError(
            f"{where}: too few groups for a cluster-robust covariance: {n_groups} bins, need at "
            f"least {p + 1} for {p} parameters. Fix: relax the selection or use samples='bin'.",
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

    wt = np.ones_like(I) if sigma is None else 1.0 / sigma

    def resid(q):
        return (law.func(I, *nat(q)) - y) * wt

    def jac(q):
        v = nat(q)
        return law.jac(I, *v) * np.where(idx, v, 1.0) * wt[:, None]

    q0 = np.where(idx, np.log(np.where(idx, x0, 1.0)), x0)
    with np.errstate(all="ignore"):
        res = optimize.least_squares(
            resid,
            q0,
            jac=jac,
            bounds=(lo, hi),
            method="trf",
            x_scale="jac",
            ftol=1e-12,
            xtol=1e-12,
            gtol=1e-12,
            max_nfev=400 * p,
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
    r_raw = law.func(I, *values) - y
    sse = float(r_raw @ r_raw)
    dof = n - p if n_groups is None else n_groups - 1
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    if not np.all(np.isfinite(S)) or S[-1] <= S[0] * 1e-12 * np.sqrt(n):
        raise FitError(
            f"{where}: parameters not identifiable from these bins (singular values of the "
            f"Jacobian {S[0]:.3g} ... {S[-1]:.3g}). Fix: widen I_range or fit a simpler law.",
            reason="not_identifiable",
        )
    cov_int = _covariance(covariance, U, S, Vt, J, r, n, p, gcode if n_groups else None, n_groups)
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
            "stderr": (
                "param",
                stderr,
                {"units": "1", "long_name": "standard error of the parameter"},
            ),
            "ci_low": (
                "param",
                ci_low,
                {
                    "units": "1",
                    "long_name": f"lower bound of the {confidence:.0%} confidence interval",
                },
            ),
            "ci_high": (
                "param",
                ci_high,
                {
                    "units": "1",
                    "long_name": f"upper bound of the {confidence:.0%} confidence interval",
                },
            ),
            "covariance": (
                ("param", "param2"),
                cov,
                {"units": "1", "long_name": "parameter covariance"},
            ),
            "rmse": (
                (),
                np.sqrt(sse / n),
                {"units": "1", "long_name": "root-mean-square error sqrt(SSE / n)"},
            ),
            "n": (
                (),
                n if n_groups is None else n_groups,
                {"units": "1", "long_name": "independent samples (bins) the intervals assume"},
            ),
            "n_samples": ((), n, {"units": "1", "long_name": "samples fitted"}),
            "I_min": (
                (),
                float(I.min()),
                {"units": "1", "long_name": "smallest inertial number fitted"},
            ),
            "I_max": (
                (),
                float(I.max()),
                {"units": "1", "long_name": "largest inertial number fitted"},
            ),
            "I": ("sample", I, {"units": "1", "long_name": "inertial number of each fitted bin"}),
            "observed": ("sample", y, {"units": "1", "long_name": f"{qty} of each fitted bin"}),
            "fitted": ("sample", fitted, {"units": "1", "long_name": f"{qty} from the fitted law"}),
            **(
                {}
                if sigma is None
                else {
                    "sigma": (
                        "sample",
                        np.array(sigma),
                        {
                            "units": "1",
                            "long_name": f"standard error of the {qty} (weights 1/sigma^2)",
                        },
                    )
                }
            ),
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
            "interval": (
                "t distribution with n - p dof"
                if n_groups is None
                else "t distribution with G - 1 dof (G groups)"
            )
            + (f"; on the log scale for {', '.join(law.log_params)}" if law.log_params else ""),
            "covariance": covariance,
            "weights": "none" if sigma is None else "1/sigma^2 (relative)",
            "method": "variable-projection grid start + scipy.optimize.least_squares (trf)",
            "nfev": int(res.nfev),
        },
    )
    if selection:
        out.attrs.update({k: _attr(v) for k, v in selection.items()})
    return out


def _covariance(kind, U, S, Vt, J, r, n, p, gcode, n_groups):
    """Parameter covariance (internal parameters) from the SVD J = U S Vt at the optimum."""
    bread = (Vt.T / S**2) @ Vt
    if kind == "classical":
        return bread * float(r @ r) / (n - p)
    if kind == "hc3":
        h = np.sum(U**2, axis=1)  # leverages, diag of the hat matrix
        with np.errstate(divide="ignore", invalid="ignore"):
            e = np.where(1.0 - h > 1e-12, r / (1.0 - h), np.inf)  # leverage 1: unconstrained
        score = J * e[:, None]
        return bread @ (score.T @ score) @ bread
    # cluster: per-group sums of the scores J_i r_i
    score = np.zeros((n_groups, J.shape[1]))
    np.add.at(score, gcode, J * r[:, None])
    corr = n_groups / (n_groups - 1) * (n - 1) / (n - p)
    return bread @ (score.T @ score) @ bread * corr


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


def _alignment_of(ds: xr.DataArray) -> xr.DataArray | None:
    """τ:D / (|τ||D|) from the Dataset (the field, else from the tensors), or None."""
    if "alignment" in ds:
        return ds["alignment"]
    if "shear_stress" in ds and "strain_rate" in ds:
        from granflow.fields import alignment

        return alignment(ds["shear_stress"], ds["strain_rate"])
    return None


def _window_dims(dims, window_dims, func) -> tuple[str, ...]:
    if isinstance(window_dims, str):
        window_dims = (window_dims,)
    wd = tuple(d for d in window_dims if d in dims)
    bad = [d for d in wd if d in ("x", "z", "i", "j")]
    if bad:
        raise ValueError(
            f"{func}: window_dims must not contain the bin dims {bad}; a bin is one (x, z)."
        )
    return wd


def _select(ds, *, norm, I_range, max_coaxiality, inside_only, min_count, func):
    """The fit selection as a boolean mask over the Dataset's dims, and the columns."""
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
    use = [
        "inertial_number",
        "packing_fraction",
        "coaxiality",
        "alignment",
        "bead_count",
        "inside",
        "friction_sem",
        "packing_fraction_sem",
    ]
    if "friction" not in ds:
        use += ["shear_stress", "pressure"]
    else:
        use.append("friction")
    if max_coaxiality is not None and "alignment" not in ds:
        use += ["shear_stress", "strain_rate"]
    ds = (
        ds[list(dict.fromkeys(v for v in use if v in ds.data_vars))]
        .assign_coords({c: ds.coords[c] for c in ("inside",) if c in ds.coords})
        .compute()
    )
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
    sel = {
        "norm": norm,
        "I_range": I_range,
        "max_coaxiality": max_coaxiality,
        "inside_only": bool(inside_only),
        "min_count": int(min_count),
    }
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
        if "bead_count" not in ds:
            raise ValueError(
                f"{func}: min_count={min_count} but ds has no 'bead_count' variable. Fix: pass min_count=0."
            )
        mask = mask & (ds["bead_count"] >= min_count)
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
        # theta is folded: tau = -2 D has theta = 0. Only tau along D (alignment > 0) is
        # coaxial in the law's sense; for in-plane shears alignment = cos 2 psi, so both cuts
        # together keep |psi| < max_coaxiality, psi the directed angle between major axes
        al = _alignment_of(ds)
        if al is not None:
            mask = mask & (al > 0)
            counts["n_aligned"] = int(mask.sum())
            sel["direction_checked"] = True
        else:
            sel["direction_checked"] = False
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
    for name in ("friction", "packing_fraction"):
        if name in cols and f"{name}_sem" in ds:
            k = _norm_factor(norm, func) if name == "friction" else 1.0
            cols[f"{name}_sem"] = ds[f"{name}_sem"] * k
    return ds, mask, cols, sel, counts


def _col_attrs(ds, name, norm):
    if name in ds:
        return dict(ds[name].attrs)
    if name.endswith("_sem"):
        return {"units": "1", "long_name": f"standard error of the mean of {name[:-4]}"}
    return {
        "units": "1",
        "long_name": f"effective friction ({'|tau|_J' if norm == 'jop' else '|tau|'} / p)",
    }


def _flatten(mask, arrays: dict, extra_coords=()):
    """Masked entries of broadcast DataArrays as 1-D arrays, with where they came from."""
    mask, *arrs = xr.broadcast(mask, *arrays.values())
    dims = mask.dims
    m = np.asarray(mask.values, dtype=bool).ravel()
    data = {
        name: np.asarray(a.transpose(*dims).values, dtype=np.float64).ravel()[m]
        for name, a in zip(arrays, arrs)
    }
    where = {}
    for k, d in enumerate(dims):
        if d in mask.coords:
            shape = [1] * len(dims)
            shape[k] = mask.sizes[d]
            full = np.broadcast_to(mask[d].values.reshape(shape), mask.shape)
            where[d] = ("sample", full.ravel()[m], dict(mask[d].attrs))
    return data, where, m, mask


def _bin_means(mask, arrays: dict, windows):
    """Per-bin means over ``windows`` of the masked entries, their standard error and count.

    Returns DataArrays without the window dims: ``arrays``' means, ``<name>_sem``
    (std(ddof=1)/sqrt(n), NaN where n < 2) and ``n_windows``.
    """
    out = {}
    n = mask.sum(windows)
    with np.errstate(all="ignore"):
        for name, a in arrays.items():
            v = a.where(mask)
            out[name] = v.mean(windows, skipna=True)
            out[f"{name}_sem"] = (v.std(windows, ddof=1, skipna=True) / np.sqrt(n)).where(n >= 2)
    out["n_windows"] = n.astype(np.float64)
    return out, n > 0


def select_samples(
    ds: xr.Dataset,
    *,
    norm: Norm = "jop",
    I_range: tuple[float, float] | None = None,
    max_coaxiality: float | None = None,
    inside_only: bool = True,
    min_count: int = 10,
    samples: Literal["flat", "bin"] = "flat",
    window_dims: Sequence[str] = WINDOW_DIMS,
    _func: str = "select_samples",
) -> xr.Dataset:
    """Bins of a field Dataset as samples, after the fit selection.

    Parameters
    ----------
    ds : xarray.Dataset
        The contract Dataset: ``inertial_number`` and at least one of ``friction`` (or
        ``shear_stress`` + ``pressure``) and ``packing_fraction``; optional ``coaxiality``,
        ``alignment``, ``bead_count``, coord ``inside``.
    norm : {"jop", "frobenius"}
        μ = |τ|_J / p (default) or |τ| / p = √2 |τ|_J / p.
    I_range : (float, float), optional
        Keep lo ≤ I ≤ hi.
    max_coaxiality : float, optional
        Keep θ < max_coaxiality [degree] *and* τ along D (``alignment`` > 0, from the
        field or from ``shear_stress`` and ``strain_rate``), e.g. 10: θ alone is folded
        and keeps τ = -2D too. Bins with undefined θ are dropped.
    inside_only : bool
        Keep bins entirely inside the drum (coord ``inside``).
    min_count : int
        Keep bins with ``count >= min_count`` (particle centres, summed over pooled
        snapshots).
    samples : {"flat", "bin"}
        "flat" (default here, for scatter plots): one sample per entry of every dim.
        "bin": one sample per bin, the mean over the windows (``window_dims``) that pass
        the cuts, with ``<name>_sem`` over those windows and ``n_windows``.
    window_dims : sequence of str
        Dims along which one bin is seen again (default ``("time", "window")``, those
        present); "bin" averages over them.

    Returns
    -------
    xarray.Dataset
        Variables ``inertial_number``, ``friction``, ``packing_fraction``, ``coaxiality``
        (those present; ``friction_sem``, ``packing_fraction_sem`` where known) on dim
        ``sample``, with coords saying where each came from; attrs record each cut, how
        many bins passed, and ``samples``.
    """
    func = _func
    if samples not in ("flat", "bin"):
        raise ValueError(f"{func}: samples must be 'flat' or 'bin'; got {samples!r}.")
    ds, mask, cols, sel, counts = _select(
        ds,
        norm=norm,
        I_range=I_range,
        max_coaxiality=max_coaxiality,
        inside_only=inside_only,
        min_count=min_count,
        func=func,
    )
    windows = _window_dims(mask.dims, window_dims, func) if samples == "bin" else ()
    attrs = {k: _col_attrs(ds, k, norm) for k in cols}
    if windows:
        base = {k: v for k, v in cols.items() if not k.endswith("_sem")}
        cols, mask = _bin_means(mask, base, list(windows))
        for k in list(cols):
            if k.endswith("_sem") and k[:-4] in attrs:
                attrs[k] = {
                    "units": attrs[k[:-4]].get("units", "1"),
                    "long_name": f"standard error over windows of {attrs[k[:-4]].get('long_name', k)}",
                }
        attrs["n_windows"] = {"units": "1", "long_name": "windows averaged into the bin"}
        counts["n_selected_bins"] = int(mask.sum())
    data, where, _, _ = _flatten(mask, cols)
    out = xr.Dataset({k: ("sample", v, attrs.get(k, {})) for k, v in data.items()}, coords=where)
    sel["samples"] = "bin" if windows else "flat"
    sel["window_dims"] = ", ".join(windows) if windows else "none"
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
        raise FitError(
            f"{func}: no entry of {by!r} could be fitted: " + " | ".join(errors),
            reason="all_failed",
        )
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


def _fit_from_ds(
    ds,
    law,
    kind,
    yname,
    *,
    norm,
    I_range,
    max_coaxiality,
    inside_only,
    min_count,
    confidence,
    func,
    by=None,
    samples="bin",
    covariance="classical",
    weights=None,
    window_dims=WINDOW_DIMS,
):
    if by is not None:
        return _fit_by(
            ds,
            by,
            func,
            law=law,
            kind=kind,
            yname=yname,
            norm=norm,
            I_range=I_range,
            max_coaxiality=max_coaxiality,
            inside_only=inside_only,
            min_count=min_count,
            confidence=confidence,
            samples=samples,
            covariance=covariance,
            weights=weights,
            window_dims=window_dims,
        )
    if samples not in ("bin", "cluster", "flat"):
        raise ValueError(
            f"{func}: samples must be 'bin' (the mean of each bin over its windows, the "
            "default), 'cluster' (every window, covariance cluster-robust by bin) or 'flat' "
            f"(every window as an independent sample); got {samples!r}."
        )
    if covariance not in ("classical", "hc3"):
        raise ValueError(
            f"{func}: covariance must be 'classical' or 'hc3' (samples='cluster' chooses the "
            f"cluster-robust one itself); got {covariance!r}."
        )
    if weights not in (None, "sem"):
        raise ValueError(f"{func}: weights must be None or 'sem'; got {weights!r}.")
    if weights == "sem" and samples != "bin":
        raise ValueError(
            f"{func}: weights='sem' weights each bin mean by its standard error; "
            f"it needs samples='bin', got samples={samples!r}."
        )
    lobj = get_law(law, kind)
    ds_in = ds
    ds, mask, cols, sel, counts = _select(
        ds,
        norm=norm,
        I_range=I_range,
        max_coaxiality=max_coaxiality,
        inside_only=inside_only,
        min_count=min_count,
        func=func,
    )
    if yname not in cols:
        need = (
            "'friction' (or 'shear_stress' and 'pressure')"
            if kind == "friction"
            else "'packing_fraction'"
        )
        raise ValueError(f"{func}: ds has no {need}; got variables {sorted(ds_in.data_vars)}.")
    I, y = cols["inertial_number"], cols[yname]
    ok = mask & np.isfinite(y)
    if lobj.needs_positive_I:
        ok = ok & (I > 0)
    if kind == "packing" and lobj.name == "exponential":
        ok = ok & (y > 0)
    ymark = "mu" if kind == "friction" else "phi"
    counts[f"n_finite_{ymark}"] = int(ok.sum())
    windows = _window_dims(ok.dims, window_dims, func)
    sigma = groups = None
    if samples == "bin" and windows:
        means, ok = _bin_means(ok, {"I": I, "y": y}, list(windows))
        flat, where, _, _ = _flatten(ok, means)
        counts["n_selected_bins"] = int(ok.sum())
        grouping = (
            f"bin: each bin (every dim but {', '.join(windows)}) averaged over the "
            "windows that pass the cuts, one sample per bin"
        )
        if weights == "sem":
            sigma = flat["y_sem"]
    else:
        src = {"I": I, "y": y}
        if weights == "sem":
            src["y_sem"] = cols.get(f"{yname}_sem", xr.full_like(y, np.nan))
        flat, where, m, full = _flatten(ok, src)
        if samples == "cluster":
            if not windows:
                raise ValueError(
                    f"{func}: samples='cluster' needs a window dim ({', '.join(window_dims)}) to "
                    f"group by; ds has dims {tuple(full.dims)}. Fix: use samples='bin'."
                )
            # one group per bin: the flat index over the dims that are not windows
            keep = [d for d in full.dims if d not in windows]
            idx = np.indices([full.sizes[d] for d in full.dims])
            code = (
                np.ravel_multi_index(
                    [idx[full.dims.index(d)] for d in keep], [full.sizes[d] for d in keep]
                )
                if keep
                else np.zeros(full.shape, int)
            )
            groups = code.ravel()[m]
            grouping = (
                f"cluster: every window a sample, covariance cluster-robust by bin "
                f"(groups over {', '.join(keep) or 'nothing'})"
            )
        elif samples == "bin":
            grouping = "bin: no window dim, each sample is one bin"
        else:
            grouping = (
                "flat: every entry of every dim an independent sample (intervals too "
                "narrow when a bin is seen in several windows)"
            )
        if weights == "sem":
            if f"{yname}_sem" not in cols:
                raise ValueError(
                    f"{func}: weights='sem' but ds has no window dim to average over and no "
                    f"'{yname}_sem'. Fix: pass the pooled windows (granflow.fields.pool(ds, "
                    "time=10)) or their average with standard errors (pool(..., average=True))."
                )
            sigma = flat["y_sem"]
    I1, y1 = flat["I"], flat["y"]
    if sigma is not None:
        good = np.isfinite(sigma) & (sigma > 0)
        counts["n_with_sem"] = int(good.sum())
        I1, y1, sigma = I1[good], y1[good], sigma[good]
    selection = {**sel, **counts}
    selection["I_range_requested"] = I_range
    fit = fit_law(
        lobj,
        I1,
        y1,
        confidence=confidence,
        selection=selection,
        sigma=sigma,
        covariance="cluster" if samples == "cluster" else covariance,
        groups=groups,
    )
    fit.attrs["norm"] = norm if kind == "friction" else "none"
    fit.attrs["samples"] = samples
    fit.attrs["grouping"] = grouping
    fit.attrs["window_dims"] = ", ".join(windows) if windows else "none"
    fit.attrs["selection"] = (
        f"inside_only={inside_only}, min_count={min_count}, max_coaxiality={max_coaxiality}, "
        f"I_range={I_range}" + (f", norm={norm}" if kind == "friction" else "")
    )
    return fit


_SAMPLES_DOC = """samples : {"bin", "cluster", "flat"}
        How windows of one bin enter the fit. "bin" (default): each bin -- one entry of
        every dim but ``window_dims`` -- is averaged over the windows that pass the cuts
        and fitted as one sample (the reference's one point per bin, §6.5). "cluster":
        every window is a sample, the covariance cluster-robust by bin. "flat": every
        window an independent sample (the behaviour before; its intervals are too narrow
        when bins deviate from the law, by up to the square root of the windows per bin).
    covariance : {"classical", "hc3"}
        For "bin" and "flat": :math:`s^2 (J^TJ)^{-1}` or the heteroscedasticity-robust
        HC3 sandwich (scatter that grows at low I). See :func:`fit_law`.
    weights : {None, "sem"}
        "sem" (with ``samples="bin"``): weighted least squares, weights 1/sem² of each
        bin mean (its standard error over the windows, or ``<name>_sem`` of an averaged
        Dataset); bins seen in fewer than two windows drop out. The weights are relative
        (the residual variance still sets the scale), because the window scatter misses
        the bin's own deviation.
    window_dims : sequence of str
        The dims along which one bin is seen again (default ``("time", "window")``,
        those present). Every other dim (``x``, ``z``, ``rpm``, ...) tells bins apart."""

_WHY_BIN = """
    Notes
    -----
    A bin seen in many windows deviates from the law by its own amount (its wall
    distance, a finite-size bias, the hook at low I) that repeats in every window; taken
    as independent samples the windows shrink the intervals by up to √(windows) while that
    misfit stays. Measured on 200 bins × 40 windows with a bin deviation of sd 0.03 and
    window noise of sd 0.03 (``tests/laws/test_fit_coverage.py``): the flattened 95 %
    intervals cover the truth in about 30 % of seeds, the per-bin ones in about 95 %.
    The per-bin mean is the default rather than the cluster-robust covariance because it
    is what the reference fits, its RMSE is the reference's (the misfit of bin means),
    its t interval has n - p dof from the bins themselves, and it needs no assumption
    on how windows correlate; "cluster" keeps every window (for unbalanced windows, or
    when I of a bin varies between them) and is asymptotically equivalent.
"""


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
    samples: Samples = "bin",
    covariance: Literal["classical", "hc3"] = "classical",
    weights: Literal["sem"] | None = None,
    window_dims: Sequence[str] = WINDOW_DIMS,
) -> xr.Dataset:
    r"""Fit a μ(I) law to the bins of a field Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of the contract (``granflow.open``, ``granflow.fields.pool``): variables
        ``inertial_number`` and ``friction`` (or ``shear_stress`` and ``pressure``);
        optional ``coaxiality``, ``alignment``, ``bead_count``, coord ``inside``.
    law : {"linear", "jop", "loglinear"}
        See :mod:`granflow.laws._laws`.
    norm : {"jop", "frobenius"}
        μ = |τ|_J / p (Jop et al. 2006; default) or |τ| / p (the reference's eq 6.12,
        √2 larger; use it to compare with the reference's numbers).
    I_range : (float, float), optional
        Fit lo ≤ I ≤ hi only.
    max_coaxiality : float, optional
        Fit bins with θ < max_coaxiality [degree] and τ along D only, e.g. 10 (the
        isotropic ones); see :func:`select_samples`.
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
    {samples}

    Returns
    -------
    xarray.Dataset
        As :func:`fit_law`: ``value``, ``stderr``, ``ci_low``, ``ci_high`` on ``param``
        (``mu_min, b`` | ``mu1, mu2, I0`` | ``c, d, e``), ``rmse``, ``n`` (independent
        bins), ``n_samples``, ``I_min``, ``I_max``; attrs ``law``, ``formula``, ``norm``,
        ``selection``, ``samples``, ``grouping`` (how the samples were grouped),
        ``covariance``, ``weights``.

    Raises
    ------
    FitError
        Too few bins, no spread in I, unconstrained parameters, non-convergence.
    {why}
    Examples
    --------
    >>> import granflow as gf                               # doctest: +SKIP
    >>> fit = gf.laws.fit_friction(ds, law="jop", max_coaxiality=10)  # doctest: +SKIP
    >>> fit["value"].sel(param="I0")                        # doctest: +SKIP
    """
    return _fit_from_ds(
        ds,
        law,
        "friction",
        "friction",
        norm=norm,
        I_range=I_range,
        max_coaxiality=max_coaxiality,
        inside_only=inside_only,
        min_count=min_count,
        confidence=confidence,
        func="fit_friction",
        by=by,
        samples=samples,
        covariance=covariance,
        weights=weights,
        window_dims=window_dims,
    )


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
    samples: Samples = "bin",
    covariance: Literal["classical", "hc3"] = "classical",
    weights: Literal["sem"] | None = None,
    window_dims: Sequence[str] = WINDOW_DIMS,
) -> xr.Dataset:
    """Fit a φ(I) law to the bins of a field Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of the contract: ``inertial_number``, ``packing_fraction``; optional
        ``coaxiality``, ``alignment``, ``bead_count``, coord ``inside``.
    law : {"linear", "power", "exponential"}
    I_range, max_coaxiality, inside_only, min_count, confidence, by
        As :func:`fit_friction`.
    samples, covariance, weights, window_dims
        As :func:`fit_friction`: by default each bin is averaged over its windows.

    Returns
    -------
    xarray.Dataset
        ``param`` = ``phi_max, a`` | ``phi_max, b, c`` | ``phi_max, d, f``; otherwise as
        :func:`fit_friction`.
    """
    return _fit_from_ds(
        ds,
        law,
        "packing",
        "packing_fraction",
        norm="jop",
        I_range=I_range,
        max_coaxiality=max_coaxiality,
        inside_only=inside_only,
        min_count=min_count,
        confidence=confidence,
        func="fit_packing",
        by=by,
        samples=samples,
        covariance=covariance,
        weights=weights,
        window_dims=window_dims,
    )


if fit_friction.__doc__:  # None under python -OO
    fit_friction.__doc__ = fit_friction.__doc__.replace("{samples}", _SAMPLES_DOC).replace(
        "{why}", _WHY_BIN
    )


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
        ``max_coaxiality``, ``inside_only``, ``min_count``, ``norm``, ``samples``,
        ``covariance``, ``weights``, ``window_dims``); by default each bin is averaged over
        its windows and ``n`` counts bins.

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
        attrs = {
            k: v
            for k, v in fit.attrs.items()
            if k
            in ("selection", "norm", "confidence", "samples", "grouping", "covariance", "weights")
        }
    out = xr.Dataset(
        {
            **{k: (("law", "param"), v, {"units": "1"}) for k, v in arr.items()},
            "rmse": ("law", rmse, {"units": "1", "long_name": "root-mean-square error"}),
            "n": ("law", n, {"units": "1", "long_name": "independent bins fitted"}),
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
    lines = [
        f"{kind} laws"
        + (
            f"  (norm {table.attrs['norm']})"
            if kind == "friction" and "norm" in table.attrs
            else ""
        )
    ]
    width = max(len(str(f)) for f in table["formula"].values) if table.sizes["law"] else 10
    lines.append(
        f"{'law':<12} {'formula':<{width}}  {'n':>6}  {'RMSE':>9}  parameters (value ± stderr)"
    )
    for nm in table["law"].values:
        row = table.sel(law=nm)
        if str(row["error"].values):
            lines.append(
                f"{nm:<12} {str(row['formula'].values):<{width}}  failed: {row['error'].values}"
            )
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
