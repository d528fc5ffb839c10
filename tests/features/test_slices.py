"""Slices through the flowing layer of the synthetic drum: thickness, velocity, Q*.

Truth (``_drum_fields``): normal to the plane free surface at u the layer is
``h(u) = k (sqrt(R^2 - u^2) - c)`` thick, ``<v_t> = gdot h / 2`` and
``Q* = gdot h^2 / (2 d sqrt(g d))``. With r = gdot/Omega = 1 there is no shear-rate jump at
the equilibrium surface and the binned field resolves it to a few hundredths of a bin, so
h and <v_t> come out within 3 % and 1 %; with r = 9 the equilibrium surface sits up to
0.6 bin low (see test_surfaces), which thickens h by that much and dilutes <v_t>
correspondingly, while their product, the flux, is nearly unchanged (the added strip
carries little flow).
"""

from __future__ import annotations

import numpy as np
import pytest
from _drum_fields import drum

import granflow.features as feat
from granflow.features import FeatureError

B = 2.5 * 0.003


@pytest.fixture(scope="module")
def smooth():
    ds, tr = drum(ratio=1.0)
    fs = feat.free_surface(ds, method="packing")
    return ds, tr, fs, feat.equilibrium_surface(ds, free=fs)


@pytest.fixture(scope="module")
def kinked():
    ds, tr = drum(ratio=9.0)
    fs = feat.free_surface(ds, method="packing")
    return ds, tr, fs, feat.equilibrium_surface(ds, free=fs)


def test_slices_normal_to_free_surface_as_built(smooth):
    ds, tr, fs, es = smooth
    sl = feat.slices(ds, s=10, n=20, normal_to="free", free=fs, equilibrium=es)
    assert sl.sizes["slice"] == 20 and sl.attrs["s"] == 10
    assert sl["flux"].attrs["units"] == "1" and sl["thickness"].attrs["units"] == "m"
    u, _ = tr.un(sl.x0.values, sl.z0.values)
    h = tr.thickness(u)
    np.testing.assert_allclose(sl.thickness, h, rtol=0.03)
    np.testing.assert_allclose(sl.velocity_tangential, tr.gdot * h / 2, rtol=0.01)
    np.testing.assert_allclose(sl.flux, tr.flux_star(u), rtol=0.04)
    assert np.all(sl.resolved)
    # speed >= |v_t| (the norm bounds the component), equal up to the weak normal flow
    assert np.all(sl.speed >= np.abs(sl.velocity_tangential) - 1e-12)
    assert np.all(sl.flux_total >= sl.flux - 1e-9)
    # the slices span the middle 80 % of the free surface, equally spaced
    np.testing.assert_allclose(sl.arc_fraction, np.linspace(0.1, 0.9, 20))
    # the free surface is a plane at the repose angle: local repose 30 deg everywhere, to
    # the iso-line's staircase (points within B/12, tangents over 4 B: < 2.4 deg at worst,
    # and unbiased on average)
    np.testing.assert_allclose(sl.repose_free, 30.0, atol=1.0)
    assert float(sl.repose_free.mean()) == pytest.approx(30.0, abs=0.15)


def test_local_repose_of_the_equilibrium_surface(smooth):
    ds, tr, fs, es = smooth
    sl = feat.slices(ds, s=20, normal_to="equilibrium", free=fs, equilibrium=es)
    u, _ = tr.un(sl.x0.values, sl.z0.values)
    np.testing.assert_allclose(sl.repose_equilibrium, tr.local_repose_eq(u), atol=1.0)
    np.testing.assert_allclose(sl.repose_free, 30.0, atol=1.0)


@pytest.mark.parametrize("normal_to", ["free", "equilibrium"])
def test_slices_agree_with_the_continuum_field(kinked, normal_to):
    """The line averages on the binned field equal those of the analytic velocity sampled
    directly along the same slices (an independent, bin-free computation): within 3 %,
    the bilinear interpolation error of a piecewise-linear field on 7.5 mm bins."""
    ds, tr, fs, es = kinked
    sl = feat.slices(ds, s=10, normal_to=normal_to, free=fs, equilibrium=es)
    a = (np.arange(400) + 0.5) / 400
    for q in range(sl.sizes["slice"]):
        x = sl.x0.values[q] + a * (sl.x1.values[q] - sl.x0.values[q])
        z = sl.z0.values[q] + a * (sl.z1.values[q] - sl.z0.values[q])
        vx, vz = tr.velocity(x, z)
        ok = np.isfinite(vx)
        vt = np.mean(vx[ok] * sl.tangent_x.values[q] + vz[ok] * sl.tangent_z.values[q])
        assert float(sl.velocity_tangential[q]) == pytest.approx(vt, rel=0.03)


