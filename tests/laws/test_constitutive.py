"""The constitutive prediction tau_pred = sqrt2 mu(I) p D/|D| and its misfit."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from _law_data import FRICTION_TRUE, law_dataset

import granflow.laws as gl
from granflow.fields import coaxiality


@pytest.mark.parametrize("law", list(FRICTION_TRUE))
def test_prediction_reproduces_tau_built_from_the_law(law):
    """Issue test 3: exact data -> exact prediction (rounding only, 1e-12 relative)."""
    ds = law_dataset(0, friction_law=law)
    # law_dataset builds tau along the full D (its yy part makes tr D != 0): compare with
    # the full-D prediction
    pred = gl.predict_shear_stress(ds, law, params=FRICTION_TRUE[law], deviatoric=False)
    np.testing.assert_allclose(
        pred.values, ds["shear_stress"].values, rtol=1e-12, atol=1e-12 * 2000
    )
    assert pred.dims == ds["strain_rate"].dims and pred.attrs["units"] == "Pa"
    mis = gl.constitutive_misfit(ds, law, params=FRICTION_TRUE[law], deviatoric=False)
    assert float(mis["relative_misfit"].max()) < 1e-12
    assert float(np.abs(mis["friction_residual"]).max()) < 1e-12
    assert float(mis["direction_misfit"].max()) < 1e-4  # arccos near 1: sqrt(eps) in degrees


def test_prediction_from_a_fit_reproduces_tau():
    ds = law_dataset(1, friction_law="jop", nt=4)
    fit = gl.fit_friction(ds, "jop", min_count=0, inside_only=False)
    pred = gl.predict_shear_stress(ds, fit, deviatoric=False)
    np.testing.assert_allclose(pred.values, ds["shear_stress"].values, rtol=1e-7)
    # the same with mu in the Frobenius norm: the factor follows the fit's norm
    fitf = gl.fit_friction(ds, "jop", norm="frobenius", min_count=0, inside_only=False)
    np.testing.assert_allclose(
        gl.predict_shear_stress(ds, fitf, deviatoric=False).values,
        ds["shear_stress"].values,
        rtol=1e-7,
    )


def test_misfit_of_misaligned_stress_is_analytic():
    """tau = R(beta) tau_law R(beta)^T for a pure shear: |tau - tau_pred|/|tau| = 2 sin(beta)
    and the angle between them as 9-vectors is 2 beta (tr(A R A R^T) = |A|^2 cos 2beta)."""
    ds = law_dataset(2, friction_law="linear", misalign_deg=40.0)
    beta = np.radians(ds["coaxiality"].values)
    mis = gl.constitutive_misfit(ds, "linear", params=FRICTION_TRUE["linear"], deviatoric=False)
    # D has a small yy part (<= 5 % of |D|), so D is not exactly a pure in-plane shear:
    # the analytic answer holds to that order
    np.testing.assert_allclose(mis["relative_misfit"].values, 2 * np.sin(beta), atol=2e-3)
    np.testing.assert_allclose(mis["direction_misfit"].values, np.degrees(2 * beta), atol=0.2)
    # and the coaxiality of the synthetic data is the applied rotation
    th = coaxiality(ds["shear_stress"], ds["strain_rate"])
    np.testing.assert_allclose(th.values, np.degrees(beta), atol=1e-8)
    # friction depends on the norm only: rotation leaves it at the law
    assert float(np.abs(mis["friction_residual"]).max()) < 1e-12


def test_deviatoric_prediction_uses_D_dev():
    ds = law_dataset(3, friction_law="linear", compressible=0.3)
    D = ds["strain_rate"]
    tr = sum(D.sel(i=a, j=a) for a in "xyz")
    eye = xr.DataArray(np.eye(3), dims=("i", "j"), coords={"i": list("xyz"), "j": list("xyz")})
    Ddev = D - tr.drop_vars(["i", "j"]) * eye / 3
    pred = gl.predict_shear_stress(ds, "linear", params=FRICTION_TRUE["linear"], deviatoric=True)
    mu = gl.evaluate("linear", ds["inertial_number"], FRICTION_TRUE["linear"])
    expect = np.sqrt(2) * mu * ds["pressure"] * Ddev / np.sqrt((Ddev**2).sum(("i", "j")))
    np.testing.assert_allclose(pred.values, expect.transpose(*pred.dims).values, rtol=1e-12)
    full = gl.predict_shear_stress(ds, "linear", params=FRICTION_TRUE["linear"], deviatoric=False)
    assert not np.allclose(full.values, pred.values)
    # the deviatoric prediction is the default
    default = gl.predict_shear_stress(ds, "linear", params=FRICTION_TRUE["linear"])
    np.testing.assert_array_equal(default.values, pred.values)
    assert default.attrs["deviatoric"] == 1


def test_undefined_bins_are_nan():
    ds = law_dataset(4, nt=1, nx=2, nz=2)
    ds["strain_rate"][0, 0, 0] = 0.0  # no deformation: D/|D| undefined
    ds["pressure"][0, 0, 1] = -5.0  # tension: mu undefined
    pred = gl.predict_shear_stress(ds, "jop", params=FRICTION_TRUE["jop"])
    assert np.isnan(pred[0, 0, 0]).all() and np.isnan(pred[0, 0, 1]).all()
    assert np.isfinite(pred[0, 1]).all()


def test_errors():
    ds = law_dataset(0, nt=1, nx=2, nz=2)
    with pytest.raises(ValueError, match=r"ds lacks \['strain_rate'\].*granflow.open"):
        gl.predict_shear_stress(ds.drop_vars("strain_rate"), "jop", params=FRICTION_TRUE["jop"])
    with pytest.raises(ValueError, match=r"a law name with params="):
        gl.predict_shear_stress(ds, "jop")
    fitp = gl.fit_law("linear", np.linspace(0.01, 1, 10), np.linspace(0.6, 0.5, 10), kind="packing")
    with pytest.raises(ValueError, match=r"must be a friction-law fit.*got kind 'packing'"):
        gl.predict_shear_stress(ds, fitp)
    with pytest.raises(ValueError, match=r"ds lacks \['shear_stress'\]"):
        gl.constitutive_misfit(ds.drop_vars("shear_stress"), "jop", params=FRICTION_TRUE["jop"])


def test_in_plane_misfit_ignores_out_of_plane_components():
    ds = law_dataset(5, friction_law="linear", nt=1)
    # add an out-of-plane normal-stress difference the law cannot produce
    extra = xr.zeros_like(ds["shear_stress"])
    extra.loc[dict(i="y", j="y")] = 0.2 * ds["pressure"]
    bumped = ds.assign(shear_stress=ds["shear_stress"] + extra)
    kw = {"params": FRICTION_TRUE["linear"], "deviatoric": False}  # tau built along the full D
    full = gl.constitutive_misfit(bumped, "linear", **kw)
    inplane = gl.constitutive_misfit(bumped, "linear", plane="xz", **kw)
    # D has a small yy part, so tau_pred_yy != 0: the in-plane misfit is exactly zero only
    # in the (x, z) block, where tau was built from the law
    assert float(inplane["relative_misfit"].max()) < 1e-12
    np.testing.assert_allclose(full["misfit"].values, 0.2 * ds["pressure"].values, rtol=1e-10)
    with pytest.raises(ValueError, match=r"plane must be None .* or 'xz'; got 'xy'"):
        gl.constitutive_misfit(ds, "linear", params=FRICTION_TRUE["linear"], plane="xy")


def _tensor_ds(tau, D, p=100.0, I=0.1):
    ax = {"i": list("xyz"), "j": list("xyz")}
    return xr.Dataset(
        {
            "shear_stress": (("i", "j"), np.asarray(tau, float), {"units": "Pa"}),
            "strain_rate": (("i", "j"), np.asarray(D, float), {"units": "s-1"}),
            "pressure": ((), p, {"units": "Pa"}),
            "inertial_number": ((), I, {"units": "1"}),
        },
        coords=ax,
    )


def test_relative_misfit_is_2_for_opposite_and_sqrt2_for_orthogonal_tensors():
    """The docstring's numbers: |tau - tau_pred| / |tau| for |tau_pred| = |tau|."""
    params = {"mu_min": 0.4, "b": 0.0}  # mu = 0.4 everywhere
    D = np.diag([1.0, 0.0, -1.0])  # traceless: the default (deviatoric) leaves it as it is
    tau_law = np.sqrt(2) * 0.4 * 100.0 * D / np.linalg.norm(D)
    rot45 = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]) / np.sqrt(
        2
    )  # D rotated 45 deg
    tau_orth = np.linalg.norm(tau_law) * rot45
    cases = [(tau_law, 0.0, 0.0), (-tau_law, 2.0, 180.0), (tau_orth, np.sqrt(2), 90.0)]
    for tau, rel, ang in cases:
        mis = gl.constitutive_misfit(_tensor_ds(tau, D), "linear", params=params)
        np.testing.assert_allclose(float(mis["relative_misfit"]), rel, atol=1e-12)
        np.testing.assert_allclose(float(mis["direction_misfit"]), ang, atol=1e-5)


def test_deviatoric_default_has_no_misfit_floor_for_a_compressible_flow():
    """A traceless tau from the law and a dilating D: the full-D prediction misses by
    |D_vol|/|D| (to first order) whatever the law; the default deviatoric one matches."""
    params = {"mu_min": 0.4, "b": 0.0}
    D = np.diag([1.0, 0.0, -1.0]) + 0.3 * np.eye(3)
    Ddev = D - np.trace(D) / 3 * np.eye(3)
    tau = np.sqrt(2) * 0.4 * 100.0 * Ddev / np.linalg.norm(Ddev)  # traceless, as measured
    ds = _tensor_ds(tau, D)
    assert float(gl.constitutive_misfit(ds, "linear", params=params)["relative_misfit"]) < 1e-12
    full = float(
        gl.constitutive_misfit(ds, "linear", params=params, deviatoric=False)["relative_misfit"]
    )
    vol = abs(np.trace(D)) / np.sqrt(3) / np.linalg.norm(D)
    assert 0.9 * vol < full < 1.1 * vol
