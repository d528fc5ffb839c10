"""Power-law scaling fits sqrt(Q*) = a (h/d)^m and the Table 7.1 / m-vs-rpm tables."""

from __future__ import annotations

import numpy as np
import pytest
from _drum_fields import drum
from scipy import stats

import granflow.features as feat
import granflow.plot as gp
from granflow.features import FeatureError


def test_exact_power_law_to_round_off():
    x = np.linspace(5, 25, 20)
    f = feat.fit_power_law(x, 0.4 * x**1.3)
    assert list(f.param.values) == ["a", "m"]
    np.testing.assert_allclose(f.value, [0.4, 1.3], rtol=1e-12)
    assert float(f.rmse) < 1e-12 and int(f.n) == 20
    np.testing.assert_allclose(f.ci_low, f.value, rtol=1e-9)


def test_interval_coverage_over_seeds():
    """With log-normal scatter the log-log least squares is the exact model, so the 95 %
    t interval must cover the true m (and a) in 95 % of seeds: over 400 seeds the
    coverage's standard deviation is 1.1 %, so [92 %, 98 %] is a +-2.7 sd band."""
    a_true, m_true = 0.5, 1.2
    hit_m = hit_a = 0
    nseed = 400
    for seed in range(nseed):
        rng = np.random.default_rng(seed)
        x = rng.uniform(5, 25, 15)
        y = a_true * x**m_true * np.exp(0.1 * rng.standard_normal(x.size))
        f = feat.fit_power_law(x, y)
        hit_m += f.ci_low.sel(param="m") <= m_true <= f.ci_high.sel(param="m")
        hit_a += f.ci_low.sel(param="a") <= a_true <= f.ci_high.sel(param="a")
    assert 0.92 <= hit_m / nseed <= 0.98
    assert 0.92 <= hit_a / nseed <= 0.98


def test_interval_matches_scipy_linregress():
    rng = np.random.default_rng(7)
    x = rng.uniform(3, 30, 25)
    y = 2.0 * x**0.9 * np.exp(0.2 * rng.standard_normal(x.size))
    f = feat.fit_power_law(x, y)
    r = stats.linregress(np.log(x), np.log(y))
    assert float(f.value.sel(param="m")) == pytest.approx(r.slope, rel=1e-12)
    assert float(f.stderr.sel(param="m")) == pytest.approx(r.stderr, rel=1e-10)
    assert float(f.value.sel(param="a")) == pytest.approx(np.exp(r.intercept), rel=1e-12)
    t = stats.t.ppf(0.975, x.size - 2)
    assert float(f.ci_high.sel(param="m")) == pytest.approx(r.slope + t * r.stderr, rel=1e-10)


def test_power_law_errors():
    with pytest.raises(FeatureError, match="need at least 3 points.*received 2 \\(of 4\\)"):
        feat.fit_power_law([1, 2, -1, np.nan], [1, 2, 3, 4])
    with pytest.raises(FeatureError, match="no spread in the thickness"):
        feat.fit_power_law([2, 2, 2, 2], [1, 2, 3, 4])
    with pytest.raises(FeatureError, match="velocity must be 'tangential' or 'total'"):
        feat.fit_scaling(feat.slices(drum()[0]), velocity="normal")
    with pytest.raises(FeatureError, match="expected a slices Dataset"):
        feat.fit_scaling("slices")


def test_fit_scaling_recovers_the_linear_law_of_the_synthetic_drum():
    """<v_t> = gdot h / 2 gives sqrt(Q*) = a (h/d)^1 with a = d sqrt(gdot / (2 d sqrt(g d)))
    (see _drum_fields); with r = 1 the slices resolve h to ~1 %, hence m within 0.03."""
    ds, tr = drum(ratio=1.0)
    f = feat.fit_scaling(feat.slices(ds, s=10, free=feat.free_surface(ds, method="packing")))
    d = tr.d
    a_true = d * np.sqrt(tr.gdot / (2 * d * np.sqrt(tr.g * d)))
    assert float(f.value.sel(param="m")) == pytest.approx(1.0, abs=0.03)
    assert float(f.value.sel(param="a")) == pytest.approx(a_true, rel=0.06)
    assert f.attrs["velocity"] == "tangential" and f.attrs["s"] == 10


def test_scaling_table_shape_and_rpm_invariance():
    """Every velocity of the synthetic drum scales with Omega and the geometry does not:
    per run, m is the same at every rpm and a grows as sqrt(rpm), exactly."""
    rpms = (14.0, 35.0, 63.0)
    runs = [drum(rpm=r)[0] for r in rpms]
    tab = feat.scaling_table(runs, s=(10, 40), per_run=True)
    assert tab.value.dims == ("normal_to", "velocity", "s", "rpm", "param")
    assert list(tab.s.values) == [10, 40] and list(tab.rpm.values) == list(rpms)
    m = tab.value.sel(param="m")
    np.testing.assert_allclose(m, m.isel(rpm=0).broadcast_like(m), rtol=1e-9)
    a = tab.value.sel(param="a")
    ratio = a / a.sel(rpm=35.0)
    np.testing.assert_allclose(
        ratio.transpose(..., "rpm"),
        np.broadcast_to(np.sqrt(np.array(rpms) / 35.0), ratio.shape),
        rtol=1e-9,
    )
    # the pooled table: same m as each run (identical geometry), n = 3 x 20 slices
    pooled = feat.scaling_table(runs, s=(10,), normal_to=("free",), velocity=("total",))
    assert int(pooled.n.squeeze()) == 60
    assert np.all(pooled.ci_low <= pooled.value) and np.all(pooled.value <= pooled.ci_high)
    # a Dataset with an rpm dim gives the same table as the list
    import xarray as xr

    stacked = xr.concat(runs, dim=xr.DataArray(list(rpms), dims="rpm", name="rpm"))
    again = feat.scaling_table(stacked, s=(10,), normal_to=("free",), velocity=("total",))
    np.testing.assert_allclose(again.value, pooled.value, rtol=1e-12)


def test_format_scaling_table_rows_carry_the_fitted_values():
    runs = [drum(rpm=r)[0] for r in (14.0, 35.0)]
    tab = feat.scaling_table(runs, s=(10, 20), normal_to=("free",), velocity=("tangential",))
    text = feat.format_scaling_table(tab)
    lines = text.splitlines()
    assert len(lines) == 2 + 2 + 1  # header, rule, two scenarios, footnote
    for line, sv in zip(lines[2:4], (10, 20)):
        row = tab.sel(normal_to="free", velocity="tangential", s=sv)
        m = float(row.value.sel(param="m"))
        hw = 0.5 * float(row.ci_high.sel(param="m") - row.ci_low.sel(param="m"))
        assert line.split()[:3] == ["free", "tangential", str(sv)]
        assert f"{m:.2f} ± {hw:.2f}" in line


def test_plot_scaling_draws_the_slices_and_the_law():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds, _ = drum()
    sl = feat.slices(ds)
    fit = feat.fit_scaling(sl)
    ax = gp.plot_scaling(sl, fit)
    pts, law = ax.get_lines()[0], ax.get_lines()[-1]
    np.testing.assert_allclose(pts.get_xdata(), sl.thickness / sl.attrs["bead_diameter"])
    np.testing.assert_allclose(pts.get_ydata(), np.sqrt(sl.flux))
    a, m = fit.value.values
    np.testing.assert_allclose(law.get_ydata(), a * law.get_xdata() ** m, rtol=1e-12)
    plt.close("all")
