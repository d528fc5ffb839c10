"""The sense of coaxiality: θ is folded, the alignment cosine and the directed angle are not.

Oracles: closed forms for τ = -2D and τ = 2 R(30°) D R(30°)^T, and for random tensors an
independent numpy computation (``np.linalg.eigh`` of the (x, z) block, the einsum cosine).
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import granflow.laws as gl
from granflow.fields import alignment, coaxiality, colinearity, major_axis_angle, tensor_measures

AX = {"i": ["x", "y", "z"], "j": ["x", "y", "z"]}


def da(a, lead=()):
    return xr.DataArray(np.asarray(a, float), dims=tuple(lead) + ("i", "j"), coords=AX)


def rot_xz(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


D0 = np.array([[0.3, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, -0.3]])  # in-plane pure shear


def test_opposite_stress_is_folded_to_coaxial_but_anti_aligned():
    tau, D = da(-2 * D0), da(D0)
    assert float(coaxiality(tau, D)) == pytest.approx(
        0.0, abs=1e-12
    )  # the reference's θ, unchanged
    assert float(alignment(tau, D)) == pytest.approx(-1.0, abs=1e-12)
    assert abs(float(major_axis_angle(tau, D))) == pytest.approx(90.0, abs=1e-9)
    # paired by direction: tau's major value lies along D's minor direction
    np.testing.assert_allclose(colinearity(tau, D).values, [-2.0, -2.0], rtol=1e-12)
    np.testing.assert_allclose(colinearity(da(2 * D0), D).values, [2.0, 2.0], rtol=1e-12)


def test_rotated_by_30_degrees():
    R = rot_xz(30.0)
    tau, D = da(2 * R @ D0 @ R.T), da(D0)
    assert float(coaxiality(tau, D)) == pytest.approx(30.0, abs=1e-9)
    assert float(major_axis_angle(tau, D)) == pytest.approx(30.0, abs=1e-9)
    # tr(A R A R^T) = |A|^2 cos 2 beta for an in-plane pure shear A
    assert float(alignment(tau, D)) == pytest.approx(np.cos(np.radians(60.0)), abs=1e-12)
    # rotated by 60 deg: theta folds to 30 as well, but tau is now against D's axes
    tau60 = da(2 * rot_xz(60.0) @ D0 @ rot_xz(60.0).T)
    assert float(coaxiality(tau60, D)) == pytest.approx(30.0, abs=1e-9)
    assert float(alignment(tau60, D)) == pytest.approx(np.cos(np.radians(120.0)), abs=1e-12)


def _naive(tau, D):
    """eigh of each (x, z) block; the cosine by einsum; theta from the eigenvector angles."""
    t2 = 0.5 * (tau + np.swapaxes(tau, -1, -2))
    cos = np.einsum("...ij,...ij", t2, D) / (
        np.linalg.norm(t2, axis=(-2, -1)) * np.linalg.norm(D, axis=(-2, -1))
    )
    ang = []
    for T in (t2, D):
        blk = T[..., [0, 2]][..., [0, 2], :]
        _, v = np.linalg.eigh(blk)
        major = v[..., :, 1]  # eigh ascending: the last is the most tensile
        ang.append(np.arctan2(major[..., 1], major[..., 0]))
    psi = np.degrees(ang[0] - ang[1])
    psi = (psi + 90.0) % 180.0 - 90.0  # lines: period 180
    theta = np.minimum(np.abs(psi) % 90.0, 90.0 - np.abs(psi) % 90.0)
    return cos, psi, theta


def test_random_tensors_against_numpy():
    rng = np.random.default_rng(41)
    tau = rng.normal(size=(500, 3, 3))
    D = rng.normal(size=(500, 3, 3))
    D = 0.5 * (D + np.swapaxes(D, -1, -2))
    cos, psi, theta = _naive(tau, D)
    np.testing.assert_allclose(
        alignment(da(tau, ["b"]), da(D, ["b"])).values, cos, rtol=1e-12, atol=1e-14
    )
    np.testing.assert_allclose(coaxiality(da(tau, ["b"]), da(D, ["b"])).values, theta, atol=1e-8)
    got = major_axis_angle(da(tau, ["b"]), da(D, ["b"])).values
    # (-90, 90] against [-90, 90): compare as lines
    np.testing.assert_allclose(np.cos(np.radians(2 * got)), np.cos(np.radians(2 * psi)), atol=1e-9)
    np.testing.assert_allclose(np.sin(np.radians(2 * got)), np.sin(np.radians(2 * psi)), atol=1e-9)


def test_alignment_nan_rules_units_and_measures():
    tau = np.stack([D0, np.zeros((3, 3)), np.full((3, 3), np.nan)])
    a = alignment(da(tau, ["b"]), da(np.stack([D0, D0, D0]), ["b"]))
    assert a.values[0] == pytest.approx(1.0) and np.isnan(a.values[1]) and np.isnan(a.values[2])
    assert a.attrs["units"] == "1" and "tau:D" in a.attrs["long_name"] and a.name == "alignment"
    # scale-free: 1e-150 and 1e150 neither underflow nor overflow
    assert float(alignment(da(1e-150 * D0), da(1e150 * D0))) == pytest.approx(1.0)
    m = tensor_measures(da(-D0), da(D0))
    assert float(m["alignment"]) == pytest.approx(-1.0)


def test_fit_selection_keeps_only_bins_aligned_in_both_senses():
    """Half of the bins have tau = -(law): theta = 0 for them too, alignment -1."""
    rng = np.random.default_rng(44)
    n = 400
    I = 10.0 ** rng.uniform(-4, 0, n)
    mu = 0.3 + 1.2 * I
    sign = np.where(np.arange(n) % 2, -1.0, 1.0)
    D = np.broadcast_to(D0, (n, 3, 3))
    p = 1000.0
    tau = sign[:, None, None] * np.sqrt(2) * (mu * p)[:, None, None] * D / np.linalg.norm(D0)
    ds = xr.Dataset(
        {
            "inertial_number": ("b", I),
            "pressure": ("b", np.full(n, p)),
            "shear_stress": (("b", "i", "j"), tau),
            "strain_rate": (("b", "i", "j"), D),
            "friction": ("b", np.sqrt(np.sum(tau**2, axis=(1, 2)) / 2) / p),
            "coaxiality": ("b", coaxiality(da(tau, ["b"]), da(D, ["b"])).values),
        },
        coords=AX,
    )
    s = gl.select_samples(ds, max_coaxiality=10.0, inside_only=False, min_count=0)
    assert (
        s.sizes["sample"] == n // 2 and s.attrs["n_coaxial"] == n and s.attrs["n_aligned"] == n // 2
    )
    assert s.attrs["direction_checked"] == 1
    # the alignment field, where present, is used as it is
    ds["alignment"] = alignment(ds["shear_stress"], ds["strain_rate"])
    s2 = gl.select_samples(
        ds.drop_vars(["shear_stress", "strain_rate"]),
        max_coaxiality=10.0,
        inside_only=False,
        min_count=0,
    )
    assert s2.sizes["sample"] == n // 2
    fit = gl.fit_friction(ds, "linear", max_coaxiality=10.0, inside_only=False, min_count=0)
    np.testing.assert_allclose(fit["value"].values, [0.3, 1.2], rtol=1e-9)
    assert int(fit["n"]) == n // 2
