"""Kinetic stress about the bin's velocity regression (issue 11, item 4).

The default kinetic stress is the fluctuation about the bin's mean velocity, so it holds
the mean shear across the bin; ``kinetic_stress="regression"`` takes the fluctuation about
the regression. Truths tested: for v = γ̇ z x̂ + isotropic noise of temperature T (m2 s-2)
in a uniform bin of height h, the regression option gives -ρT I (to sampling error) and
the mean option exceeds it by ρ γ̇² h²/12 (exactly ρ γ̇² times the sample variance of z
without noise); an independent route (numpy lstsq residuals of each bin) agrees bin by bin;
pooling stays exact.

Tolerances: the sample variance of N Gaussian values has a relative standard deviation of
sqrt(2/N), that of N uniform values sqrt(0.8/N); the bounds below are 5 of those. The exact
identities hold to round-off of sums of ~1e4 terms (1e-9 relative).
"""

from __future__ import annotations

import numpy as np
import pytest
from granflow_fields_naive import bin_fields

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset, pool

GAMMA = 20.0  # s-1, the example
H = 7.5e-3  # m, a 2.5 d bin of 3 mm beads
MASS = 3.5e-5  # kg, one 3 mm glass bead


def _one_bin(n, rng, temperature, period=0.024):
    grid = Grid(np.array([0.0, H]), np.array([0.0, H]), period, y_centre=period / 2)
    pos = np.c_[rng.uniform(0, H, n), rng.uniform(0, period, n), rng.uniform(0, H, n)]
    vel = np.zeros((n, 3))
    vel[:, 0] = GAMMA * pos[:, 2]
    vel += rng.normal(0.0, np.sqrt(temperature), (n, 3)) if temperature > 0 else 0.0
    return grid, pos, vel


def _derive(grid, pos, vel, mass, **kw):
    m = frame_moments(grid, pos, vel, None, mass)
    return derive(moments_to_dataset([m], grid, [0.0], [0]), **kw).isel(time=0)


def test_linear_shear_without_noise_regression_is_zero_mean_is_the_shear_term():
    rng = np.random.default_rng(0)
    n = 5000
    grid, pos, vel = _one_bin(n, rng, 0.0)
    mass = np.full(n, MASS)
    mean = _derive(grid, pos, vel, mass)
    reg = _derive(grid, pos, vel, mass, kinetic_stress="regression")
    rho = float(mean.density[0, 0])
    shear = rho * GAMMA**2 * np.var(pos[:, 2])  # ρ γ̇² <(z - z̄)²>, the sample's
    want = np.zeros((3, 3))
    want[0, 0] = -shear
    np.testing.assert_allclose(mean.stress_kinetic.values[0, 0], want, rtol=0, atol=1e-9 * shear)
    np.testing.assert_allclose(reg.stress_kinetic.values[0, 0], 0.0, rtol=0, atol=1e-9 * shear)
    assert reg.attrs["fields_kinetic_stress"] == "regression"
    assert mean.attrs["fields_kinetic_stress"] == "mean"
    assert "regression" in reg.stress_kinetic.attrs["long_name"]


def test_linear_shear_with_thermal_noise_regression_recovers_rho_t():
    rng = np.random.default_rng(1)
    n, temperature = 40_000, 1e-4  # T = (1 cm/s)², ρT ~ 0.1 of the shear term
    grid, pos, vel = _one_bin(n, rng, temperature)
    mass = np.full(n, MASS)
    mean = _derive(grid, pos, vel, mass).stress_kinetic.values[0, 0]
    f = _derive(grid, pos, vel, mass, kinetic_stress="regression")
    reg = f.stress_kinetic.values[0, 0]
    rho = float(f.density[0, 0])
    rho_t = rho * temperature
    tol = 5 * np.sqrt(2.0 / n) * rho_t
    np.testing.assert_allclose(np.diag(reg), -rho_t, rtol=0, atol=tol)
    off = reg[~np.eye(3, dtype=bool)]
    np.testing.assert_allclose(off, 0.0, atol=5 * rho_t / np.sqrt(n))
    # the mean option exceeds it by ρ γ̇² h²/12 (uniform bin) in xx only
    excess = reg - mean
    analytic = rho * GAMMA**2 * H**2 / 12.0
    assert excess[0, 0] == pytest.approx(analytic, rel=5 * np.sqrt(0.8 / n) + 5 * tol / analytic)
    excess[0, 0] = 0.0
    # the rest is the noise's share of the fit, O(ρT / sqrt(N))
    np.testing.assert_allclose(excess, 0.0, atol=5 * rho_t / np.sqrt(n) + 5 * tol)


