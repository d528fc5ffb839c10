r"""The constitutive prediction of Jop et al. (2006) and its misfit against measured stress.

.. math::  \tau_{pred} = \sqrt2\,\mu(I)\,p\,\frac{D}{|D|}

with :math:`|D|` the Frobenius norm and μ in Jop's norm (μ = |τ|_J / p; :doc:`/science`). A law
fitted with ``norm="frobenius"`` (μ = |τ|/p) predicts :math:`\tau = \mu\,p\,D/|D|`: the
factor follows the fit's ``norm`` attribute, so prediction and fit always agree.

By default D is replaced by its deviator :math:`D_{dev} = D - \operatorname{tr}(D) I/3`
(the incompressible form of the law). The measured τ is traceless by construction
(:math:`\tau = \sigma + pI`), so a prediction along the full D carries an isotropic part
the measurement cannot have: the relative misfit then has a floor of about
:math:`|D_{vol}|/|D|` wherever the flow dilates or compacts (the rising layer), whatever the
law. ``deviatoric=False`` keeps the full D (Jop's formula as written).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import xarray as xr

from ._laws import evaluate, get_law

__all__ = ["predict_shear_stress", "constitutive_misfit"]


def _need(ds, names, func):
    if not isinstance(ds, xr.Dataset):
        raise TypeError(f"{func}: ds must be an xarray.Dataset of fields; got {type(ds).__name__}.")
    missing = [n for n in names if n not in ds]
    if missing:
        raise ValueError(
            f"{func}: ds lacks {missing}; got variables {sorted(ds.data_vars)}. Fix: pass the "
            "Dataset of granflow.open or granflow.fields.pool (it derives strain_rate, "
            "pressure, inertial_number and shear_stress)."
        )


def _law_and_norm(fit, params, norm, func):
    if isinstance(fit, xr.Dataset):
        if fit.attrs.get("kind") != "friction":
            raise ValueError(
                f"{func}: fit must be a friction-law fit (fit_friction); got kind "
                f"{fit.attrs.get('kind')!r}."
            )
        return fit, None, fit.attrs.get("norm", "jop")
    if params is None:
        raise ValueError(
            f"{func}: pass a fit result of fit_friction, or a law name with params=; got "
            f"{fit!r} without params."
        )
    get_law(fit, "friction")
    return fit, params, norm


def predict_shear_stress(
    ds: xr.Dataset,
    fit: xr.Dataset | str,
    *,
    params: Mapping[str, float] | Sequence[float] | None = None,
    norm: str = "jop",
    deviatoric: bool = True,
) -> xr.DataArray:
    r"""Shear stress predicted by a μ(I) law from the measured D, p and I of each bin.

    Parameters
    ----------
    ds : xarray.Dataset
        Variables ``strain_rate`` (..., i, j) [s-1], ``pressure`` [Pa] and
        ``inertial_number`` [1].
    fit : xarray.Dataset or str
        A result of :func:`~granflow.laws.fit_friction`, or a friction-law name with
        ``params``.
    params : mapping or sequence, optional
        Law parameters when ``fit`` is a name.
    norm : {"jop", "frobenius"}
        Norm of μ when ``fit`` is a name (a fit result carries its own).
    deviatoric : bool
        Use :math:`D_{dev}` in place of D (default True: the measured τ is traceless, so
        only the deviatoric prediction can match it). False: the full D, whose trace gives
        a misfit floor of about :math:`|D_{vol}|/|D|` where the flow is compressible.

    Returns
    -------
    xarray.DataArray
        :math:`\tau_{pred}` [Pa], dims of ``strain_rate``; NaN where D = 0, p ≤ 0 or μ(I)
        is undefined.

    Examples
    --------
    >>> pooled = gf.fields.pool(gf.open("run.h5"), time=10)         # doctest: +SKIP
    >>> fit = gf.laws.fit_friction(pooled, "jop", max_coaxiality=10)  # doctest: +SKIP
    >>> tau_pred = gf.laws.predict_shear_stress(pooled, fit)          # doctest: +SKIP
    """
    func = "predict_shear_stress"
    _need(ds, ["strain_rate", "pressure", "inertial_number"], func)
    law, params, norm = _law_and_norm(fit, params, norm, func)
    if norm not in ("jop", "frobenius"):
        raise ValueError(f"{func}: norm must be 'jop' or 'frobenius'; got {norm!r}.")
    D = ds["strain_rate"]
    if deviatoric:
        tr = sum(D.sel(i=a, j=a, drop=True) for a in ("x", "y", "z"))
        eye = xr.DataArray(
            np.eye(3), dims=("i", "j"), coords={"i": D["i"].values, "j": D["j"].values}
        )
        D = D - tr * eye.sel(i=D["i"], j=D["j"]) / 3.0
    nD = np.sqrt((D**2).sum(("i", "j")))
    mu = evaluate(law, ds["inertial_number"], params, kind="friction")
    p = ds["pressure"]
    k = np.sqrt(2.0) if norm == "jop" else 1.0
    ok = (nD > 0) & (p > 0)
    tau = (k * mu * p.where(ok) / nD.where(ok)) * D
    tau = tau.transpose(*ds["strain_rate"].dims).rename("shear_stress_predicted")
    tau.attrs = {
        "units": ds["pressure"].attrs.get("units", "Pa"),
        "long_name": "shear stress predicted by the mu(I) law, sqrt(2) mu(I) p D / |D|"
        if norm == "jop"
        else "shear stress predicted by the mu(I) law, mu(I) p D / |D| (Frobenius mu)",
        "norm": norm,
        "deviatoric": int(bool(deviatoric)),
    }
    return tau


def constitutive_misfit(
    ds: xr.Dataset,
    fit: xr.Dataset | str,
    *,
    params: Mapping[str, float] | Sequence[float] | None = None,
    norm: str = "jop",
    deviatoric: bool = True,
    plane: str | None = None,
) -> xr.Dataset:
    r"""Per-bin misfit between the measured shear stress and the law's prediction.

    Parameters
    ----------
    ds : xarray.Dataset
        As :func:`predict_shear_stress`, plus ``shear_stress`` (..., i, j) [Pa].
    fit, params, norm, deviatoric
        As :func:`predict_shear_stress`.
    plane : {None, "xz"}
        None: compare all nine components. "xz": only the (x, z) block, the plane of
        rotation the reference analyses (out-of-plane normal-stress differences, which
        Jop's law cannot produce from a planar D, then do not count). The frictions always
        use the full τ.

    Returns
    -------
    xarray.Dataset
        ``shear_stress_predicted`` [Pa]; ``misfit`` = :math:`|\tau - \tau_{pred}|` [Pa];
        ``relative_misfit`` = misfit / :math:`|\tau|` [1] (0 for a perfect law, 2 for
        opposite tensors of equal size, √2 for orthogonal ones of equal size); ``friction_measured`` and ``friction_law`` [1]
        in the fit's norm and their difference ``friction_residual``; ``direction_misfit``,
        the angle [degree] between τ and τ_pred as vectors of R^9 (R^4 with
        ``plane="xz"``; 0 when colinear).

    Examples
    --------
    >>> mis = gf.laws.constitutive_misfit(pooled, fit, plane="xz")   # doctest: +SKIP
    >>> mis["relative_misfit"].where(pooled.inside).median()          # doctest: +SKIP
    """
    func = "constitutive_misfit"
    _need(ds, ["strain_rate", "pressure", "inertial_number", "shear_stress"], func)
    pred = predict_shear_stress(ds, fit, params=params, norm=norm, deviatoric=deviatoric)
    tau_full = ds["shear_stress"]
    if plane not in (None, "xz"):
        raise ValueError(f"{func}: plane must be None (all components) or 'xz'; got {plane!r}.")
    block = (lambda a: a.sel(i=["x", "z"], j=["x", "z"])) if plane == "xz" else (lambda a: a)
    tau, predb = block(tau_full), block(pred)
    diff = tau - predb
    m = np.sqrt((diff**2).sum(("i", "j")))
    nt = np.sqrt((tau**2).sum(("i", "j")))
    npred = np.sqrt((predb**2).sum(("i", "j")))
    dot = (tau * predb).sum(("i", "j"))
    nt_full = np.sqrt((tau_full**2).sum(("i", "j")))
    use_norm = pred.attrs["norm"]
    k = 1.0 / np.sqrt(2.0) if use_norm == "jop" else 1.0
    p = ds["pressure"]
    mu_meas = k * nt_full / p.where(p > 0)
    law, params_, _ = _law_and_norm(fit, params, norm, func)
    mu_law = evaluate(law, ds["inertial_number"], params_, kind="friction")
    ok_pred = np.isfinite(npred)
    cosang = (dot / (nt * npred)).clip(-1.0, 1.0)
    pu = pred.attrs["units"]
    out = xr.Dataset(
        {
            "shear_stress_predicted": pred,
            "misfit": m.where(ok_pred).assign_attrs(
                units=pu, long_name="|tau - tau_pred| (Frobenius)"
            ),
            "relative_misfit": (m / nt)
            .where(ok_pred & (nt > 0))
            .assign_attrs(units="1", long_name="|tau - tau_pred| / |tau|"),
            "friction_measured": mu_meas.assign_attrs(
                units="1",
                long_name=f"measured friction ({'|tau|_J' if use_norm == 'jop' else '|tau|'} / p)",
            ),
            "friction_law": mu_law.assign_attrs(units="1", long_name="friction from the mu(I) law"),
            "friction_residual": (mu_meas - mu_law).assign_attrs(
                units="1", long_name="measured minus law friction"
            ),
            "direction_misfit": np.degrees(np.arccos(cosang))
            .where(ok_pred & (nt > 0))
            .assign_attrs(units="degree", long_name="angle between tau and tau_pred as 9-vectors"),
        }
    )
    out.attrs.update(norm=use_norm, deviatoric=int(bool(deviatoric)), plane=str(plane))
    return out
