r"""Intensive continuum fields from pooled bin moments — the one place they are derived.

With the moments of :mod:`granflow.fields._moments` of a bin (summed over the ``T``
snapshots pooled into it: ``moment_snapshots``) and the effective volume
``V = T V_bin``:

=====================  ==============================================================
field                  from the moments
=====================  ==============================================================
``count``              :math:`N`
``density``            :math:`\rho = \sum m / V`
``packing_fraction``   :math:`\phi = \sum V(\text{sphere} \cap \text{bin}) / V`
``velocity``           :math:`\bar v = \sum m v / \sum m`
``stress_kinetic``     :math:`\sigma^k = -(\sum m v \otimes v - \sum m\, \bar v \otimes \bar v) / V`
``stress_contact``     :math:`\sigma^c = -\sum w\, f \otimes x_{\alpha\beta} / V`
``stress``             :math:`\sigma = \sigma^k + \sigma^c` (tension positive)
``pressure``           :math:`p = -\operatorname{tr}\sigma / 3`
``shear_stress``       :math:`\tau = \sigma + p I`
``velocity_gradient``  :math:`L` by regression of :math:`v_\alpha = v_0 + L (x_\alpha - x_0)`
``strain_rate``        :math:`D = (L + L^T)/2`; ``divergence`` :math:`\operatorname{tr} D`
``shear_rate``         :math:`|\dot\gamma| = \sqrt2 |D|` (Frobenius norm)
``inertial_number``    :math:`I = \sqrt2 |D| d \sqrt{\rho_p / p}`, NaN where p <= 0
``friction``           :math:`\mu = |\tau|_J / p`, :math:`|\tau|_J = \sqrt{\tau_{ij}\tau_{ij}/2}`, NaN where p <= 0
``coaxiality``         θ between the principal directions of τ and D in (x, z)
                       (:func:`granflow.fields._tensors.coaxiality`)
=====================  ==============================================================

Regression (positions relative to the bin centre, sums centred by the bin means,
:math:`S_{xx} = \sum \hat x \hat x^T`, :math:`S_{vx} = \sum \hat v \hat x^T`):

- ``method="full"``: multivariate least squares :math:`L = S_{vx} S_{xx}^{-1}` over all three
  components of x (bins span y, so y is a regressor too). Unbiased for any positions.
  Standard error :math:`s_{L_{ij}} = \sqrt{RSS_i/(N-4)\,(S_{xx}^{-1})_{jj}}` with
  :math:`RSS_i = (S_{vv})_{ii} - \sum_j L_{ij} (S_{vx})_{ij}`. Needs N >= 4 points not on
  one plane (NaN otherwise: :math:`\det S_{xx} \le 10^{-10} (\operatorname{tr}S_{xx}/3)^3`), and
  N >= 5 for the standard error.
- ``method="componentwise"``: the reference's nine 1-D regressions
  :math:`L_{ij} = (S_{vx})_{ij}/(S_{xx})_{jj}`, :math:`S_{ij} = \sqrt{\sum(\hat v_i - L_{ij}\hat x_j)^2 /
  ((N-2) (S_{xx})_{jj})}`. Biased where the position components are correlated within a
  bin (the regressors are not orthogonal); NaN where :math:`(S_{xx})_{jj}` vanishes, stderr
  needs N >= 3.

NaN rules: ``velocity`` is NaN in empty bins; the regression fields are NaN where
``count < min_count`` (default 4) or the positions are degenerate; ``inertial_number`` is
NaN where p <= 0 or D is NaN, ``friction`` where p <= 0. An empty bin has zero density, packing
fraction and kinetic stress (no matter, no momentum flux); its contact stress is whatever
branch segments cross it. Residual sums of squares below zero by round-off are set to 0.

Absent moments make absent fields, with a sentence in ``ds.attrs["notes"]``: no
``moment_virial`` (no contacts stored) → no ``stress_contact`` and, because a kinetic-only
stress is not the stress of a dense flow, no ``stress``, ``pressure``, ``shear_stress``,
``inertial_number``, ``friction``, ``coaxiality`` either (``stress_kinetic`` stays).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import xarray as xr

__all__ = ["derive", "FIELD_ATTRS", "FIELD_NAMES"]

#: field -> (units, long_name)
FIELD_ATTRS: dict[str, tuple[str, str]] = {
    "count": ("1", "particle centres in the bin"),
    "density": ("kg m-3", "bulk density"),
    "packing_fraction": ("1", "packing fraction (exact sphere-bin overlap)"),
    "velocity": ("m s-1", "density-weighted mean velocity"),
    "stress_kinetic": ("Pa", "kinetic stress (tension positive)"),
    "stress_contact": ("Pa", "contact stress (tension positive)"),
    "stress": ("Pa", "total stress (tension positive)"),
    "pressure": ("Pa", "pressure -tr(stress)/3"),
    "shear_stress": ("Pa", "deviatoric stress tau = stress + p I"),
    "velocity_gradient": ("s-1", "velocity gradient L = dv_i/dx_j by regression"),
    "velocity_gradient_stderr": ("s-1", "standard error of the regression velocity gradient"),
    "strain_rate": ("s-1", "strain rate D = (L + L^T)/2"),
    "divergence": ("s-1", "velocity divergence tr D"),
    "shear_rate": ("s-1", "shear rate sqrt(2)|D|"),
    "inertial_number": ("1", "inertial number sqrt(2)|D| d sqrt(rho_p/p)"),
    "friction": ("1", "effective friction |tau|_J / p (Jop norm)"),
    "coaxiality": ("degree", "angle between principal directions of tau and D in (x, z)"),
}
FIELD_NAMES = tuple(FIELD_ATTRS)

_COMPONENTS = ["x", "y", "z"]
_DET_TOL = 1e-10   # relative det(Sxx) below which positions are taken as coplanar
_VAR_TOL = 1e-12   # centred second moment below this fraction of the raw one: no spread


def _trace(t: xr.DataArray) -> xr.DataArray:
    return t.isel(i=0, j=0, drop=True) + t.isel(i=1, j=1, drop=True) + t.isel(i=2, j=2, drop=True)


def _transpose(t: xr.DataArray) -> xr.DataArray:
    return t.rename({"i": "j", "j": "i"}).transpose(*t.dims)


def _outer(a: xr.DataArray, b: xr.DataArray) -> xr.DataArray:
    return a * b.rename({"i": "j"})


def _eye() -> xr.DataArray:
    return xr.DataArray(np.eye(3), dims=("i", "j"), coords={"i": _COMPONENTS, "j": _COMPONENTS})


def _adjugate_inverse(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of stacked 3x3 matrices by the adjugate (never raises) and the determinant."""
    c = np.empty_like(a)
    c[..., 0, 0] = a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1]
    c[..., 0, 1] = a[..., 0, 2] * a[..., 2, 1] - a[..., 0, 1] * a[..., 2, 2]
    c[..., 0, 2] = a[..., 0, 1] * a[..., 1, 2] - a[..., 0, 2] * a[..., 1, 1]
    c[..., 1, 0] = a[..., 1, 2] * a[..., 2, 0] - a[..., 1, 0] * a[..., 2, 2]
    c[..., 1, 1] = a[..., 0, 0] * a[..., 2, 2] - a[..., 0, 2] * a[..., 2, 0]
    c[..., 1, 2] = a[..., 0, 2] * a[..., 1, 0] - a[..., 0, 0] * a[..., 1, 2]
    c[..., 2, 0] = a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0]
    c[..., 2, 1] = a[..., 0, 1] * a[..., 2, 0] - a[..., 0, 0] * a[..., 2, 1]
    c[..., 2, 2] = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    det = a[..., 0, 0] * c[..., 0, 0] + a[..., 0, 1] * c[..., 1, 0] + a[..., 0, 2] * c[..., 2, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = c / det[..., None, None]
    return inv, det


def regression(n, s1, s2, u1, cvx, qvv, *, method: str = "full", min_count: int = 4):
    """Velocity gradient and its standard error from the regression moments (numpy).

    Plain stacked arrays: ``n`` (...), ``s1`` (..., 3), ``s2`` (..., 3, 3), ``u1`` (..., 3),
    ``cvx`` (..., 3, 3) = Σ v_i x̂_j, ``qvv`` (..., 3, 3). Returns ``(L, stderr)``, each
    (..., 3, 3), NaN where undefined (see the module notes). Never raises on degenerate
    input.
    """
    n = np.asarray(n, dtype=np.float64)
    s1, s2, u1, cvx, qvv = (np.asarray(a, dtype=np.float64) for a in (s1, s2, u1, cvx, qvv))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        nn = n[..., None, None]
        sxx = s2 - s1[..., :, None] * s1[..., None, :] / nn
        svx = cvx - u1[..., :, None] * s1[..., None, :] / nn
        svv = np.diagonal(qvv, axis1=-2, axis2=-1) - u1 * u1 / n[..., None]
        raw = np.diagonal(s2, axis1=-2, axis2=-1)
        sjj = np.diagonal(sxx, axis1=-2, axis2=-1)
        enough = n >= max(int(min_count), 1)
        if method == "full":
            inv, det = _adjugate_inverse(sxx)
            tr = sjj.sum(-1)
            ok = enough & (n >= 4) & (tr > _VAR_TOL * raw.sum(-1)) & (det > _DET_TOL * (tr / 3.0) ** 3)
            lg = np.einsum("...ik,...kj->...ij", svx, inv)
            rss = np.maximum(svv - np.einsum("...ij,...ij->...i", lg, svx), 0.0)
            dof = (n - 4.0)[..., None]
            s2res = np.where(dof > 0, rss / np.where(dof > 0, dof, 1.0), np.nan)
            se = np.sqrt(s2res[..., :, None] * np.diagonal(inv, axis1=-2, axis2=-1)[..., None, :])
            bad = ~ok[..., None, None]
            lg = np.where(bad, np.nan, lg)
            se = np.where(bad, np.nan, se)
        elif method == "componentwise":
            okj = enough[..., None] & (n[..., None] >= 2) & (sjj > _VAR_TOL * raw) & (sjj > 0)
            d = np.where(okj, sjj, np.nan)[..., None, :]
            lg = svx / d
            rss = np.maximum(svv[..., :, None] - lg * svx, 0.0)
            dof = (n - 2.0)[..., None, None]
            se = np.where(dof > 0, np.sqrt(rss / (np.where(dof > 0, dof, 1.0) * d)), np.nan)
            lg = np.where(np.isfinite(d), lg, np.nan)
        else:
            raise ValueError(
                f"derive: method must be 'full' or 'componentwise'; received {method!r}."
            )
    return lg, se


def _add_note(attrs: dict, text: str) -> None:
    notes = attrs.get("notes")
    if notes is None or (isinstance(notes, str) and not notes):
        attrs["notes"] = text
    elif isinstance(notes, str):
        if text not in notes:
            attrs["notes"] = notes + "\n" + text
    else:
        lst = list(np.atleast_1d(notes))
        if text not in lst:
            attrs["notes"] = lst + [text]


def _attr_number(ds: xr.Dataset, value, key: str) -> float | None:
    if value is None:
        value = ds.attrs.get(key)
    if value is None:
        return None
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"derive: {key} must be a positive number; received {value!r}.")
    return value


