"""The derive kernels run in two halves on many bins (_derive._bins_in_two): the same
values bit for bit as one call, for every option."""

from __future__ import annotations

import numpy as np
import pytest

from granflow.fields import Grid, _derive, derive_arrays, frame_moments, regression, stack_moments
from granflow.fields import _moments as moments_module


def _binned(n_frames=6, n=3000, seed=0):
    rng = np.random.default_rng(seed)
    grid = Grid.for_drum(0.05, 0.01, 0.0025)  # 40 x 40 bins, some empty
    frames = []
    for _ in range(n_frames):
        x = np.c_[rng.uniform(-0.04, 0.04, n), rng.uniform(0, 0.01, n), rng.uniform(-0.04, 0.0, n)]
        v = np.c_[3.0 * x[:, 2], rng.normal(0, 0.01, n), -3.0 * x[:, 0]] + rng.normal(
            0, 0.02, (n, 3)
        )
        pairs = np.sort(rng.integers(0, n, (2 * n, 2)), axis=1)
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        branch = x[pairs[:, 0]] - x[pairs[:, 1]]
        branch[:, 1] -= 0.01 * np.round(branch[:, 1] / 0.01)
        force = rng.normal(0, 1.0, branch.shape)
        frames.append(
            frame_moments(
                grid,
                x,
                v,
                np.full(n, 5e-4),
                np.full(n, 1e-6),
                pairs=pairs,
                pair_force=force,
                pair_branch=branch,
                period=0.01,
            )
        )
    return grid, stack_moments(frames)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"method": "componentwise", "min_count": 2},
        {"kinetic_stress": "regression", "shear_rate": "full"},
        {"bead_diameter": 1e-3, "particle_density": 2500.0, "min_count": 7},
    ],
)
def test_derive_arrays_in_two_halves_is_one_call_bit_for_bit(monkeypatch, options):
    grid, moments = _binned()
    n_bins = moments["count"].size
    monkeypatch.setattr(_derive, "CONCURRENT_BINS", 10**12)
    whole = derive_arrays(moments, grid.bin_volume, **options)
    monkeypatch.setattr(_derive, "CONCURRENT_BINS", n_bins // 3)
    pool, submitted = moments_module._pool(), []

    class Counting:
        def submit(self, fn, *args):
            submitted.append(fn)
            return pool.submit(fn, *args)

    monkeypatch.setattr(moments_module, "_pool", Counting)
    halves = derive_arrays(moments, grid.bin_volume, **options)
    assert len(submitted) == 2  # regression_bins and derive_bins, each half in the pool
    assert whole.keys() == halves.keys()
    for name in whole:
        assert whole[name].dtype == halves[name].dtype, name
        np.testing.assert_array_equal(whole[name], halves[name], err_msg=name)
    assert np.isnan(whole["velocity_gradient"]).any()  # empty bins are in both halves


def test_regression_in_two_halves_is_one_call_bit_for_bit(monkeypatch):
    _, m = _binned(n_frames=3)
    args = (
        m["count"],
        m["position"],
        m["position_position"],
        m["velocity"],
        m["velocity_position"],
        m["velocity_velocity"],
    )
    monkeypatch.setattr(_derive, "CONCURRENT_BINS", 10**12)
    whole = regression(*args)
    monkeypatch.setattr(_derive, "CONCURRENT_BINS", 7)
    halves = regression(*args)
    for a, b in zip(whole, halves):
        np.testing.assert_array_equal(a, b)
