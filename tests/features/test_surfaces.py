"""Free and equilibrium surfaces, head and toe, centre of circulation on the synthetic drum.

The drum of ``_drum_fields`` has a plane free surface and an elliptic equilibrium surface
known in closed form. Tolerances are in units of the bin side ``B`` and justified by the
resolution of a binned field:

* occupied-bin free surface: the centres of the top occupied bins lie within half a bin of
  the surface (0.55 B, the 0.05 for the min_count occupancy threshold);
* packing iso-line: for a sharp surface the crossing interpolated between bin centres is
  within B/12 of it; B/8 allows for the columns cut obliquely;
* equilibrium surface: where the shear rate jumps from Omega to gdot = r Omega across the
  surface, linear interpolation between the bin centres either side puts the zero of the
  velocity up to ``B (f - f/(f + r(1-f)))`` off, at most 0.5 B for r = 9, plus the bin
  average of the straddling bin (0.6 B); without the jump (r = 1) the field is linear
  across it and only bin averaging of the curved surface remains (0.1 B in the middle
  80 %, 0.3 bin at the ends where the layer thins into the masked wall bins).
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from _drum_fields import drum, empty_drum, static_drum

import granflow.features as feat
import granflow.plot as gp
from granflow.features import FeatureError

B = 2.5 * 0.003  # bin side of the fixture (m)


@pytest.fixture(scope="module")
def kinked():
    return drum(ratio=9.0)


@pytest.fixture(scope="module")
def smooth():
    return drum(ratio=1.0)


def _n_err(tr, surf, raw=False):
    x = surf["x_raw" if raw else "x"].values
    z = surf["z_raw" if raw else "z"].values
    u, n = tr.un(x, z)
    return u, n


def test_free_surface_occupied_within_half_a_bin(kinked):
    ds, tr = kinked
    fs = feat.free_surface(ds, method="occupied")
    assert fs.attrs["feature"] == "free_surface" and fs["x"].attrs["units"] == "m"
    u, n = _n_err(tr, fs)
    err = n + tr.c  # distance above the plane free surface n = -c
    assert fs.sizes["point"] > 20
    assert np.max(np.abs(err)) < 0.55 * B
    assert abs(np.mean(err)) < 0.25 * B
    # it spans the drum from wall to wall (within two bins of the wall ends)
    half_chord = np.sqrt(tr.R**2 - tr.c**2)
    assert u.min() < -half_chord + 2.5 * B and u.max() > half_chord - 2.5 * B


def test_free_surface_packing_isoline_within_b_over_8(kinked):
    ds, tr = kinked
    fs = feat.free_surface(ds, method="packing")
    assert fs.attrs["level"] == pytest.approx(0.3, rel=1e-9)  # half the bulk phi0 = 0.6
    _, n = _n_err(tr, fs)
    assert np.max(np.abs(n + tr.c)) < B / 8


def test_head_and_toe_on_the_right_sides():
    for mirror in (False, True):
        ds, tr = drum(mirror=mirror)
        ht = feat.head_and_toe(feat.free_surface(ds, method="packing"))
        head, toe = ht.sel(point="head"), ht.sel(point="toe")
        # the free surface meets the wall at u = -/+ sqrt(R^2 - c^2), n = -c
        hx, hz = tr.xz(-np.sqrt(tr.R**2 - tr.c**2), -tr.c)
        sign = -1 if mirror else 1
        assert np.sign(float(head.x)) == np.sign(sign * hx)
        assert float(head.z) > float(toe.z)
        assert hz - 3 * B < float(head.z) <= hz + B / 8


def test_equilibrium_surface_as_built_without_shear_jump(smooth):
    ds, tr = smooth
    es = feat.equilibrium_surface(ds)
    for raw in (False, True):
        u, n = _n_err(tr, es, raw=raw)
        err = np.abs(n - tr.n_eq(u))
        # in the middle 80 %; near head and toe the layer thins into the masked wall bins
        # and the curvature of the surface within a bin shows (bounded by half a bin)
        assert np.max(err[5:-5]) < 0.1 * B
        assert np.max(err) < 0.3 * B
    assert 40 <= es.sizes["point"] <= 50  # lines whose minimum is the data's edge are left out
    assert np.all(es["speed"].values >= 0)


def test_equilibrium_surface_within_the_interpolation_bound(kinked):
    ds, tr = kinked
    es = feat.equilibrium_surface(ds, n=30, smooth=3)
    u, n = _n_err(tr, es, raw=True)
    err = n - tr.n_eq(u)
    assert np.max(np.abs(err)) < 0.6 * B
    # the bias has the sign the analysis predicts: towards the slower (rising) side
    assert np.mean(err) < 0


def test_equilibrium_surface_lies_below_the_free_surface(kinked):
    ds, tr = kinked
    fs = feat.free_surface(ds)
    es = feat.equilibrium_surface(ds, free=fs)
    # at the x of every equilibrium point, the free surface is higher
    order = np.argsort(fs.x.values)
    zf = np.interp(es.x.values, fs.x.values[order], fs.z.values[order])
    assert np.all(zf > es.z.values)


def test_surfaces_mirror_with_the_drum():
    a, _ = drum()
    b, _ = drum(mirror=True)
    for f in (
        lambda d: feat.free_surface(d),
        lambda d: feat.free_surface(d, method="packing"),
        lambda d: feat.equilibrium_surface(d),
    ):
        sa, sb = f(a), f(b)
        np.testing.assert_allclose(sa.x.values, -sb.x.values, atol=1e-9)
        np.testing.assert_allclose(sa.z.values, sb.z.values, atol=1e-9)


def test_noisy_field_over_time_still_within_bounds():
    ds, tr = drum(ratio=9.0, noise=0.01, n_time=4, seed=3)
    es = feat.equilibrium_surface(ds)
    u, n = tr.un(es.x.values, es.z.values)
    assert np.max(np.abs(n - tr.n_eq(u))) < 0.75 * B


def test_centre_of_circulation_is_the_stationary_point(kinked, smooth):
    for ds, tr in (smooth, kinked):
        cc = feat.centre_of_circulation(ds)
        assert cc.attrs["method"] == "zero"
        cx, cz = tr.centre
        assert np.hypot(float(cc.x) - cx, float(cc.z) - cz) < 0.6 * B
        assert float(cc.speed) == 0.0
        # inside the bed: below the free surface, inside the drum
        _, n = tr.un(float(cc.x), float(cc.z))
        assert n < -tr.c and np.hypot(float(cc.x), float(cc.z)) < tr.R


def test_empty_bed_is_a_clear_error():
    ds = empty_drum()
    with pytest.raises(FeatureError, match="no occupied bins"):
        feat.free_surface(ds)
    with pytest.raises(FeatureError, match="the bed is empty"):
        feat.equilibrium_surface(ds)


def test_static_bed_has_no_equilibrium_surface():
    ds = static_drum()
    feat.free_surface(ds)  # a static bed still has a free surface
    with pytest.raises(FeatureError, match=r"the bed is static \(largest bin speed 0 m/s"):
        feat.equilibrium_surface(ds)


def test_bad_inputs_are_named():
    ds, _ = drum()
    with pytest.raises(FeatureError, match="method must be 'occupied' or 'packing'"):
        feat.free_surface(ds, method="delaunay")
    with pytest.raises(FeatureError, match="n must be at least 3 lines"):
        feat.equilibrium_surface(ds, n=2)
    with pytest.raises(FeatureError, match="smooth must be an odd positive"):
        feat.free_surface(ds, smooth=4)
    with pytest.raises(FeatureError, match="no attribute 'drum_radius'.*pass drum_radius"):
        feat.free_surface(ds.drop_attrs())
    two = xr.concat([ds, ds], dim="rpm")
    with pytest.raises(FeatureError, match=r"extra dimension\(s\) \['rpm'\].*ds.sel\(rpm=...\)"):
        feat.free_surface(two)
    with pytest.raises(FeatureError, match="lacks the variable.*'velocity'"):
        feat.equilibrium_surface(ds.drop_vars("velocity"))
    with pytest.raises(FeatureError, match="no 'packing_fraction'.*use method='occupied'"):
        feat.free_surface(ds.drop_vars("packing_fraction"), method="packing")
    with pytest.raises(FeatureError, match="expected an xarray.Dataset"):
        feat.free_surface(ds["bead_count"])


def test_tiny_bed_fails_clearly():
    ds, _ = drum()
    few = ds.copy()
    cnt = np.zeros_like(ds["bead_count"].values)
    cnt[0, 20, 5] = 50.0
    cnt[0, 21, 5] = 50.0
    few["bead_count"] = (ds["bead_count"].dims, cnt)
    with pytest.raises(FeatureError, match="only 2 occupied bin"):
        feat.free_surface(few)


def test_plot_features_draws_the_surfaces(kinked):
    import matplotlib

    matplotlib.use("Agg")
    ds, _ = kinked
    fs = feat.free_surface(ds)
    es = feat.equilibrium_surface(ds, free=fs)
    cc = feat.centre_of_circulation(ds, equilibrium=es)
    ax = gp.plot_features(
        ds, fs, es, feat.head_and_toe(fs), cc, feat.slices(ds, free=fs, equilibrium=es)
    )
    drawn = [ln for ln in ax.get_lines() if ln.get_label() == "free surface"]
    assert len(drawn) == 1
    np.testing.assert_array_equal(drawn[0].get_xdata(), fs.x.values)
    with pytest.raises(FeatureError, match="unknown feature"):
        gp.plot_feature(xr.Dataset(), ax=ax)
    import matplotlib.pyplot as plt

    plt.close("all")


# ---------------------------------------------------------------- a real drum run
REPOSE_RANGE = (20.0, 40.0)
REPOSE_WHY = """A rolling bed of glass beads (bead friction 0.5) settles no flatter than its
quasi-static friction angle, atan(mu_1) = 20.9 deg for glass (Jop et al. 2005), and at a
Froude number w^2 R / g ~ 0.04 (35 rpm, 30 mm radius) it rolls rather than cataracts,
which keeps the mean slope well below 40 deg (the thesis's own rolling runs, Figure 7.9,
lie between these)."""


def _check_drum_features(ds):
    """Both surfaces exist and do not cross, the centre of circulation is inside the bed,
    the dynamic repose angle is plausible (REPOSE_WHY)."""
    fs = feat.free_surface(ds)
    es = feat.equilibrium_surface(ds, free=fs)
    assert fs.sizes["point"] >= 5 and es.sizes["point"] >= 10
    order = np.argsort(fs.x.values)
    xf, zf = fs.x.values[order], fs.z.values[order]
    inside = (es.x.values >= xf[0]) & (es.x.values <= xf[-1])
    assert inside.sum() >= 0.8 * es.sizes["point"]
    assert np.all(np.interp(es.x.values[inside], xf, zf) > es.z.values[inside])
    R = ds.attrs["drum_radius"]
    assert np.all(np.hypot(es.x, es.z) < R)
    cc = feat.centre_of_circulation(ds, equilibrium=es)
    cx, cz = float(cc.x), float(cc.z)
    assert np.hypot(cx, cz) < R
    assert cz < np.interp(cx, xf, zf)  # below the free surface
    count = ds["bead_count"].mean("time") if "time" in ds["bead_count"].dims else ds["bead_count"]
    assert float(count.sel(x=cx, z=cz, method="nearest")) >= 1.0  # in an occupied bin
    rep = feat.dynamic_repose(es)
    assert REPOSE_RANGE[0] < float(rep.repose) < REPOSE_RANGE[1], REPOSE_WHY
    return fs, es, cc, rep


def test_drum_feature_checks_on_the_noisy_synthetic_drum():
    ds, _ = drum(noise=0.02, n_time=3, seed=5, drum_radius=0.03, bin_size=1.0)
    _check_drum_features(ds)


@pytest.mark.slow
def test_real_granflow_drum_run_at_35_rpm(tmp_path):
    """A 60 mm drum of ~590 glass beads at 35 rpm, 0.8 s simulated with softened contacts
    (tc = 0.4 ms, dt = 8 us: ~20 s of CPU; rolling flow depends on friction, not on the
    contact stiffness), analysed from the steady state the detector proposes."""
    import granflow as gf

    glass = gf.Material(
        density=2500,
        friction=0.5,
        restitution_normal=0.56,
        restitution_tangential=0.46,
        contact_duration=4e-4,
    )
    steel = gf.Material(
        density=7800,
        friction=0.95,
        restitution_normal=0.46,
        restitution_tangential=0.46,
        contact_duration=4e-4,
    )
    scene = gf.Scene.drum(
        rpm=35,
        drum_diameter=0.06,
        drum_length=0.012,
        fill=0.4,
        seed=0,
        material=glass,
        drum_material=steel,
    )
    path = tmp_path / "drum35.h5"
    gf.simulate(scene, path, duration=0.8, snapshot_every=1250, progress=False, threads=1)
    series = feat.settling(path)
    assert series.attrs["source"] == "observables"
    np.testing.assert_allclose(
        series["head"], feat.settling(path, source="frames")["head"], rtol=1e-12
    )
    steady = feat.steady_state(series)
    first = int(steady.first_frame)
    half = series.sizes["time"] // 2
    # the bed's height and centre of mass settle within the first half of the run; the
    # departure shoulder of ~590 beads fluctuates more, and may only be accepted at the
    # start of the detector's reference tail (half + 1): trajectories that differ by
    # round-off (a kernel change) give 12 - 41 for seeds 0 - 2
    settled = steady.series_first_frame.sel(series=["head", "centre_of_mass_x", "centre_of_mass_z"])
    assert int(settled.max()) < half
    assert first <= half + 1
    ds = gf.open(path, bin_size=1.0, frames=slice(first, None))
    ds = ds[["bead_count", "density", "packing_fraction", "velocity"]].load()
    fs, es, cc, rep = _check_drum_features(ds)
    sl = feat.slices(ds, free=fs, equilibrium=es)
    assert np.sum(sl.resolved) >= 10 and np.all(sl.flux.where(sl.resolved) > 0)
    rf = feat.rising_flux(ds, free=fs, equilibrium=es, centre=cc)
    assert float(rf.rising_flux) > 0 and float(rf.falling_flux) > 0


@pytest.mark.slow
def test_scaled_reference_drum_at_35_rpm(tmp_path):
    """The scaled drum of the reference (150 mm, ~7300 beads of 3 mm, Table 3.1 materials,
    default contacts) at 35 rpm, 0.8 s simulated as `make demo` does (~2 min on 2 cores),
    analysed over its last 0.4 s: the checks of issue 5 on the scene itself. Froude number
    w^2 R / g = 0.10: still rolling, so REPOSE_WHY's range holds (measured: ~31.5 deg)."""
    import granflow as gf

    path = tmp_path / "scaled35.h5"
    gf.simulate(
        gf.Scene.drum(rpm=35, seed=0), path, duration=0.8, snapshot_every=4000, progress=False
    )
    ds = gf.open(path, bin_size=2.5)
    ds = ds[["bead_count", "density", "packing_fraction", "velocity"]].sel(time=slice(0.4, None))
    fs, es, cc, rep = _check_drum_features(ds.load())
    sl = feat.slices(ds, free=fs, equilibrium=es)
    assert np.sum(sl.resolved) >= 10  # a thin layer at the ends is marked, not measured
    assert np.all(sl.flux.where(sl.resolved, drop=True) > 0)


def test_the_flow_features_refuse_a_drum_above_froude_1():
    """Issue 12 item 4: above Froude 1 the bed has no flowing layer (docs/stability.rst)."""
    ok, _ = drum(rpm=70)  # Froude 0.82 in the 0.3 m synthetic drum
    feat.free_surface(ok)
    fast, _ = drum(rpm=100)  # Froude 1.68
    with pytest.raises(FeatureError, match=r"Froude number .* 1.68 .* below 77.\d+ rpm"):
        feat.free_surface(fast)
    with pytest.raises(FeatureError, match=r"slices: the drum's Froude number"):
        feat.slices(fast)
