"""Velocity gradient by regression (issue 3, test 1) and the kinetic stress (test 4).

Tolerances: for an exactly linear velocity field the full least squares is exact up to
the conditioning of Σx̂x̂ᵀ (κ ≲ 1e2 for random points in a bin): 1e-9 relative to γ̇ is
round-off with margin. The naive references (numpy lstsq on the design matrix) agree to
1e-9 relative on noisy data for the same reason.
"""

from __future__ import annotations

import numpy as np
import pytest
from granflow_fields_naive import bin_fields

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset

GAMMA = 3.7  # s-1


def _fields(grid, pos, vel, mass=None, method="full", **kw):
    mass = np.ones(len(pos)) if mass is None else mass
    m = frame_moments(grid, pos, vel, None, mass)
    return derive(moments_to_dataset([m], grid, [0.0], [0]), method=method, **kw).isel(time=0)


def _box(rng, n, grid):
    return np.c_[
        rng.uniform(grid.x_edges[0], grid.x_edges[-1], n),
        rng.uniform(0, grid.length_y, n),
        rng.uniform(grid.z_edges[0], grid.z_edges[-1], n),
    ]


def test_simple_shear_full_least_squares_is_exact():
    rng = np.random.default_rng(0)
    grid = Grid(np.linspace(10.0, 10.04, 5), np.linspace(-0.02, 0.02, 5), 0.03, y_centre=0.015)
    pos = _box(rng, 400, grid)
    vel = np.c_[GAMMA * pos[:, 2], np.zeros(400), np.zeros(400)]
    f = _fields(grid, pos, vel)
    want = np.zeros((3, 3))
    want[0, 2] = GAMMA
    L = f.velocity_gradient.values
    assert np.isfinite(L).all()
    np.testing.assert_allclose(L, np.broadcast_to(want, L.shape), rtol=0, atol=1e-9 * GAMMA)
    np.testing.assert_allclose(f.velocity_gradient_stderr.values, 0.0, atol=1e-6 * GAMMA)
    np.testing.assert_allclose(f.shear_rate.values, GAMMA, rtol=1e-9)  # √2|D| = γ̇
    np.testing.assert_allclose(f.divergence.values, 0.0, atol=1e-9 * GAMMA)


def test_componentwise_bias_on_correlated_positions():
    """Positions along a band z ≈ x (correlation 0.95 in this sample): the
    reference's component-wise regression gives L_xx = γ̇ S_zx/S_xx (0.97 γ̇ here, an
    O(γ̇) bias; for uncorrelated uniform points it is the sample correlation, rms 0.16 γ̇
    for 40 points, and bench_fields measures 0.19 ω (Frobenius, rigid rotation, 60 beads
    per 2.5 d bin; docs/benchmarks/fields.rst)), while full least squares
    is exact. The measured bias equals the analytic one to round-off."""
    rng = np.random.default_rng(1)
    grid = Grid(np.array([-1.0, 1.0]), np.array([-1.0, 1.0]), 1.0)
    n = 200
    t = rng.uniform(-0.8, 0.8, n)
    pos = np.c_[t + 0.1 * rng.normal(size=n), rng.uniform(0, 1, n), t + 0.1 * rng.normal(size=n)]
    vel = np.c_[GAMMA * pos[:, 2], np.zeros(n), np.zeros(n)]
    full = _fields(grid, pos, vel).velocity_gradient.values[0, 0]
    cw = _fields(grid, pos, vel, method="componentwise").velocity_gradient.values[0, 0]
    xh = pos - pos.mean(0)
    expected_bias = GAMMA * (xh[:, 2] * xh[:, 0]).sum() / (xh[:, 0] ** 2).sum()
    assert full[0, 0] == pytest.approx(0.0, abs=1e-9 * GAMMA)
    assert full[0, 2] == pytest.approx(GAMMA, rel=1e-9)
    assert cw[0, 2] == pytest.approx(GAMMA, rel=1e-9)  # the own-column term is unbiased
    assert cw[0, 0] == pytest.approx(expected_bias, rel=1e-9)
    assert cw[0, 0] / GAMMA > 0.9  # the bias is of the order of γ̇ itself


