"""granflow.plot: map quantities against independent numpy formulas, maps and panels.

The map quantities are checked against analytic tensors (a strain rate with a known
volumetric and deviatoric part) and against ``numpy.linalg.norm`` on the synthetic drum
Dataset of tests/_synthetic_fields.py; the drawn meshes must hold exactly the time-mean of
the field, blank where the contract says a bin is outside the drum.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from _synthetic_fields import drum_dataset, sweep_dataset
from matplotlib.colors import LogNorm
from matplotlib.patches import Circle

import granflow
import granflow.features
import granflow.fields
import granflow.laws
import granflow.plot as gp

matplotlib.use("Agg")  # no window, whatever the default backend


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def ds():
    return drum_dataset(n_time=3)


def _tensor_ds(D: np.ndarray) -> xr.Dataset:
    c = ["x", "y", "z"]
    return xr.Dataset(
        {"strain_rate": (("x", "z", "i", "j"), D, {"units": "s-1"})},
        coords={"x": [0.0], "z": [0.0], "i": c, "j": c},
    )


def test_compressibility_of_known_volumetric_and_deviatoric_parts():
    # D = a I + b S with S symmetric, traceless, |S| = 1: |D_vol| = sqrt(3)|a|, |D_dev| = |b|
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    S = A + A.T
    S -= np.trace(S) / 3 * np.eye(3)
    S /= np.linalg.norm(S)
    for a, b in [(0.3, 2.0), (-1e-4, 5.0), (2.0, 0.1)]:
        D = (a * np.eye(3) + b * S)[None, None]
        got = float(gp.quantity(_tensor_ds(D), "compressibility").squeeze())
        assert got == pytest.approx(np.sqrt(3) * abs(a) / b, rel=1e-12)


def test_compressibility_is_nan_for_a_purely_volumetric_or_zero_strain_rate():
    for D in (np.eye(3), np.zeros((3, 3))):
        got = gp.quantity(_tensor_ds(D[None, None]), "compressibility")
        assert np.isnan(got).all()


def test_compressibility_agrees_with_the_tensor_module(ds):
    # two independent implementations (this map quantity, granflow.fields.compressibility)
    mine = gp.quantity(ds, "compressibility").values
    theirs = granflow.fields.compressibility(ds.strain_rate).values
    np.testing.assert_array_equal(np.isfinite(mine), np.isfinite(theirs))
    np.testing.assert_allclose(mine, theirs, rtol=1e-12, equal_nan=True)


def test_every_figure_is_drawn_by_plot():
    # the law and feature figures are plot's own; laws names their new home
    for name in (
        "plot_friction",
        "plot_packing",
        "plot_coaxiality_vs_inertial",
        "coaxiality_histograms",
        "plot_coaxiality_histograms",
        "plot_colinearity",
        "plot_feature",
        "plot_features",
        "plot_scaling",
        "plot_settling",
    ):
        assert name in gp.__all__ and getattr(gp, name).__module__.startswith("granflow.plot.")
        assert not hasattr(granflow.features, name)
        with pytest.raises(AttributeError, match=f"moved to granflow.plot.{name}$"):
            getattr(granflow.laws, name)


def test_laws_and_features_import_no_plotting():
    code = (
        "import sys, granflow.laws, granflow.features; "
        "bad = [m for m in sys.modules if m.startswith(('matplotlib', 'granflow.plot'))]; "
        "assert not bad, bad"
    )
    root = str(pathlib.Path(granflow.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_norm_quantities_match_numpy(ds):
    speed = gp.quantity(ds, "speed")
    np.testing.assert_allclose(
        speed.values, np.linalg.norm(ds.velocity.values, axis=-1), equal_nan=True, rtol=1e-14
    )
    assert speed.attrs["units"] == "m s-1" and speed.attrs["long_name"] == "speed"
    for name, var in [
        ("stress_kinetic_norm", "stress_kinetic"),
        ("stress_contact_norm", "stress_contact"),
        ("shear_stress_norm", "shear_stress"),
        ("velocity_gradient_norm", "velocity_gradient"),
    ]:
        want = np.linalg.norm(ds[var].values, axis=(-2, -1))
        np.testing.assert_allclose(gp.quantity(ds, name).values, want, equal_nan=True, rtol=1e-14)
    rel = gp.quantity(ds, "velocity_gradient_relative_error").values
    want = np.linalg.norm(ds.velocity_gradient_stderr.values, axis=(-2, -1)) / np.linalg.norm(
        ds.velocity_gradient.values, axis=(-2, -1)
    )
    np.testing.assert_allclose(rel, want, equal_nan=True, rtol=1e-14)


def test_quantity_errors_name_what_is_missing(ds):
    with pytest.raises(KeyError, match=r"unknown map quantity 'spead': expected one of"):
        gp.quantity(ds, "spead")
    with pytest.raises(
        KeyError,
        match=r"quantity 'coaxiality' .* needs the Dataset "
        r"variable\(s\) 'coaxiality', which this Dataset lacks",
    ):
        gp.quantity(ds.drop_vars("coaxiality"), "coaxiality")


def test_map_draws_the_time_mean_blank_outside_the_drum(ds):
    ax = gp.map(ds.pressure, drum_radius=ds.attrs["drum_radius"])
    mesh = ax.collections[0]
    want = ds.pressure.where(ds.inside).mean("time").transpose("x", "z").values
    got = np.ma.filled(mesh.get_array().reshape(want.T.shape).astype(float), np.nan).T
    np.testing.assert_allclose(got, want, equal_nan=True, rtol=1e-14)
    assert np.isnan(got[~ds.inside.values]).all()  # crossing the wall: blank
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == 1 and circles[0].get_radius() == ds.attrs["drum_radius"]
    assert mesh.norm.vmin == pytest.approx(np.nanmin(want))
    assert mesh.norm.vmax == pytest.approx(np.nanmax(want))
    assert ax.figure.axes[-1].get_ylabel() == "pressure (Pa)"  # the colour bar: long_name (units)


def test_map_selects_a_frame_and_uses_log_scale_for_the_inertial_number(ds):
    ax = ds.granflow.map("inertial_number", time=1)
    mesh = ax.collections[0]
    assert isinstance(mesh.norm, LogNorm)
    want = ds.inertial_number.isel(time=1).where(ds.inside).values
    got = np.ma.filled(mesh.get_array().reshape(want.T.shape).astype(float), np.nan).T
    np.testing.assert_allclose(got, want, equal_nan=True)


def test_divergence_map_is_symmetric_about_zero(ds):
    mesh = ds.granflow.map("divergence").collections[0]
    assert mesh.norm.vmin == pytest.approx(-mesh.norm.vmax)


def test_alignment_map_is_the_cosine_of_tau_and_d_on_its_whole_range(ds):
    ds = ds.assign(alignment=granflow.fields.alignment(ds.shear_stress, ds.strain_rate))
    al = gp.quantity(ds, "alignment")
    # an independent formula: the Frobenius inner product over the two norms
    tau, D = ds.shear_stress.values, ds.strain_rate.values
    with np.errstate(invalid="ignore", divide="ignore"):
        want = np.einsum("...ij,...ij", tau, D) / (
            np.linalg.norm(tau, axis=(-2, -1)) * np.linalg.norm(D, axis=(-2, -1))
        )
    np.testing.assert_allclose(al.values, want, equal_nan=True, rtol=1e-12, atol=1e-14)
    assert al.attrs["units"] == "1" and "alignment" in al.attrs["long_name"]
    finite = al.values[np.isfinite(al.values)]
    assert finite.size and np.all(np.abs(finite) <= 1 + 1e-12)
    # the colour scale is the definition's [-1, 1], not the data's range, in maps and panels
    mesh = ds.granflow.map("alignment").collections[0]
    assert (mesh.norm.vmin, mesh.norm.vmax) == (-1.0, 1.0)
    sweep = sweep_dataset(rpms=(7, 35))
    sweep = sweep.assign(alignment=granflow.fields.alignment(sweep.shear_stress, sweep.strain_rate))
    fig = gp.panels(gp.quantity(sweep, "alignment"), "rpm")
    assert (fig.axes[0].collections[0].norm.vmin, fig.axes[0].collections[0].norm.vmax) == (
        -1.0,
        1.0,
    )
    assert gp.map(al, vmin=0.0).collections[0].norm.vmin == 0.0  # a given limit wins


def _points(ax) -> int:
    return sum(len(c.get_offsets()) for c in ax.collections if hasattr(c, "get_offsets"))


@pytest.mark.parametrize("family", ["friction", "packing"])
def test_law_scatter_draws_the_bins_that_were_fitted(ds, family):
    """One point per bin (its mean over the windows), as fit_friction and fit_packing fit."""
    assert ds.sizes["time"] > 1  # several windows: one bin per point, not one per window
    fitter = granflow.laws.fit_friction if family == "friction" else granflow.laws.fit_packing
    draw = gp.plot_friction if family == "friction" else gp.plot_packing
    law = "jop" if family == "friction" else "linear"
    fit = fitter(ds, law)
    assert fit.attrs["grouping"].startswith("bin:")
    ax = draw(ds, fits=fit)
    assert _points(ax) == int(fit["n"]) == int(fit["n_samples"])
    # the points are the bin means the fit saw: its own samples, in the same order
    offsets = np.concatenate([c.get_offsets() for c in ax.collections if hasattr(c, "get_offsets")])
    samples = granflow.laws.select_samples(ds, samples="bin")
    y = samples["friction" if family == "friction" else "packing_fraction"].values
    I = samples["inertial_number"].values
    ok = np.isfinite(y) & (I > 0)
    np.testing.assert_allclose(offsets[:, 0], I[ok], rtol=1e-12)
    np.testing.assert_allclose(offsets[:, 1], y[ok], rtol=1e-12)
    flat = draw(ds, fits=None, samples="flat")  # every window, on request
    assert _points(flat) == int(fitter(ds, law, samples="flat")["n"]) > int(fit["n"])
    with pytest.raises(ValueError, match=r"plot: samples must be 'bin' .* or 'flat'"):
        draw(ds, fits=None, samples="cluster")


def test_map_refuses_extra_dims_with_a_fix():
    sweep = sweep_dataset(rpms=(7, 35))
    with pytest.raises(ValueError, match=r"extra dims \['rpm'\]: select one entry"):
        gp.map(sweep.pressure)
    with pytest.raises(TypeError, match="map expects an xarray.DataArray"):
        gp.map(sweep)
    with pytest.raises(ValueError, match="time must be 'mean' or a frame index"):
        gp.map(sweep.pressure.sel(rpm=7), time="last")


def test_panels_share_one_colour_scale_over_all_speeds():
    rpms = (7, 14, 21, 28, 35, 42, 49, 56, 63)
    sweep = sweep_dataset(rpms=rpms)
    fig = sweep.granflow.panels("speed")
    panels = [ax for ax in fig.axes[:9]]
    assert fig.axes[9].get_ylabel() == "speed |v| (m s-1)"  # one shared colour bar
    assert len(fig.axes) == 10
    assert len(panels) == 9
    assert [ax.get_title() for ax in panels] == [f"{r} rpm" for r in rpms]
    speed = np.linalg.norm(sweep.velocity.values, axis=-1)  # rpm, time, x, z
    inside = sweep.inside.values
    with np.errstate(invalid="ignore"), pytest.warns(RuntimeWarning, match="Mean of empty"):
        mean = np.nanmean(np.where(inside, speed, np.nan), axis=1)  # empty bins: NaN
    norms = {(ax.collections[0].norm.vmin, ax.collections[0].norm.vmax) for ax in panels}
    assert len(norms) == 1
    vmin, vmax = norms.pop()
    assert vmin == pytest.approx(np.nanmin(mean)) and vmax == pytest.approx(np.nanmax(mean))


def test_panels_needs_the_dim():
    with pytest.raises(ValueError, match=r"panels lays out the dim 'rpm'"):
        gp.panels(drum_dataset().pressure)


def test_read_observables_and_series(tmp_path):
    import h5py

    path = tmp_path / "obs.h5"
    t = np.linspace(0.0, 1.0, 11)
    head = 0.02 - 0.01 * np.exp(-t / 0.2)
    com = np.column_stack([0 * t, 0.012 + 0 * t, -0.03 + 0.005 * t])
    with h5py.File(path, "w") as f:
        for name, value, unit in [
            ("head", head, "m"),
            ("shoulder", head - 0.005, "m"),
            ("centre_of_mass", com, "m"),
        ]:
            g = f.create_group(f"observables/{name}")
            g["step"] = np.arange(11) * 100
            g["time"] = t
            g["value"] = value
            g["value"].attrs["unit"] = unit
        f.create_group("parameters").attrs["drum_rpm"] = 35.0
    obs = gp.read_observables(path)
    np.testing.assert_array_equal(obs["head"].values, head)
    assert obs.centre_of_mass.dims == ("time", "i") and obs.attrs["drum_rpm"] == 35.0
    ax = gp.series(obs)
    lines = ax.get_lines()
    assert len(lines) == 3
    np.testing.assert_array_equal(lines[2].get_ydata(), com[:, 2])  # z of the centre of mass
    with pytest.raises(KeyError, match="no /observables group"):
        with h5py.File(tmp_path / "empty.h5", "w"):
            pass
        gp.read_observables(tmp_path / "empty.h5")


def test_accessor_blanks_empty_bins(ds):
    # sums over no particle give p = 0 in an empty bin: no material, so no map value
    zero_filled = ds.assign(pressure=ds.pressure.fillna(0.0).assign_attrs(ds.pressure.attrs))
    empty = (ds["bead_count"] == 0).all("time").values & ds.inside.values
    assert empty.any()
    raw = gp.map(zero_filled.pressure).collections[0].get_array()
    shown = zero_filled.granflow.map("pressure").collections[0].get_array()
    shape = (ds.sizes["z"], ds.sizes["x"])
    raw = np.ma.filled(raw.reshape(shape).astype(float), np.nan).T
    shown = np.ma.filled(shown.reshape(shape).astype(float), np.nan).T
    assert (raw[empty] == 0).all() and np.isnan(shown[empty]).all()
    occupied = ~empty & ds.inside.values
    np.testing.assert_allclose(shown[occupied], raw[occupied])