def derive(
    ds: xr.Dataset,
    *,
    bead_diameter: float | None = None,
    particle_density: float | None = None,
    method: Literal["full", "componentwise"] = "full",
    min_count: int = 4,
) -> xr.Dataset:
    """Continuum fields from the ``moment_*`` variables of a Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Moments from :func:`moments_to_dataset` (possibly pooled, with any leading dims:
        time, rpm, ...); numpy- or dask-backed (dask stays lazy).
    bead_diameter : float, optional
        Bead diameter d (m) of the inertial number; default ``ds.attrs["bead_diameter"]``.
    particle_density : float, optional
        Particle material density ρ_p (kg m-3); default ``ds.attrs["particle_density"]``.
        Without d and ρ_p the inertial number is absent (with a note).
    method : {"full", "componentwise"}
        Regression for the velocity gradient (see the module notes): full multivariate
        least squares (default, unbiased) or the reference's nine 1-D regressions.
    min_count : int
        Fewest particle samples (summed over pooled snapshots) for the regression fields;
        fewer give NaN. At least 4 are needed by the full method in any case.

    Returns
    -------
    xarray.Dataset
        The fields of DESIGN.md's contract (units and long_name on each), plus the
        ``moment_*`` variables (so :func:`pool` stays exact). ``attrs["notes"]`` says why
        any field is absent; ``attrs["fields_method"]`` and ``attrs["fields_min_count"]``
        record the choices.

    Examples
    --------
    >>> import numpy as np
    >>> from granflow.fields import Grid, frame_moments, moments_to_dataset
    >>> g = Grid(np.array([0.0, 1.0]), np.array([0.0, 1.0]), 1.0)
    >>> rng = np.random.default_rng(0)
    >>> x = rng.random((50, 3)); v = np.c_[2.0 * x[:, 2], 0 * x[:, :2]]
    >>> m = frame_moments(g, x, v, None, np.ones(50))
    >>> f = derive(moments_to_dataset([m], g, [0.0], [0]))
    >>> round(float(f.velocity_gradient.sel(i="x", j="z")[0, 0, 0]), 12)
    2.0
    """
    if not isinstance(ds, xr.Dataset):
        raise TypeError(f"derive: expected an xarray.Dataset of moment_* variables; received {type(ds).__name__}.")
    if method not in ("full", "componentwise"):
        raise ValueError(f"derive: method must be 'full' or 'componentwise'; received {method!r}.")
    min_count = int(min_count)
    have = {v[len("moment_"):] for v in ds.data_vars if v.startswith("moment_")}
    for need in ("count", "snapshots"):
        if need not in have:
            raise ValueError(
                f"derive: the Dataset has no moment_{need} variable (it has "
                f"{sorted('moment_' + h for h in have)}); build it with "
                "granflow.fields.moments_to_dataset."
            )
    if "bin_volume" not in ds.coords:
        raise ValueError("derive: the Dataset lacks the bin_volume coordinate (m3) on (x, z); build it with granflow.fields.moments_to_dataset.")
    d = _attr_number(ds, bead_diameter, "bead_diameter")
    rho_p = _attr_number(ds, particle_density, "particle_density")

    drop = [v for v in ds.data_vars if v in FIELD_ATTRS or v.endswith("_sem")]
    out = ds.drop_vars(drop)
    attrs = dict(ds.attrs)
    mo = {h: ds[f"moment_{h}"] for h in have}
    vol = ds["bin_volume"] * mo["snapshots"]
    f: dict[str, xr.DataArray] = {"count": mo["count"]}

    with np.errstate(divide="ignore", invalid="ignore"):
        if "mass" in have:
            f["density"] = mo["mass"] / vol
        else:
            _add_note(attrs, "density, velocity, stress_kinetic: absent, the file gives no particle masses.")
        if "volume" in have:
            f["packing_fraction"] = mo["volume"] / vol
        else:
            _add_note(attrs, "packing_fraction: absent, the file gives no particle radii.")
        if "momentum" in have:
            mass = mo["mass"]
            has = mass > 0
            f["velocity"] = (mo["momentum"] / mass.where(has)).transpose(*mo["momentum"].dims)
            mean_flux = _outer(mo["momentum"], mo["momentum"]) / mass.where(has)
            f["stress_kinetic"] = (-(mo["momentum_flux"] - mean_flux.fillna(0.0)) / vol).transpose(
                *mo["momentum_flux"].dims
            )
        elif "mass" in have:
            _add_note(attrs, "velocity, stress_kinetic, velocity_gradient: absent, the file gives no velocities.")
        if "virial" in have:
            f["stress_contact"] = -mo["virial"] / vol
            if "stress_kinetic" in f:
                f["stress"] = f["stress_kinetic"] + f["stress_contact"]
        else:
            _add_note(
                attrs,
                "stress_contact, stress, pressure, shear_stress, inertial_number, friction, "
                "coaxiality: absent, no contacts were stored (a kinetic-only stress would "
                "misstate the stress of a dense flow, so it is not substituted).",
            )
        if "virial" in have and "stress" not in f:
            _add_note(attrs, "stress and the fields from it: absent, the kinetic stress needs masses and velocities.")
        if "stress" in f:
            s = f["stress"]
            p = -_trace(s) / 3.0
            f["pressure"] = p
            f["shear_stress"] = (s + p * _eye()).transpose(*s.dims)

        if {"velocity", "velocity_position", "velocity_velocity"} <= have:
            lg, se = xr.apply_ufunc(
                regression,
                mo["count"], mo["position"], mo["position_position"], mo["velocity"],
                mo["velocity_position"], mo["velocity_velocity"],
                input_core_dims=[[], ["i"], ["i", "j"], ["i"], ["i", "j"], ["i", "j"]],
                output_core_dims=[["i", "j"], ["i", "j"]],
                kwargs={"method": method, "min_count": min_count},
                dask="parallelized",
                output_dtypes=[np.float64, np.float64],
            )
            order = mo["velocity_position"].dims
            f["velocity_gradient"] = lg.transpose(*order)
            f["velocity_gradient_stderr"] = se.transpose(*order)
            dd = (f["velocity_gradient"] + _transpose(f["velocity_gradient"])) / 2.0
            f["strain_rate"] = dd
            f["divergence"] = _trace(dd)
            f["shear_rate"] = np.sqrt(2.0 * (dd**2).sum(["i", "j"], skipna=False))
        if "pressure" in f:
            p = f["pressure"]
            pos = p > 0
            tau_j = np.sqrt((f["shear_stress"] ** 2).sum(["i", "j"], skipna=False) / 2.0)
            f["friction"] = (tau_j / p.where(pos)).where(pos)
        if "pressure" in f and "shear_rate" in f:
            if d is not None and rho_p is not None:
                f["inertial_number"] = (f["shear_rate"] * d * np.sqrt(rho_p / p.where(pos))).where(pos)
            else:
                _add_note(attrs, "inertial_number: absent, give bead_diameter and particle_density.")
            try:
                from ._tensors import coaxiality
            except ImportError:
                coaxiality = None
                _add_note(attrs, "coaxiality: absent, granflow.fields._tensors.coaxiality is not available.")
            if coaxiality is not None:
                f["coaxiality"] = coaxiality(f["shear_stress"], f["strain_rate"])

    for name, arr in f.items():
        units, long_name = FIELD_ATTRS[name]
        arr = arr.copy(deep=False)  # never alias the attrs of an input variable
        arr.attrs = {"units": units, "long_name": long_name}
        out[name] = arr
    order = [n for n in FIELD_ATTRS if n in out.data_vars] + [n for n in out.data_vars if n not in FIELD_ATTRS]
    out = out[order]
    attrs["fields_method"] = method
    attrs["fields_min_count"] = min_count
    if d is not None:
        attrs["bead_diameter"] = d
    if rho_p is not None:
        attrs["particle_density"] = rho_p
    out.attrs = attrs
    return out
