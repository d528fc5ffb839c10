"""The shear rate from the in-plane block of D (issue 11, item 5).

Bins span the whole periodic y, so the regression's y row and column of L are fitted to
noise; ``shear_rate`` (and ``inertial_number``) use the (x, z) block of D by default.

Truth tested: simple shear v = γ̇ z x̂ with Gaussian noise of variance T in v_y only. v_x and
v_z are exactly linear, so the in-plane |D| is exact (γ̇ to round-off) however noisy v_y is.
The fitted y row of L is Gaussian given the positions, with covariance T S_xx⁻¹ (S_xx the
centred position sums), so the full tensor's γ̇² exceeds γ̇² by 2(L_yx²/2 + L_yy² + L_yz²/2),
whose expectation is T (S⁻¹_xx + 2 S⁻¹_yy + S⁻¹_zz) and whose variance is
2 T² tr((W S⁻¹)²), W = diag(1, 2, 1). Summed over many bins the measured excess must match
that expectation within 5 standard deviations: the upward bias the default removes.
"""

from __future__ import annotations

import numpy as np

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset

GAMMA = 0.5  # s-1: low shear, where the bias matters
H = 7.5e-3  # m
PERIOD = 0.024  # m


def _shear_with_axial_noise(rng, nbins, n, temperature, y_spread=True):
    edges = np.arange(nbins + 1) * H
    grid = Grid(edges, np.array([0.0, H]), PERIOD, y_centre=PERIOD / 2)
    pos = np.c_[
        rng.uniform(0, nbins * H, nbins * n),
        rng.uniform(0, PERIOD, nbins * n) if y_spread else np.full(nbins * n, PERIOD / 2),
        rng.uniform(0, H, nbins * n),
    ]
    vel = np.zeros_like(pos)
    vel[:, 0] = GAMMA * pos[:, 2]
    vel[:, 1] = rng.normal(0.0, np.sqrt(temperature), len(pos))
    return grid, pos, vel


def _derive(grid, pos, vel, **kw):
    m = frame_moments(grid, pos, vel, None, np.ones(len(pos)))
    return derive(moments_to_dataset([m], grid, [0.0], [0]), **kw).isel(time=0), m


def test_in_plane_shear_rate_is_exact_and_the_full_one_biased_by_the_axial_noise():
    rng = np.random.default_rng(0)
    temperature = 1e-4  # (1 cm/s)²
    grid, pos, vel = _shear_with_axial_noise(rng, 300, 40, temperature)
    f, m = _derive(grid, pos, vel)
    full, _ = _derive(grid, pos, vel, shear_rate="full")
    np.testing.assert_allclose(f.shear_rate.values, GAMMA, rtol=1e-9)
    assert f.attrs["fields_shear_rate"] == "in_plane"
    assert full.attrs["fields_shear_rate"] == "full"
    excess = (full.shear_rate.values**2 - GAMMA**2).ravel()
    # expectation and variance of each bin's excess given its positions
    n = m["count"].astype(float)
    s1, s2 = m["position"], m["position_position"]
    sxx = s2 - s1[..., :, None] * s1[..., None, :] / n[..., None, None]
    inv = np.linalg.inv(sxx).reshape(-1, 3, 3)
    w = np.diag([1.0, 2.0, 1.0])
    mean = temperature * np.einsum("ij,bji->b", w, inv)
    var = 2 * temperature**2 * np.einsum("bij,bji->b", w @ inv, w @ inv)
    assert (excess > 0).all()
    assert abs(excess.sum() - mean.sum()) < 5 * np.sqrt(var.sum())
    # and it is large at low shear: 40 beads of a 2.5 d bin, T = (1 cm/s)², γ̇ = 0.5 s-1
    # give E[excess] ~ 1.2 s-2 against γ̇² = 0.25 s-2, a full/in-plane ratio of ~2.4
    assert np.median(full.shear_rate.values / f.shear_rate.values) > 1.5


def test_inertial_number_follows_the_chosen_shear_rate():
    rng = np.random.default_rng(1)
    grid, pos, vel = _shear_with_axial_noise(rng, 4, 50, 1e-4)
    n = len(pos)
    # a compressive contact virial so that p > 0: one contact per bead pair along z
    pairs = np.c_[np.arange(0, n - 1, 2), np.arange(1, n, 2)]
    branch = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    force = 1e-3 * branch / np.linalg.norm(branch, axis=1)[:, None]  # repulsive
    m = frame_moments(grid, pos, vel, None, np.ones(n), pairs, force, branch)
    ds = moments_to_dataset([m], grid, [0.0], [0], attrs={"bead_diameter": 3e-3})
    for option in ("in_plane", "full"):
        f = derive(ds, particle_density=2500.0, shear_rate=option).isel(time=0)
        p = f.pressure.values
        assert (p > 0).all()
        want = f.shear_rate.values * 3e-3 * np.sqrt(2500.0 / p)
        np.testing.assert_allclose(f.inertial_number.values, want, rtol=1e-12)


def test_a_2d_set_has_a_finite_in_plane_shear_rate():
    rng = np.random.default_rng(2)
    grid, pos, vel = _shear_with_axial_noise(rng, 3, 30, 1e-4, y_spread=False)
    f, _ = _derive(grid, pos, vel)
    full, _ = _derive(grid, pos, vel, shear_rate="full")
    np.testing.assert_allclose(f.shear_rate.values, GAMMA, rtol=1e-9)
    assert np.isnan(full.shear_rate.values).all()  # the y column of L is NaN