def test_kinked_layer_thickness_and_flux(kinked):
    ds, tr, fs, es = kinked
    sl = feat.slices(ds, s=10, normal_to="free", free=fs, equilibrium=es)
    u, _ = tr.un(sl.x0.values, sl.z0.values)
    h = tr.thickness(u)
    assert np.all(np.abs(sl.thickness - h) < 0.6 * B)
    np.testing.assert_allclose(sl.flux, tr.flux_star(u), rtol=0.05)


def test_mirrored_drum_gives_the_same_slices():
    a, _ = drum()
    b, _ = drum(mirror=True)
    sa, sb = feat.slices(a), feat.slices(b)
    for v in (
        "thickness",
        "velocity_tangential",
        "flux",
        "flux_total",
        "repose_free",
        "repose_equilibrium",
    ):
        np.testing.assert_allclose(sa[v], sb[v], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sa.x0, -sb.x0, atol=1e-9)


def test_layer_thinner_than_min_thickness_is_unresolved(kinked):
    ds, tr, fs, es = kinked
    sl = feat.slices(ds, free=fs, equilibrium=es, min_thickness=1.0)
    assert not np.any(sl.resolved)
    assert np.all(np.isnan(sl.flux)) and np.all(np.isfinite(sl.thickness))
    with pytest.raises(FeatureError, match="only 0 of 20 slices are resolved"):
        feat.fit_scaling(sl)


def test_slice_arguments_are_checked(kinked):
    ds, _, fs, es = kinked
    with pytest.raises(FeatureError, match=r"s must be one of \(10, 20, 30, 40\).*received 15"):
        feat.slices(ds, s=15)
    with pytest.raises(FeatureError, match="normal_to must be 'free' or 'equilibrium'"):
        feat.slices(ds, normal_to="bulk", free=fs, equilibrium=es)
    with pytest.raises(FeatureError, match="n must be a positive number"):
        feat.slices(ds, n=0)
    with pytest.raises(FeatureError, match="free must be a surface Dataset"):
        feat.slices(ds, free=ds["bead_count"], equilibrium=es)


def test_layer_thinner_than_two_bins_is_unresolved():
    """gdot / Omega = 400: the layer is at most 6 mm thick, less than one 7.5 mm bin; the
    binned field cannot place its base (the interpolated zero of v is up to a bin deep),
    so every slice is unresolved and the scaling fit refuses, with the reason."""
    ds, tr = drum(ratio=400.0)
    assert tr.thickness(0.0) < B
    sl = feat.slices(ds, free=feat.free_surface(ds, method="packing"))
    assert not np.any(sl.resolved) and sl.attrs["min_thickness"] == pytest.approx(2 * B)
    assert np.all(sl.thickness < 2 * B)
    with pytest.raises(
        FeatureError,
        match=r"only 0 of 20 slices are resolved \(thicker than "
        r"min_thickness = 0.015 m",
    ):
        feat.fit_scaling(sl)


# ------------------------------------------------ the interpolation and ray helpers
def test_bilinear_is_exact_for_linear_fields_and_convex_near_gaps():
    from granflow.features._geometry import bilinear

    rng = np.random.default_rng(0)
    x = np.linspace(-1, 1, 9)
    z = np.linspace(0, 2, 7) ** 1.3  # non-uniform
    X, Z = np.meshgrid(x, z, indexing="ij")
    f = np.stack([1.5 + 2 * X - 3 * Z, -X + 0.5 * Z], axis=-1)
    px, pz = rng.uniform(-1, 1, 500), rng.uniform(z[0], z[-1], 500)
    got = bilinear(x, z, f, px, pz)
    np.testing.assert_allclose(got[:, 0], 1.5 + 2 * px - 3 * pz, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], -px + 0.5 * pz, atol=1e-12)
    assert np.all(np.isnan(bilinear(x, z, f, [1.01, 0.0], [1.0, -0.1])))
    # a missing corner: weighted mean of the finite ones where their weight is >= 1/2
    g = f[..., 0].copy()
    g[4, 3] = np.nan
    cx, cz = x[4], z[3]
    near = bilinear(x, z, g, cx + 0.1 * (x[5] - cx), cz + 0.1 * (z[4] - cz))  # weight 0.81 missing
    assert np.isnan(near)
    far = bilinear(x, z, g, cx + 0.9 * (x[5] - cx), cz + 0.9 * (z[4] - cz))
    corners = [g[5, 3], g[4, 4], g[5, 4]]
    assert min(corners) <= far <= max(corners)


def test_ray_polyline_against_the_analytic_crossing():
    from granflow.features._geometry import Polyline, ray_polyline

    line = Polyline(np.array([[-1.0, 1.0], [0.0, 0.5], [1.0, 0.0]]))  # z = 0.5 - x / 2
    o = np.array([[0.2, -1.0], [0.0, 2.0], [5.0, 5.0]])
    dvec = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0]])
    r, sig = ray_polyline(o, dvec, line)
    assert r[0] == pytest.approx(1.4) and r[1] == pytest.approx(1.5)
    assert np.isnan(r[2])  # misses
    assert sig[1] == pytest.approx(np.hypot(1.0, 0.5))  # the middle vertex
