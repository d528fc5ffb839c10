"""Plots of the law assessment: what is drawn is what was selected and fitted."""

from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from _law_data import law_dataset

import granflow.laws as gl
import granflow.plot as gp
from granflow.fields import colinearity

matplotlib.use("Agg")  # no window, whatever the default backend


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def ds():
    return law_dataset(0, nt=3, mu_noise=0.01, phi_noise=0.002, misalign_deg=30.0)


def _points(ax):
    return sum(len(c.get_offsets()) for c in ax.collections if hasattr(c, "get_offsets"))


@pytest.mark.parametrize("xscale", ["log", "linear"])
def test_friction_plot_draws_selected_bins_and_each_fitted_law(ds, xscale):
    ax = gp.plot_friction(ds, xscale=xscale, min_count=5)
    # one point per bin (its mean over the windows): the samples the fits use
    n = int(gl.select_samples(ds, min_count=5, samples="bin")["friction"].notnull().sum())
    assert _points(ax) == n == int(gl.fit_friction(ds, "linear", min_count=5)["n"])
    assert len(ax.get_lines()) == 3  # linear, jop, loglinear
    assert ax.get_xscale() == xscale and "μ" in ax.get_ylabel()
    # the drawn curve is the fitted law
    fit = gl.fit_friction(ds, "jop", min_count=5)
    line = [ln for ln in ax.get_lines() if "Jop" in ln.get_label()][0]
    np.testing.assert_allclose(line.get_ydata(), gl.evaluate(fit, line.get_xdata()), rtol=1e-12)
    assert isinstance(ax.figure, plt.Figure)


def test_packing_plot_with_given_fits_on_given_axes(ds):
    fig, ax = plt.subplots()
    fits = [gl.fit_packing(ds, "power"), gl.fit_packing(ds, "linear")]
    out = gp.plot_packing(ds, fits, ax=ax, max_coaxiality=10.0)
    assert out is ax and len(ax.get_lines()) == 2
    # the plot draws one point per bin, as the fit's default n counts bins (windows averaged)
    assert _points(ax) == int(gl.fit_packing(ds, "linear", max_coaxiality=10.0)["n"])


def test_coaxiality_vs_inertial(ds):
    ax = gp.plot_coaxiality_vs_inertial(ds)
    s = gl.select_samples(ds)
    assert _points(ax) == int((s["coaxiality"].notnull() & (s["inertial_number"] > 0)).sum())
    assert ax.get_ylim() == (0.0, 45.0)


def test_coaxiality_histograms_match_numpy(ds):
    runs = xr.concat([ds, law_dataset(1, misalign_deg=5.0)], dim="rpm").assign_coords(rpm=[7, 63])
    H = gp.coaxiality_histograms(runs, bins=20, min_count=0)
    assert H.dims == ("run", "theta") and list(H["run"].values) == [7, 63]
    edges = H.attrs["theta_edges"]
    np.testing.assert_allclose(np.diff(np.log(edges)), np.log(45.0 / 1e-2) / 20)
    for k, rpm in enumerate([7, 63]):
        r = runs.sel(rpm=rpm)
        v = r["coaxiality"].where(r["inside"]).values.ravel()
        h, _ = np.histogram(v[np.isfinite(v)], bins=edges)
        np.testing.assert_allclose(H.values[k], h / h.sum())
    np.testing.assert_allclose(H.sum("theta").values, 1.0)
    # a list of runs works the same
    H2 = gp.coaxiality_histograms([runs.sel(rpm=7), runs.sel(rpm=63)], bins=20)
    np.testing.assert_allclose(H2.values, H.values)
    ax = gp.plot_coaxiality_histograms(runs, bins=20)
    assert [t.get_text() for t in ax.get_yticklabels()] == ["7", "63"]
    with pytest.raises(ValueError, match=r"theta_range must satisfy 0 < low < high"):
        gp.coaxiality_histograms(runs, theta_range=(0.0, 45.0))


def test_colinearity_hexbin_counts_every_finite_bin(ds):
    ax = gp.plot_colinearity(ds, inside_only=False, gridsize=15)
    r = colinearity(ds["shear_stress"], ds["strain_rate"])
    n = int((r.sel(k=1).notnull() & r.sel(k=2).notnull()).sum())
    hb = ax.collections[0]
    assert int(hb.get_array().sum()) == n
    assert ax.get_xscale() == "log"  # all ratios positive here
    assert "Pa s" in ax.get_xlabel()
    with pytest.raises(TypeError, match=r"plot_colinearity: pass a Dataset"):
        gp.plot_colinearity(np.zeros(3))


def test_friction_plot_coloured_by_run(ds):
    sweep = xr.concat([ds, law_dataset(2, nt=3, mu_noise=0.01)], dim="rpm").assign_coords(
        rpm=[7, 63]
    )
    ax = gp.plot_friction(sweep, fits=None, color_by="rpm")
    sc = ax.collections[0]
    s = gl.select_samples(sweep, samples="bin")
    ok = s["friction"].notnull() & (s["inertial_number"] > 0)
    np.testing.assert_array_equal(np.asarray(sc.get_array()), s["rpm"].values[ok.values])
    assert len(ax.get_lines()) == 0