def test_rigid_rotation_has_zero_strain_rate_and_antisymmetric_gradient():
    rng = np.random.default_rng(2)
    omega = 2.0
    grid = Grid(np.linspace(-0.1, 0.1, 5), np.linspace(-0.1, 0.1, 5), 0.02)
    pos = _box(rng, 800, grid)
    # rotation about the drum axis y: v = ω × x with ω = (0, ω, 0)
    vel = np.cross(np.array([0.0, omega, 0.0]), pos)
    f = _fields(grid, pos, vel)
    L = f.velocity_gradient.values
    np.testing.assert_allclose(L + np.swapaxes(L, -1, -2), 0.0, atol=1e-9 * omega)
    np.testing.assert_allclose(L[..., 0, 2], omega, rtol=1e-9)
    np.testing.assert_allclose(L[..., 2, 0], -omega, rtol=1e-9)
    np.testing.assert_allclose(f.strain_rate.values, 0.0, atol=1e-9 * omega)
    np.testing.assert_allclose(f.shear_rate.values, 0.0, atol=1e-8 * omega)


@pytest.mark.parametrize("method", ["full", "componentwise"])
def test_regression_and_stderr_match_naive_least_squares(method):
    rng = np.random.default_rng(3)
    grid = Grid(np.linspace(0, 0.03, 4), np.linspace(0, 0.03, 4), 0.02)
    pos = _box(rng, 300, grid)
    A = rng.normal(size=(3, 3))
    vel = pos @ A.T + 0.01 * rng.normal(size=(300, 3)) + 0.3
    mass = rng.uniform(1, 2, 300)
    f = _fields(grid, pos, vel, mass, method=method)
    ref = bin_fields(grid, pos, vel, mass)
    key = "L_full" if method == "full" else "L_cw"
    np.testing.assert_allclose(f.velocity_gradient.values, ref[key], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        f.velocity_gradient_stderr.values, ref[key + "_stderr"], rtol=1e-6, atol=1e-12
    )
    if method == "full":  # unbiased: within a few standard errors of A
        z = (f.velocity_gradient.values - A) / f.velocity_gradient_stderr.values
        assert np.abs(z).max() < 6


def test_kinetic_stress_of_a_known_velocity_set():
    """Four beads of masses 1, 2, 3, 4 kg in one bin of volume 2 m3 with known
    velocities: σk = -Σ m v'v' / V with v' relative to the mass-weighted mean."""
    grid = Grid(np.array([0.0, 1.0]), np.array([0.0, 2.0]), 1.0)
    pos = np.array([[0.1, 0.5, 0.3], [0.7, 0.2, 1.5], [0.4, 0.9, 0.9], [0.5, 0.5, 1.9]])
    vel = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, -1.0], [1.0, 1.0, 1.0]])
    mass = np.array([1.0, 2.0, 3.0, 4.0])
    f = _fields(grid, pos, vel, mass)
    vbar = np.array([5.0, 8.0, 1.0]) / 10.0  # Σ m v / Σ m
    dv = vel - vbar
    want = -sum(mk * np.outer(d, d) for mk, d in zip(mass, dv)) / 2.0
    np.testing.assert_allclose(f.velocity.values[0, 0], vbar, rtol=1e-15)
    np.testing.assert_allclose(f.stress_kinetic.values[0, 0], want, rtol=1e-13, atol=1e-15)
    assert f.density.values[0, 0] == pytest.approx(10.0 / 2.0)
    # the kinetic stress of a uniformly translating set is zero whatever the mass
    f2 = _fields(grid, pos, np.tile([3.0, -1.0, 2.0], (4, 1)), mass)
    np.testing.assert_allclose(f2.stress_kinetic.values, 0.0, atol=1e-13)


def test_fields_match_naive_per_bin_computation():
    rng = np.random.default_rng(4)
    grid = Grid.for_drum(0.05, 0.01, 0.0125)
    pos = np.c_[
        rng.uniform(-0.05, 0.05, 2000),
        rng.uniform(-0.02, 0.03, 2000),
        rng.uniform(-0.05, 0.05, 2000),
    ]
    vel = rng.normal(size=(2000, 3))
    mass = rng.uniform(1, 3, 2000)
    m = frame_moments(grid, pos, vel, None, mass, period=0.01)
    f = derive(moments_to_dataset([m], grid, [0.0], [0])).isel(time=0)
    # the naive reference on positions wrapped the same way (y relative to y_centre)
    wrapped = pos.copy()
    wrapped[:, 1] -= 0.01 * np.floor(wrapped[:, 1] / 0.01 + 0.5)
    ref = bin_fields(grid, wrapped, vel, mass)
    np.testing.assert_array_equal(f["bead_count"].values, ref["count"])
    np.testing.assert_allclose(f.density.values, ref["density"], rtol=1e-13)
    np.testing.assert_allclose(f.velocity.values, ref["velocity"], rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(
        f.stress_kinetic.values, ref["stress_kinetic"], rtol=1e-10, atol=1e-9
    )
    np.testing.assert_allclose(f.velocity_gradient.values, ref["L_full"], rtol=1e-8, atol=1e-8)
