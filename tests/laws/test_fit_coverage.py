"""Intervals of fits to pooled Datasets: a bin seen in many windows is one sample.

Synthetic pooled runs as the issue describes them: 200 bins × 40 windows, each bin with
its own fixed deviation from the law (sd ``BIN_SD``) and window-to-window noise on top
(sd ``WIN_SD``). The truth is the law itself, so a 95 % interval of each parameter must
cover it in about 95 % of seeds; the bar is ≥ 90 % of 40 seeds (36 hits; a correct
interval fails it with probability ~5 % per parameter). The seeds are fixed, one stream
per law (``default_rng([2027, law, seed])``, the first base tried).

The options (cluster-robust, HC3, 1/sem² weights) are asymptotic sandwich or weighted
estimates: on 100 seeds they measured 0.91-0.98 per parameter, so 40 seeds of a 0.91
interval miss the 0.9 bar too often to pin it; their bar is 0.85 (34 of 40), which the
flattened fit (0.18-0.53) fails by far.

Measured coverage, 40 seeds (default "bin" | "flat"):

=====================  ==========================  ==========================
law                    samples="bin"               samples="flat"
=====================  ==========================  ==========================
friction linear        0.90, 1.00                  0.18, 0.35
friction jop           0.98, 0.95, 0.93            0.53, 0.23, 0.30
friction loglinear     0.98, 1.00, 0.98            0.30, 0.33, 0.28
packing linear         0.93, 0.98                  0.20, 0.40
packing power          0.93, 0.93, 0.98            0.30, 0.33, 0.25
packing exponential    1.00, 0.98, 0.95            0.48, 0.33, 0.33
=====================  ==========================  ==========================
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from _law_data import FRICTION_TRUE, PACKING_TRUE

import granflow.laws as gl
from granflow.laws import evaluate, get_law

NX, NZ, NWIN, SEEDS = 20, 10, 40, 40
OPTION_BAR = 0.85
# the sizes for mu; phi scatters ten times less (the reference's RMSE 0.003)
SD = {"friction": 0.03, "packing": 0.003}
CASES = [("friction", k, v) for k, v in FRICTION_TRUE.items()] + [
    ("packing", k, v) for k, v in PACKING_TRUE.items()
]
IDS = [f"{c[0]}-{c[1]}" for c in CASES]


def pooled(kind, law, true, seed, *, bin_sd=None, win_sd=None, hetero=False):
    """A contract-like Dataset (window, x, z): I fixed per bin, y = law + bin + window."""
    sd = SD[kind]
    bin_sd = sd if bin_sd is None else bin_sd
    win_sd = sd if win_sd is None else win_sd
    rng = np.random.default_rng([2027, IDS.index(f"{kind}-{law}"), seed])
    I = 10.0 ** rng.uniform(-6, 0, (NX, NZ))
    scale = (1.0 + 2.0 * (I < 1e-3)) if hetero else 1.0  # more scatter at low I (the hook)
    y = (evaluate(law, I, true, kind=kind) + scale * bin_sd * rng.normal(size=I.shape))[None]
    y = y + scale * win_sd * rng.normal(size=(NWIN, NX, NZ))
    name = "friction" if kind == "friction" else "packing_fraction"
    dims = ("time", "x", "z")
    return xr.Dataset(
        {
            "inertial_number": (dims, np.broadcast_to(I, y.shape), {"units": "1"}),
            name: (dims, y, {"units": "1"}),
            "bead_count": (dims, np.full(y.shape, 50), {"units": "1"}),
        },
        coords={"time": np.arange(NWIN) * 1.0, "x": np.arange(NX) * 1.0, "z": np.arange(NZ) * 1.0},
    )


def coverage(kind, law, true, seeds=SEEDS, **fit_kw):
    fitter = gl.fit_friction if kind == "friction" else gl.fit_packing
    names = list(get_law(law, kind).params)
    truth = np.array([true[p] for p in names])
    hits = np.zeros(len(names), dtype=int)
    data_kw = {k: fit_kw.pop(k) for k in ("bin_sd", "win_sd", "hetero") if k in fit_kw}
    for seed in range(seeds):
        fit = fitter(pooled(kind, law, true, seed, **data_kw), law, inside_only=False, **fit_kw)
        hits += (fit["ci_low"].values <= truth) & (truth <= fit["ci_high"].values)
    return dict(zip(names, hits / seeds)), fit


@pytest.mark.parametrize("kind,law,true", CASES, ids=IDS)
def test_per_bin_default_covers_in_90_percent_of_40_seeds(kind, law, true):
    cover, fit = coverage(kind, law, true)
    assert all(c >= 0.9 for c in cover.values()), cover
    # the result says what it fitted: 200 independent bins from 8000 windows
    assert int(fit["n"]) == NX * NZ and int(fit["n_samples"]) == NX * NZ
    assert fit.attrs["samples"] == "bin" and fit.attrs["window_dims"] == "time"
    assert fit.attrs["grouping"].startswith("bin:")


@pytest.mark.parametrize("kind,law,true", CASES, ids=IDS)
def test_flattened_fit_fails_the_bar(kind, law, true):
    """Every window taken as independent: the intervals shrink by ~√40/√2 and miss."""
    cover, fit = coverage(kind, law, true, samples="flat")
    assert min(cover.values()) < 0.6 and max(cover.values()) < OPTION_BAR, cover
    assert int(fit["n"]) == NX * NZ * NWIN


@pytest.mark.parametrize("kind,law,true", CASES, ids=IDS)
def test_cluster_robust_covers_in_90_percent_of_40_seeds(kind, law, true):
    cover, fit = coverage(kind, law, true, samples="cluster")
    assert all(c >= OPTION_BAR for c in cover.values()), cover
    assert int(fit["n"]) == NX * NZ and int(fit["n_samples"]) == NX * NZ * NWIN
    assert fit.attrs["covariance"] == "cluster" and fit.attrs["dof"] == NX * NZ - 1


@pytest.mark.parametrize("kind,law,true", CASES, ids=IDS)
def test_hc3_and_sem_weights_cover_with_scatter_growing_at_low_I(kind, law, true):
    """Three times the scatter below I = 1e-3: HC3 and 1/sem² weights stay honest."""
    cover, fit = coverage(kind, law, true, hetero=True, covariance="hc3")
    assert all(c >= OPTION_BAR for c in cover.values()), cover
    assert fit.attrs["covariance"] == "hc3"
    cover, fit = coverage(kind, law, true, hetero=True, weights="sem")
    assert all(c >= OPTION_BAR for c in cover.values()), cover
    assert fit.attrs["weights"].startswith("1/sigma^2") and "sigma" in fit


# ------------------------------------------------------------------ oracles and errors
def test_hc3_cluster_and_weights_match_naive_linear_algebra():
    """The linear law: HC3, CR1 and weighted least squares written out with the hat
    matrix, loops over clusters and lstsq (independent of the SVD in fit_law)."""
    rng = np.random.default_rng(45)
    n = 120
    I = rng.uniform(0, 1, n)
    g = np.repeat(np.arange(30), 4)
    y = 0.3 + 1.2 * I + 0.05 * rng.normal(size=30)[g] + 0.02 * (1 + 3 * I) * rng.normal(size=n)
    X = np.stack([np.ones(n), I], axis=1)
    XtXi = np.linalg.inv(X.T @ X)
    beta = XtXi @ X.T @ y
    e = y - X @ beta
    h = np.einsum("ij,jk,ik->i", X, XtXi, X)
    hc3 = XtXi @ (X.T * (e / (1 - h)) ** 2) @ X @ XtXi
    fit = gl.fit_law("linear", I, y, covariance="hc3")
    np.testing.assert_allclose(fit["value"].values, beta, rtol=1e-10)
    np.testing.assert_allclose(fit["covariance"].values, hc3, rtol=1e-8)
    meat = sum(np.outer(X[g == k].T @ e[g == k], X[g == k].T @ e[g == k]) for k in range(30))
    cr1 = XtXi @ meat @ XtXi * 30 / 29 * (n - 1) / (n - 2)
    fit = gl.fit_law("linear", I, y, covariance="cluster", groups=g)
    np.testing.assert_allclose(fit["covariance"].values, cr1, rtol=1e-8)
    assert int(fit["n"]) == 30 and int(fit["n_samples"]) == n and fit.attrs["dof"] == 29
    from scipy import stats

    t = stats.t.ppf(0.975, 29)
    np.testing.assert_allclose(fit["ci_high"] - fit["value"], t * fit["stderr"], rtol=1e-12)
    sigma = 0.02 * (1 + 3 * I)
    bw, *_ = np.linalg.lstsq(X / sigma[:, None], y / sigma, rcond=None)
    ew = (y - X @ bw) / sigma
    covw = np.linalg.inv((X / sigma[:, None]).T @ (X / sigma[:, None])) * (ew @ ew) / (n - 2)
    fit = gl.fit_law("linear", I, y, sigma=sigma)
    np.testing.assert_allclose(fit["value"].values, bw, rtol=1e-10)
    np.testing.assert_allclose(fit["covariance"].values, covw, rtol=1e-8)
    np.testing.assert_allclose(float(fit["rmse"]), np.sqrt(np.mean((y - X @ bw) ** 2)), rtol=1e-10)


def test_sem_weights_read_from_an_averaged_dataset():
    """pool(..., average=True) gives <name>_sem and no window dim: weights use them."""
    ds = pooled("friction", "linear", FRICTION_TRUE["linear"], 0)
    mean = ds.mean("time")
    mean["friction_sem"] = ds["friction"].std("time", ddof=1) / np.sqrt(NWIN)
    a = gl.fit_friction(mean, "linear", inside_only=False, weights="sem")
    b = gl.fit_friction(ds, "linear", inside_only=False, weights="sem")
    np.testing.assert_allclose(a["value"].values, b["value"].values, rtol=1e-10)
    np.testing.assert_allclose(a["covariance"].values, b["covariance"].values, rtol=1e-8)
    assert a.attrs["samples"] == "bin" and a.attrs["window_dims"] == "none"
    # unweighted, the average and the pooled windows give the same default fit
    c = gl.fit_friction(mean, "linear", inside_only=False)
    d = gl.fit_friction(ds, "linear", inside_only=False)
    np.testing.assert_allclose(c["value"].values, d["value"].values, rtol=1e-10)


def test_option_errors_say_what_and_how():
    ds = pooled("friction", "linear", FRICTION_TRUE["linear"], 0)
    with pytest.raises(ValueError, match=r"fit_friction: samples must be 'bin' .*got 'windows'"):
        gl.fit_friction(ds, "linear", samples="windows")
    with pytest.raises(
        ValueError, match=r"weights='sem' .* needs samples='bin', got samples='flat'"
    ):
        gl.fit_friction(ds, "linear", samples="flat", weights="sem")
    with pytest.raises(ValueError, match=r"covariance must be 'classical' or 'hc3'"):
        gl.fit_packing(ds.rename(friction="packing_fraction"), "linear", covariance="cluster")
    with pytest.raises(
        ValueError, match=r"samples='cluster' needs a window dim .* Fix: use samples='bin'"
    ):
        gl.fit_friction(ds.mean("time"), "linear", inside_only=False, samples="cluster")
    with pytest.raises(
        ValueError, match=r"weights='sem' but ds has no window dim .* and no 'friction_sem'"
    ):
        gl.fit_friction(ds.mean("time"), "linear", inside_only=False, weights="sem")
    with pytest.raises(ValueError, match=r"covariance='cluster' needs groups"):
        gl.fit_law("linear", np.linspace(0, 1, 10), np.linspace(0, 1, 10), covariance="cluster")
    with pytest.raises(ValueError, match=r"sigma must be finite and positive; got 1 of 10"):
        gl.fit_law(
            "linear", np.linspace(0, 1, 10), np.linspace(0, 1, 10), sigma=np.r_[np.ones(9), 0.0]
        )


def test_select_samples_per_bin_gives_means_sem_and_window_counts():
    ds = pooled("friction", "jop", FRICTION_TRUE["jop"], 1)
    ds["bead_count"] = ds["bead_count"].where(
        ds["time"] < 30, 5
    )  # the last 10 windows fail min_count
    s = gl.select_samples(ds, samples="bin", inside_only=False)
    assert s.sizes["sample"] == NX * NZ and s.attrs["samples"] == "bin"
    np.testing.assert_array_equal(s["n_windows"].values, 30)
    mu = ds["friction"].isel(time=slice(0, 30))
    np.testing.assert_allclose(s["friction"].values, mu.mean("time").values.ravel(), rtol=1e-12)
    np.testing.assert_allclose(
        s["friction_sem"].values, (mu.std("time", ddof=1) / np.sqrt(30)).values.ravel(), rtol=1e-10
    )
    assert (
        s["friction_sem"].attrs["units"] == "1"
        and "standard error" in s["friction_sem"].attrs["long_name"]
    )
    assert (
        gl.select_samples(ds, inside_only=False).sizes["sample"] == NX * NZ * 30
    )  # flat: every window