def test_regression_kinetic_stress_matches_lstsq_residuals_bin_by_bin():
    rng = np.random.default_rng(2)
    grid = Grid.for_drum(0.05, 0.01, 0.0125)  # 8 x 8 bins
    n = 250  # ~4 a bin: empty bins, bins of 1-3 (NaN regression) and fitted ones
    pos = np.c_[rng.uniform(-0.05, 0.05, n), rng.uniform(0.0, 0.01, n), rng.uniform(-0.05, 0.05, n)]
    # a nonlinear mean flow (so the regression is only the local linear part) plus noise
    vel = np.c_[np.sin(40 * pos[:, 2]), 0.3 * pos[:, 0] ** 2 * 1e3, np.cos(30 * pos[:, 0])]
    vel += rng.normal(0.0, 0.05, (n, 3))
    mass = np.full(n, MASS)
    m = frame_moments(grid, pos, vel, None, mass, period=0.01)
    f = derive(moments_to_dataset([m], grid, [0.0], [0]), kinetic_stress="regression")
    f = f.isel(time=0)
    wrapped = pos.copy()
    wrapped[:, 1] -= 0.01 * np.floor(wrapped[:, 1] / 0.01 + 0.5)
    ref = bin_fields(grid, wrapped, vel, mass)
    got = f.stress_kinetic.values
    # NaN exactly where the regression is undefined in an occupied bin, 0 in empty bins
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref["stress_kinetic_regression"]))
    assert np.isnan(got).any() and (got[ref["count"] == 0] == 0).all()
    scale = np.nanmax(np.abs(ref["stress_kinetic_regression"]))
    np.testing.assert_allclose(got, ref["stress_kinetic_regression"], rtol=1e-8, atol=1e-9 * scale)
    # the stress fields follow it: NaN pressure where the kinetic stress is NaN
    assert np.isnan(f.velocity_gradient.values[np.isnan(got[..., 0, 0])]).all()


def test_regression_kinetic_stress_of_a_2d_set_drops_the_axis_without_spread():
    rng = np.random.default_rng(3)
    n = 2000
    grid = Grid(np.array([0.0, H]), np.array([0.0, H]), 0.024, y_centre=0.0)
    pos = np.c_[rng.uniform(0, H, n), np.zeros(n), rng.uniform(0, H, n)]
    vel = np.c_[GAMMA * pos[:, 2], np.zeros(n), np.zeros(n)] + rng.normal(0, 0.01, (n, 3))
    mass = np.full(n, MASS)
    f = _derive(grid, pos, vel, mass, kinetic_stress="regression")
    assert np.isnan(f.velocity_gradient.values[0, 0][:, 1]).all()  # the y column
    X = np.c_[np.ones(n), pos[:, 0], pos[:, 2]]
    coef, *_ = np.linalg.lstsq(X, vel, rcond=None)
    r = vel - X @ coef
    want = -np.einsum("k,ka,kb->ab", mass, r, r) / float(f.bin_volume[0, 0])
    np.testing.assert_allclose(f.stress_kinetic.values[0, 0], want, rtol=1e-8)


def test_pooled_regression_kinetic_stress_is_that_of_the_concatenated_particles():
    rng = np.random.default_rng(4)
    grid, pos, vel = _one_bin(600, rng, 1e-4)
    mass = np.full(600, MASS)
    halves = [
        frame_moments(grid, pos[s], vel[s], None, mass[s])
        for s in (slice(0, 300), slice(300, None))
    ]
    ds = derive(moments_to_dataset(halves, grid, [0.0, 1.0], [0, 1]), kinetic_stress="regression")
    pooled = pool(ds, time=2)  # the option is read back from attrs
    assert pooled.attrs["fields_kinetic_stress"] == "regression"
    one = frame_moments(grid, pos, vel, None, mass)
    whole = moments_to_dataset([one], grid, [0.5], [0])
    whole["moment_snapshots"] = whole["moment_snapshots"] * 2  # two snapshots' volume
    want = derive(whole, kinetic_stress="regression").stress_kinetic.values
    np.testing.assert_allclose(pooled.stress_kinetic.values, want, rtol=1e-10)


@pytest.mark.parametrize(
    ("kw", "words"),
    [
        ({"kinetic_stress": "residual"}, "kinetic_stress must be 'mean'"),
        ({"shear_rate": "xz"}, "shear_rate must be 'in_plane'"),
    ],
)
def test_unknown_option_is_refused_by_name(kw, words):
    rng = np.random.default_rng(5)
    grid, pos, vel = _one_bin(10, rng, 0.0)
    m = frame_moments(grid, pos, vel, None, np.ones(10))
    with pytest.raises(ValueError, match=words):
        derive(moments_to_dataset([m], grid, [0.0], [0]), **kw)
