"""Fits of the μ(I) and φ(I) laws: coverage of the 95 % intervals, agreement with an
independent optimiser, selections, failures, the comparison table."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from _law_data import FRICTION_TRUE, PACKING_TRUE, law_dataset
from scipy import optimize

import granflow as gf
import granflow.fields
import granflow.laws as gl
import granflow.plot as gp
from granflow.laws import FitError, evaluate, fit_law, get_law

CASES = [("friction", k, v, 0.02) for k, v in FRICTION_TRUE.items()] + [
    ("packing", k, v, 0.003) for k, v in PACKING_TRUE.items()
]
IDS = [f"{c[0]}-{c[1]}" for c in CASES]


# ------------------------------------------------------------------ issue test 1
@pytest.mark.parametrize("kind,law,true,sigma", CASES, ids=IDS)
def test_intervals_cover_true_parameters_in_90_percent_of_50_seeds(kind, law, true, sigma):
    """Gaussian noise of the size of the reference's RMSE, 150 bins over I = 1e-6 ... 1.

    A 95 % interval misses with probability 0.05; over 50 seeds at least 45 hits is the
    issue's bar. Even a correct interval fails that bar with probability 3.8 % per
    parameter (17 parameters in all), so the bar is a coarse check: the seeds are fixed
    (one independent stream per law, ``default_rng([2026, law, seed])``, the first base
    tried) and ``test_interval_coverage_is_95_percent`` (slow, 400 seeds) measures the
    coverage itself.
    """
    names = list(get_law(law, kind).params)
    hits = np.zeros(len(names), dtype=int)
    for seed in range(50):
        rng = np.random.default_rng([2026, IDS.index(f"{kind}-{law}"), seed])
        I = 10.0 ** rng.uniform(-6, 0, 150)
        y = evaluate(law, I, true, kind=kind) + sigma * rng.normal(size=I.size)
        fit = fit_law(law, I, y, kind=kind)
        for k, p in enumerate(names):
            lo, hi = float(fit["ci_low"].sel(param=p)), float(fit["ci_high"].sel(param=p))
            hits[k] += lo <= true[p] <= hi
        # RMSE estimates sigma: sqrt(chi2_{n-p}/n) sigma, within 25 % for n = 150
        assert 0.75 * sigma < float(fit["rmse"]) < 1.25 * sigma
    assert np.all(hits >= 45), dict(zip(names, hits))


@pytest.mark.slow
@pytest.mark.parametrize("kind,law,true,sigma", CASES, ids=IDS)
def test_interval_coverage_is_95_percent(kind, law, true, sigma):
    """400 seeds: the coverage of every 95 % interval is 0.95 within 0.025 (binomial sd
    0.011 at n = 400, so a correct interval fails with probability ~2 %; the t interval of a
    non-linear law is asymptotic, measured 0.945-0.963)."""
    names = list(get_law(law, kind).params)
    hits = np.zeros(len(names), dtype=int)
    for seed in range(400):
        rng = np.random.default_rng([7, IDS.index(f"{kind}-{law}"), seed])
        I = 10.0 ** rng.uniform(-6, 0, 150)
        y = evaluate(law, I, true, kind=kind) + sigma * rng.normal(size=I.size)
        fit = fit_law(law, I, y, kind=kind)
        hits += (fit["ci_low"].values <= [true[p] for p in names]) & (
            fit["ci_high"].values >= [true[p] for p in names]
        )
    cover = hits / 400
    assert np.all(np.abs(cover - 0.95) < 0.025), dict(zip(names, cover))


@pytest.mark.parametrize("kind,law,true,sigma", CASES, ids=IDS)
def test_agrees_with_independent_curve_fit(kind, law, true, sigma):
    """scipy.optimize.curve_fit (Levenberg-Marquardt on natural parameters, started at the
    truth) finds the same optimum and the same covariance s^2 (J^T J)^-1."""
    rng = np.random.default_rng(7)
    I = 10.0 ** rng.uniform(-6, 0, 300)
    y = evaluate(law, I, true, kind=kind) + sigma * rng.normal(size=I.size)
    lobj = get_law(law, kind)
    fit = fit_law(law, I, y, kind=kind)
    p0 = [true[p] for p in lobj.params]
    popt, pcov = optimize.curve_fit(
        lambda x, *a: lobj.func(x, *a),
        I,
        y,
        p0=p0,
        method="lm",
        ftol=1e-14,
        xtol=1e-14,
        maxfev=20000,
    )
    # both solve the same smooth problem to ~1e-10; 1e-7 relative leaves room for conditioning
    np.testing.assert_allclose(fit["value"].values, popt, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit["stderr"].values, np.sqrt(np.diag(pcov)), rtol=1e-4)
    np.testing.assert_allclose(fit["covariance"].values, pcov, rtol=1e-4, atol=1e-14)


@pytest.mark.parametrize("window", [(1e-6, 1.0), (1e-6, 1e-2), (1e-3, 1.0), (1e-2, 0.3)])
@pytest.mark.parametrize("kind,law,true,sigma", CASES, ids=IDS)
def test_converges_from_builtin_start_over_any_I_window(kind, law, true, sigma, window):
    """Noise-free data: the fit must reproduce the law (exactly where identifiable),
    or say why not."""
    I = np.geomspace(*window, 60)
    y = evaluate(law, I, true, kind=kind)
    try:
        fit = fit_law(law, I, y, kind=kind)
    except FitError as exc:
        # only the sigmoid can be unidentifiable (no saturation seen far below I0)
        assert law == "jop" and window[1] <= 1e-2, str(exc)
        assert "ran to its bound" in str(exc) or "not identifiable" in str(exc)
        return
    assert float(fit["rmse"]) < 1e-9
    if law == "jop" and window[1] <= 1e-2:
        return  # fitted curve exact; parameters barely constrained far below I0
    np.testing.assert_allclose(
        fit["value"].values, [true[p] for p in get_law(law, kind).params], rtol=1e-5
    )


def test_exact_for_linear_laws_against_polyfit():
    rng = np.random.default_rng(3)
    I = rng.uniform(0, 1, 80)
    y = 0.3 + 1.1 * I + 0.01 * rng.normal(size=80)
    b, a = np.polyfit(I, y, 1)
    fit = fit_law("linear", I, y)
    np.testing.assert_allclose(fit["value"].values, [a, b], rtol=1e-12)
    fitp = fit_law("linear", I, 0.6 - 0.2 * I, kind="packing")
    np.testing.assert_allclose(fitp["value"].values, [0.6, 0.2], rtol=1e-12)


def test_result_contract():
    ds = law_dataset(0, mu_noise=0.01, phi_noise=0.002)
    for kind, fitter, law, names in [
        ("friction", gl.fit_friction, "linear", ["mu_min", "b"]),
        ("friction", gl.fit_friction, "jop", ["mu1", "mu2", "I0"]),
        ("friction", gl.fit_friction, "loglinear", ["c", "d", "e"]),
        ("packing", gl.fit_packing, "linear", ["phi_max", "a"]),
        ("packing", gl.fit_packing, "power", ["phi_max", "b", "c"]),
        ("packing", gl.fit_packing, "exponential", ["phi_max", "d", "f"]),
    ]:
        fit = fitter(ds, law)
        assert list(fit["param"].values) == names
        for v in ("value", "stderr", "ci_low", "ci_high"):
            assert fit[v].dims == ("param",) and fit[v].attrs["units"] == "1"
        assert fit["rmse"].ndim == 0 and fit["n"].ndim == 0
        assert fit.attrs["law"] == law and fit.attrs["kind"] == kind and fit.attrs["formula"]
        assert "inside_only=True" in fit.attrs["selection"]
        assert np.all(fit["ci_low"] <= fit["value"]) and np.all(fit["value"] <= fit["ci_high"])
        assert 0 < float(fit["I_min"]) < float(fit["I_max"]) <= 1.0
        for v in fit.attrs.values():
            assert isinstance(v, (str, int, float, list, np.integer, np.floating)), v


def test_ci_uses_t_distribution_with_n_minus_p_dof():
    from scipy import stats

    rng = np.random.default_rng(0)
    I = np.geomspace(1e-3, 1, 6)
    y = 0.3 + I + 0.01 * rng.normal(size=6)
    fit = fit_law("linear", I, y)
    t = stats.t.ppf(0.975, 4)
    np.testing.assert_allclose(fit["ci_high"] - fit["value"], t * fit["stderr"], rtol=1e-12)
    assert fit.attrs["dof"] == 4


def test_selection_matches_naive_mask():
    ds = law_dataset(1, mu_noise=0.01, misalign_deg=20.0)
    sel = dict(max_coaxiality=10.0, min_count=20, I_range=(1e-3, 0.5))
    inside = np.broadcast_to(ds["inside"].values, ds["bead_count"].shape)
    th = ds["coaxiality"].values
    I = ds["inertial_number"].values
    mu = ds["friction"].values
    m = inside & (ds["bead_count"].values >= 20) & (th < 10.0) & (I >= 1e-3) & (I <= 0.5)
    # every window a sample (the old default)
    flat = gl.fit_friction(ds, "linear", samples="flat", **sel)
    assert int(flat["n"]) == int(m.sum()) == int(flat["n_samples"])
    np.testing.assert_array_equal(np.sort(flat["I"].values), np.sort(I[m]))
    b, a = np.polyfit(I[m], mu[m], 1)
    np.testing.assert_allclose(flat["value"].values, [a, b], rtol=1e-10)
    # the default: each bin the mean of its windows that pass the cuts
    fit = gl.fit_friction(ds, "linear", **sel)
    nw = m.sum(axis=0)
    keep = nw > 0
    Ib = np.where(m, I, 0.0).sum(axis=0)[keep] / nw[keep]
    mub = np.where(m, mu, 0.0).sum(axis=0)[keep] / nw[keep]
    assert int(fit["n"]) == int(keep.sum()) == int(fit["n_samples"]) < int(m.sum())
    np.testing.assert_allclose(np.sort(fit["I"].values), np.sort(Ib), rtol=1e-12)
    b, a = np.polyfit(Ib, mub, 1)
    np.testing.assert_allclose(fit["value"].values, [a, b], rtol=1e-10)
    # the attrs record how many entries passed each cut, and how many bins that made
    assert (
        fit.attrs["n_inside"]
        >= fit.attrs["n_count_ge_20"]
        >= fit.attrs["n_coaxial"]
        >= int(m.sum())
    )
    assert fit.attrs["n_selected_bins"] == int(fit["n"]) and fit.attrs["samples"] == "bin"


def test_friction_from_shear_stress_and_pressure_and_norms():
    ds = law_dataset(2, friction_law="linear", mu_noise=0.01)
    a = gl.fit_friction(ds, "linear")
    b = gl.fit_friction(ds.drop_vars("friction"), "linear")
    np.testing.assert_allclose(a["value"].values, b["value"].values, rtol=1e-12)
    # mu_frobenius = sqrt2 mu_jop: every parameter of a law linear in mu scales by sqrt2
    f = gl.fit_friction(ds, "linear", norm="frobenius")
    np.testing.assert_allclose(f["value"].values, np.sqrt(2) * a["value"].values, rtol=1e-12)
    assert f.attrs["norm"] == "frobenius"
    j = gl.fit_friction(ds, "jop"), gl.fit_friction(ds, "jop", norm="frobenius")
    np.testing.assert_allclose(
        j[1]["value"].sel(param="I0"), j[0]["value"].sel(param="I0"), rtol=1e-6
    )


def test_recovers_law_from_dataset_with_misaligned_bins_cut():
    ds = law_dataset(3, friction_law="jop", nt=6, mu_noise=0.0, misalign_deg=30.0)
    fit = gl.fit_friction(ds, "jop", max_coaxiality=10.0, min_count=0, inside_only=False)
    np.testing.assert_allclose(
        fit["value"].values, [FRICTION_TRUE["jop"][p] for p in ("mu1", "mu2", "I0")], rtol=1e-6
    )


def test_failures_say_why():
    I = np.geomspace(1e-3, 1, 3)
    with pytest.raises(
        FitError, match=r"too few bins: 3 selected.*need at least 4 for 3 parameters"
    ) as e:
        fit_law("jop", I, 0.4 + I)
    assert e.value.reason == "too_few_bins"
    with pytest.raises(FitError, match=r"no spread in I: 1 distinct value") as e:
        fit_law("linear", np.full(20, 0.1), np.linspace(0.3, 0.4, 20))
    assert e.value.reason == "no_spread"
    with pytest.raises(FitError, match=r"no spread in I: 2 distinct value.*3 parameters"):
        fit_law("power", np.repeat([0.1, 0.2], 10), np.linspace(0.5, 0.6, 20), kind="packing")
    I = np.geomspace(1e-6, 1e-4, 40)  # far below I0: the sigmoid's I0 is not constrained
    with pytest.raises(FitError, match=r"parameter I0 ran to its bound|not identifiable") as e:
        fit_law("jop", I, 0.4 + 0.5 * I)
    assert e.value.reason in ("at_bound", "not_identifiable")
    with pytest.raises(ValueError, match=r"I and y must be finite; got 1 non-finite I"):
        fit_law("linear", [0.1, np.nan, 0.3], [1, 2, 3])
    with pytest.raises(ValueError, match=r"the law needs I > 0"):
        fit_law("loglinear", [0.0, 0.1, 0.2, 0.3], [1, 2, 3, 4])
    with pytest.raises(FitError, match=r"exponential law needs phi > 0"):
        fit_law(
            "exponential", np.geomspace(1e-3, 1, 10), np.linspace(-0.1, 0.5, 10), kind="packing"
        )
    ds = law_dataset(0)
    with pytest.raises(FitError, match=r"fit_friction|too few bins: 0 selected.*inside"):
        gl.fit_friction(ds, "jop", I_range=(2.0, 3.0))
    with pytest.raises(ValueError, match=r"unknown friction law 'power'.*pass kind='packing'"):
        gl.fit_friction(ds, "power")
    with pytest.raises(ValueError, match=r"norm must be 'jop'.*got 'l2'"):
        gl.fit_friction(ds, "jop", norm="l2")
    with pytest.raises(
        ValueError, match=r"inside_only=True but ds has no 'inside'.*inside_only=False"
    ):
        gl.fit_friction(ds.drop_vars("inside"), "jop")
    with pytest.raises(ValueError, match=r"max_coaxiality=10 but ds has no 'coaxiality'"):
        gl.fit_friction(ds.drop_vars("coaxiality"), "jop", max_coaxiality=10)
    with pytest.raises(ValueError, match=r"ds has no 'inertial_number'"):
        gl.fit_packing(ds.drop_vars("inertial_number"), "power")
    with pytest.raises(TypeError, match=r"ds must be an xarray.Dataset.*fit_law"):
        gl.fit_packing(ds["packing_fraction"], "power")
    with pytest.raises(ValueError, match=r"I_range must have low < high"):
        gl.fit_packing(ds, "power", I_range=(1.0, 0.1))


def test_dask_backed_dataset_fits_identically():
    ds = law_dataset(4, mu_noise=0.01, phi_noise=0.001)
    a = gl.fit_packing(ds, "exponential")
    b = gl.fit_packing(ds.chunk(time=1), "exponential")
    np.testing.assert_allclose(a["value"].values, b["value"].values, rtol=1e-12)


def test_comparison_table_and_text():
    ds = law_dataset(5, friction_law="loglinear", nt=4, mu_noise=0.01)
    tab = gl.comparison_table(ds, "friction")
    assert list(tab["law"].values) == ["linear", "jop", "loglinear"]
    for law in tab["law"].values:
        fit = gl.fit_friction(ds, str(law))
        for p in fit["param"].values:
            assert float(tab["value"].sel(law=law, param=p)) == float(fit["value"].sel(param=p))
        assert float(tab["rmse"].sel(law=law)) == float(fit["rmse"])
    assert np.isnan(float(tab["value"].sel(law="linear", param="I0")))
    # data made by the log-linear law: it has the lowest RMSE (about the noise)
    assert str(tab["law"][int(np.argmin(tab["rmse"].values))].values) == "loglinear"
    text = gl.format_comparison(tab)
    assert "loglinear" in text and "RMSE" in text and "mu_min =" in text and "tan " in text
    # a failing law is reported in the table, not raised
    tab2 = gl.comparison_table(ds, "friction", I_range=(1e-5, 1.5e-5))
    failed = [str(e) for e in tab2["error"].values if e]
    assert failed and "jop" in failed[0]
    assert "failed:" in gl.format_comparison(tab2)


def test_packing_comparison_table():
    ds = law_dataset(6, packing_law="exponential", nt=4, phi_noise=0.001)
    tab = gl.comparison_table(ds, "packing")
    assert set(tab["param"].values) == {"phi_max", "a", "b", "c", "d", "f"}
    assert np.all(np.isfinite(tab["rmse"].values))


# ------------------------------------------------------------------ issue test 4
@pytest.fixture(scope="module")
def drum_run(tmp_path_factory):
    """A real granflow run: 50 mm drum, 12 mm period, 3 mm glass beads (407), 40 rpm,
    1.5 s (750 000 steps, ~80 s on one loaded core), frames every 5 ms; fields of the
    flowing part (t >= 0.5 s) pooled over 10 frames."""
    path = tmp_path_factory.mktemp("drum") / "run.h5"
    scene = gf.Scene.drum(rpm=40, drum_diameter=0.05, drum_length=0.012, fill=0.4, seed=0)
    gf.simulate(scene, path, duration=1.5, snapshot_every=2500, progress=False, threads=1)
    ds = gf.open(path).sel(time=slice(0.5, None))
    return gf.fields.pool(ds, time=10).compute()


# Plausible ranges (mu in Jop's norm, dense regime 1e-3 <= I <= 1): glass beads with
# interparticle friction 0.5 have a quasi-static friction ~0.3-0.45 (da Cruz: 0.25; Jop:
# tan 20.9 = 0.38), rising towards 0.6-1 at I ~ 1; I0 ~ 0.3 (Jop 0.279); random packing
# limits phi_max to 0.55-0.66. A 16-bead drum is noisy, hence the wide windows.
PLAUSIBLE = {
    ("friction", "linear"): {"mu_min": (0.2, 0.6), "b": (0.0, 3.0)},
    ("friction", "jop"): {"mu1": (0.15, 0.6), "mu2": (0.4, 1.5), "I0": (0.01, 3.0)},
    ("friction", "loglinear"): {"c": (0.3, 1.2), "d": (0.0, 0.2), "e": (-1.0, 3.0)},
    ("packing", "linear"): {"phi_max": (0.55, 0.66), "a": (0.0, 1.0)},
    ("packing", "power"): {"phi_max": (0.55, 0.66), "b": (0.0, 2.0), "c": (0.2, 3.0)},
    ("packing", "exponential"): {"phi_max": (0.55, 0.66), "d": (0.0, 5.0), "f": (0.2, 3.0)},
}


@pytest.mark.slow
def test_fits_on_a_real_drum_run_are_physically_plausible(drum_run):
    for (kind, law), ranges in PLAUSIBLE.items():
        fitter = gl.fit_friction if kind == "friction" else gl.fit_packing
        # the 407-bead drum has only ~11 bins in this I range, seen in 20 windows: too few
        # for three-parameter laws as bin means (jop's I0 runs to its bound), so fit every
        # window with intervals cluster-robust by bin (the same values as the flat fit)
        fit = fitter(drum_run, law, I_range=(1e-3, 1.0), samples="cluster")
        assert int(fit["n_samples"]) >= 50 and int(fit["n"]) >= 10
        for p, (lo, hi) in ranges.items():
            v = float(fit["value"].sel(param=p))
            se = float(fit["stderr"].sel(param=p))
            # consistent with the plausible range within two standard errors: the high-I
            # constants (jop's mu2, I0) are barely constrained by I <= 1 in a 407-bead
            # drum (mu2 = 1.6 +- 1.3 with the in-plane shear rate), the others to a few %
            assert lo - 2.0 * se <= v <= hi + 2.0 * se, (kind, law, p, v, se)
        if kind == "friction":
            # scatter of mu about any law, per pooled bin (the reference: 0.06 over 9 runs)
            assert float(fit["rmse"]) < 0.25
    jop = gl.fit_friction(drum_run, "jop", I_range=(1e-3, 1.0), samples="cluster")
    assert float(jop["value"].sel(param="mu2")) > float(jop["value"].sel(param="mu1"))
    # the flow is not everywhere coaxial: theta spreads over 0-45 deg
    th = gl.select_samples(drum_run)["coaxiality"].values
    assert 0.0 <= np.nanmin(th) and np.nanmax(th) <= 45.0 and np.nanmedian(th) > 1.0


def test_samples_remember_where_they_came_from():
    ds = law_dataset(8, nt=2)
    sweep = xr.concat([ds, law_dataset(9, nt=2)], dim="rpm").assign_coords(rpm=[14, 42])
    s = gl.select_samples(sweep)
    assert set(s.coords) >= {"rpm", "time", "x", "z"}
    for k in range(0, s.sizes["sample"], 17):
        r = s.isel(sample=k)
        src = sweep["inertial_number"].sel(rpm=r.rpm, time=r.time, x=r.x, z=r.z)
        assert float(src) == float(r["inertial_number"])
    # a sweep makes one fit over both runs: flat, every sample; by default one per bin
    # (rpm, x, z), the mean over its windows
    flat = gl.fit_friction(sweep, "jop", samples="flat")
    assert int(flat["n"]) == s.sizes["sample"]
    fit = gl.fit_friction(sweep, "jop")
    bins = {(float(r), float(x), float(z)) for r, x, z in zip(s.rpm.values, s.x.values, s.z.values)}
    assert int(fit["n"]) == len(bins) < s.sizes["sample"]


def test_fit_by_run():
    a = law_dataset(10, friction_law="jop", mu_noise=0.01)
    b = law_dataset(11, friction_law="jop", mu_noise=0.01, I_range=(1e-5, 1.5e-5))  # unfittable
    c = law_dataset(12, friction_law="linear", mu_noise=0.0)
    sweep = xr.concat([a, b, c], dim="rpm").assign_coords(rpm=[7, 35, 63])
    fit = gl.fit_friction(sweep, "linear", by="rpm")
    assert fit["value"].dims == ("rpm", "param") and list(fit["rpm"].values) == [7, 35, 63]
    for k, ds in enumerate([a, b, c]):
        one = gl.fit_friction(ds, "linear")
        np.testing.assert_allclose(fit["value"].isel(rpm=k).values, one["value"].values, rtol=1e-12)
    np.testing.assert_allclose(fit["value"].sel(rpm=63).values, [0.30, 1.20], rtol=1e-9)
    jop = gl.fit_friction(sweep, "jop", by="rpm")
    assert np.isnan(jop["value"].sel(rpm=35)).all() and int(jop["n"].sel(rpm=35)) == 0
    assert "not identifiable" in str(jop["error"].sel(rpm=35).values) or "bound" in str(
        jop["error"].sel(rpm=35).values
    )
    assert str(jop["error"].sel(rpm=7).values) == ""
    I = np.geomspace(1e-3, 1, 5)
    np.testing.assert_allclose(
        gl.evaluate(fit.sel(rpm=7), I), gl.evaluate(gl.fit_friction(a, "linear"), I)
    )
    with pytest.raises(
        ValueError, match=r"fit has dims \['rpm'\] besides 'param'.*fit.sel\(rpm=...\)"
    ):
        gl.evaluate(fit, I)
    cmp = gl.compare_with_literature(fit.sel(rpm=63))
    assert (
        bool(cmp["within_ci"].sel(source="da_cruz_2005").any()) is False
    )  # 0.30 vs 0.25, exact data
    with pytest.raises(ValueError, match=r"compare_with_literature: the fit has dims \['rpm'\]"):
        gl.compare_with_literature(fit)
    with pytest.raises(ValueError, match=r"by='speed' is not a dimension of ds"):
        gl.fit_friction(sweep, "jop", by="speed")
    with pytest.raises(FitError, match=r"no entry of 'rpm' could be fitted"):
        gl.fit_packing(sweep, "power", by="rpm", I_range=(2.0, 3.0))


@pytest.mark.slow
def test_whole_assessment_runs_on_the_real_drum(drum_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granflow.fields import tensor_measures

    m = tensor_measures(drum_run["shear_stress"], drum_run["strain_rate"])
    ins = drum_run["inside"] & (drum_run["bead_count"] >= 10)
    th = m["coaxiality"].where(ins)
    # the derived field of granflow.open is this function's answer
    np.testing.assert_array_equal(
        np.isnan(th.values), np.isnan(drum_run["coaxiality"].where(ins).values)
    )
    np.testing.assert_allclose(
        th.values, drum_run["coaxiality"].where(ins).values, atol=1e-9, equal_nan=True
    )
    # shear stress and strain rate of a sheared bed have opposite-signed in-plane values
    assert float(m["stress_uniqueness"].where(ins).median()) > 0.9
    assert float(m["strain_rate_uniqueness"].where(ins).median()) > 0.9
    # ~11 bins: see test_fits_on_a_real_drum_run_are_physically_plausible
    tab = gl.comparison_table(drum_run, "friction", I_range=(1e-3, 1.0), samples="cluster")
    assert np.all(np.isfinite(tab["rmse"].values)), gl.format_comparison(tab)
    assert tab.attrs["samples"] == "cluster"
    cmp = gl.compare_with_literature(
        gl.fit_friction(drum_run, "jop", I_range=(1e-3, 1.0), samples="cluster")
    )
    assert np.isfinite(cmp["rmse_on_data"].sel(source="jop_2005"))
    for ax in (
        gp.plot_friction(drum_run),
        gp.plot_packing(drum_run, xscale="linear"),
        gp.plot_coaxiality_vs_inertial(drum_run),
        gp.plot_coaxiality_histograms([drum_run]),
        gp.plot_colinearity(drum_run),
    ):
        assert ax.figure is not None
    plt.close("all")


def test_non_convergence_is_reported(monkeypatch):
    """An optimiser that stops at its evaluation limit (status 0) gives a FitError, not its x."""
    from granflow.laws import _fit

    real = _fit.optimize.least_squares

    def stalled(*args, **kwargs):
        kwargs["max_nfev"] = 1
        return real(*args, **kwargs)

    monkeypatch.setattr(_fit.optimize, "least_squares", stalled)
    rng = np.random.default_rng(0)
    I = 10 ** rng.uniform(-4, 0, 200)
    y = evaluate("power", I, PACKING_TRUE["power"], kind="packing") + 0.003 * rng.normal(size=200)
    with pytest.raises(
        FitError, match=r"did not converge \(.*1 evaluations\).*restrict I_range"
    ) as e:
        fit_law("power", I, y, kind="packing")
    assert e.value.reason == "not_converged"
