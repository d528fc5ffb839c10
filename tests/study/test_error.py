"""The error against the reference in seed-noise units, against a hand computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from granflow.study import error_in_noise, speedup


def _results(values, cost=None):
    """A results Dataset of one outcome on tc (2) x dt_ratio (2) x seed (2) x D/d (1)."""
    dims = ("tc", "dt_ratio", "seed", "diameter_ratio")
    coords = {
        "tc": [1e-4, 4e-4],
        "dt_ratio": [20.0, 50.0],
        "seed": [0, 1],
        "diameter_ratio": [25.0],
    }
    v = np.asarray(values, float).reshape(2, 2, 2, 1)
    ds = xr.Dataset({"repose_ellipse": (dims, v, {"units": "degree"})}, coords=coords)
    if cost is not None:
        ds["cpu_per_second"] = (dims, np.asarray(cost, float).reshape(2, 2, 2, 1))
    return ds


def test_error_and_noise_by_hand():
    #        tc=1e-4: dt/20 seeds, dt/50 seeds (reference); tc=4e-4: dt/20, dt/50
    values = [30.0, 31.0, 30.0, 32.0, 33.0, 35.0, 29.0, 30.0]
    err = error_in_noise(_results(values), ["repose_ellipse"]).sel(
        outcome="repose_ellipse", diameter_ratio=25.0
    )
    # seed deviations squared summed per cell: 0.5, 2, 2, 0.5 -> pooled variance 5/4
    sigma = math.sqrt(5.0 / 4.0)
    assert float(err["noise"]) == pytest.approx(sigma)
    ref = 31.0
    expected = {
        (1e-4, 20.0): 30.5 - ref,
        (1e-4, 50.0): 0.0,
        (4e-4, 20.0): 34.0 - ref,
        (4e-4, 50.0): 29.5 - ref,
    }
    for (tc, q), e in expected.items():
        cell = err.sel(tc=tc, dt_ratio=q)
        assert float(cell["error"]) == pytest.approx(e)
        assert float(cell["error_noise"]) == pytest.approx(e / sigma)
        # two seeds in both cells: free when |e| <= 2 sigma sqrt(1/2 + 1/2)
        assert bool(cell["free"]) == (abs(e) <= 2 * sigma)
    assert not bool(err["free"].sel(tc=4e-4, dt_ratio=20.0))  # 3 degrees, 2.7 sigma
    assert bool(err["free"].sel(tc=4e-4, dt_ratio=50.0))  # 1.5 degrees, 1.3 sigma


def test_a_nan_seed_is_left_out():
    values = [30.0, 31.0, 30.0, 32.0, 33.0, np.nan, 29.0, 30.0]
    err = error_in_noise(_results(values), ["repose_ellipse"]).sel(
        outcome="repose_ellipse", diameter_ratio=25.0
    )
    # the cell with one seed adds no degree of freedom: (0.5 + 2 + 0.5) / 3
    assert float(err["noise"]) == pytest.approx(math.sqrt(1.0))
    cell = err.sel(tc=4e-4, dt_ratio=20.0)
    assert float(cell["error"]) == pytest.approx(33.0 - 31.0)
    # one seed against two: the standard error is sigma sqrt(1 + 1/2)
    assert bool(cell["free"]) == (2.0 <= 2 * math.sqrt(1.5))


def test_speedup_is_the_reference_cost_over_the_cell_cost():
    cost = [100.0, 100.0, 250.0, 250.0, 20.0, 30.0, 50.0, 50.0]
    up = speedup(_results(np.zeros(8), cost)).sel(diameter_ratio=25.0)
    assert float(up.sel(tc=1e-4, dt_ratio=50.0)) == pytest.approx(1.0)
    assert float(up.sel(tc=4e-4, dt_ratio=20.0)) == pytest.approx(250.0 / 25.0)
