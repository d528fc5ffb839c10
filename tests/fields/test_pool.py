"""Exact pooling (issue 3, test 5) and window averages with standard errors.

Pooling sums moments; binning the concatenated particles of a window sums the same terms
in another order, so every field agrees to round-off (rtol 1e-11: regressions divide
differences of sums of ~100 terms).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow.fields import (
    FIELD_ATTRS,
    Grid,
    average,
    derive,
    frame_moments,
    moments_to_dataset,
    pool,
)

PERIOD = 0.02
N = 150


def _frames(n_frames, seed=0):
    rng = np.random.default_rng(seed)
    grid = Grid.for_drum(0.05, PERIOD, 0.02)
    frames = []
    for _ in range(n_frames):
        pos = np.c_[
            rng.uniform(-0.05, 0.05, N), rng.uniform(0, PERIOD, N), rng.uniform(-0.05, 0.05, N)
        ]
        vel = np.c_[3 * pos[:, 2], np.zeros(N), -3 * pos[:, 0]] + 0.05 * rng.normal(size=(N, 3))
        rad = rng.uniform(0.001, 0.003, N)
        mass = 2500 * 4 / 3 * np.pi * rad**3
        pairs = np.c_[rng.integers(0, N, 300), rng.integers(0, N, 300)]
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        br = pos[pairs[:, 0]] - pos[pairs[:, 1]]
        br[:, 1] -= PERIOD * np.round(br[:, 1] / PERIOD)
        force = -br * rng.uniform(1, 2, (len(pairs), 1)) * 1e3  # repulsive: along -(-branch)
        frames.append(
            dict(pos=pos, vel=vel, rad=rad, mass=mass, pairs=pairs, force=force, branch=br)
        )
    return grid, frames


ATTRS = {"bead_diameter": 0.003, "particle_density": 2500.0}


def _moments(grid, fr):
    return frame_moments(
        grid,
        fr["pos"],
        fr["vel"],
        fr["rad"],
        fr["mass"],
        fr["pairs"],
        fr["force"],
        fr["branch"],
        period=PERIOD,
    )


def _concatenated(grid, frames):
    off = np.cumsum([0] + [len(f["pos"]) for f in frames[:-1]])
    cat = {
        k: np.concatenate([f[k] for f in frames])
        for k in ("pos", "vel", "rad", "mass", "force", "branch")
    }
    cat["pairs"] = np.concatenate([f["pairs"] + o for f, o in zip(frames, off)])
    m = _moments(grid, cat)
    m["snapshots"] = m["snapshots"] * len(frames)  # T snapshots pooled in every bin
    return m


@pytest.mark.parametrize("method", ["full", "componentwise"])
def test_pool_equals_binning_the_concatenated_frames_for_every_field(method):
    grid, frames = _frames(6)
    ds = derive(
        moments_to_dataset(
            [_moments(grid, f) for f in frames],
            grid,
            np.arange(6) * 0.1,
            np.arange(6) * 100,
            attrs=ATTRS,
        ),
        method=method,
    )
    pooled = pool(ds, time=3)
    assert pooled.sizes["time"] == 2 and pooled.attrs["fields_method"] == method
    np.testing.assert_allclose(pooled.time.values, [0.1, 0.4])
    assert pooled.step.values.tolist() == [0, 300]
    assert pooled.time_first.values.tolist() == [0.0, 0.30000000000000004]
    for w in range(2):
        ref = derive(
            moments_to_dataset(
                [_concatenated(grid, frames[3 * w : 3 * w + 3])], grid, [0.0], [0], attrs=ATTRS
            ),
            method=method,
        )
        for name in pooled.data_vars:
            assert name in ref, name
            np.testing.assert_allclose(
                pooled[name].values[w],
                ref[name].values[0],
                rtol=1e-11,
                atol=1e-11 * np.abs(np.nan_to_num(ref[name].values)).max(),
                equal_nan=True,
                err_msg=name,
            )
    contract = [n for n in FIELD_ATTRS if n in pooled]
    assert len(contract) == len(FIELD_ATTRS)  # every field of the contract is there


def test_pool_of_the_whole_run_in_one_window_and_associativity():
    grid, frames = _frames(4, seed=1)
    ds = moments_to_dataset(
        [_moments(grid, f) for f in frames], grid, np.arange(4.0), np.arange(4), attrs=ATTRS
    )
    a = pool(pool(ds, time=2), time=2)
    b = pool(ds, time=4)
    for name in b.data_vars:
        np.testing.assert_allclose(
            a[name].values, b[name].values, rtol=1e-12, equal_nan=True, err_msg=name
        )


def test_average_gives_mean_and_standard_error_over_windows():
    grid, frames = _frames(8, seed=2)
    ds = moments_to_dataset(
        [_moments(grid, f) for f in frames], grid, np.arange(8.0), np.arange(8), attrs=ATTRS
    )
    pooled = pool(ds, time=2)
    mean = pool(ds, time=2, average=True)
    assert int(mean.n_windows) == 4 and "moment_mass" not in mean and "time" not in mean.dims
    for name in ("pressure", "velocity_gradient", "packing_fraction", "friction"):
        x = pooled[name].values
        n = np.isfinite(x).sum(0)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN bins: NaN is the answer
            want_mean = np.nanmean(x, 0)
            want_sem = np.where(n >= 2, np.nanstd(x, 0, ddof=1) / np.sqrt(n), np.nan)
        np.testing.assert_allclose(mean[name].values, want_mean, rtol=1e-12, equal_nan=True)
        np.testing.assert_allclose(mean[f"{name}_sem"].values, want_sem, rtol=1e-10, equal_nan=True)
        assert mean[f"{name}_sem"].attrs["units"] == pooled[name].attrs["units"]
    # average() on its own is the same thing
    np.testing.assert_allclose(
        average(pooled).pressure_sem.values, mean.pressure_sem.values, equal_nan=True
    )


def test_incomplete_window_is_trimmed_with_a_note_or_refused():
    grid, frames = _frames(5, seed=3)
    ds = moments_to_dataset(
        [_moments(grid, f) for f in frames], grid, np.arange(5.0), np.arange(5), attrs=ATTRS
    )
    p = pool(ds, time=2)
    assert p.sizes["time"] == 2
    assert "the last 1 of 5 entries along 'time' did not fill a window of 2" in p.attrs["notes"]
    with pytest.raises(ValueError, match=r"5 entries along 'time' do not split into windows of 2"):
        pool(ds, time=2, boundary="exact")


def test_pool_bad_input_messages():
    grid, frames = _frames(2, seed=4)
    ds = moments_to_dataset([_moments(grid, f) for f in frames], grid, np.arange(2.0), np.arange(2))
    with pytest.raises(ValueError, match=r"cannot pool along 'x'"):
        pool(ds, x=2)
    with pytest.raises(ValueError, match=r"has no dim 'rpm'"):
        pool(ds, rpm=2)
    with pytest.raises(ValueError, match=r"window of 3 along 'time' is longer than the 2 entries"):
        pool(ds, time=3)
    with pytest.raises(ValueError, match=r"give a window size"):
        pool(ds)
    with pytest.raises(ValueError, match=r"no moment_\* variables"):
        pool(derive(ds)[["pressure"]], time=1)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_frames=st.integers(1, 4), reps=st.integers(1, 2))
def test_hypothesis_pooling_any_frames_equals_binning_them_together(seed, n_frames, reps):
    """For random frames, pooling n_frames snapshots (reps windows) equals the fields of
    their concatenated particles and contacts, for every variable."""
    grid, frames = _frames(n_frames * reps, seed=seed % 1000)
    ds = moments_to_dataset(
        [_moments(grid, f) for f in frames],
        grid,
        np.arange(n_frames * reps) * 1.0,
        np.arange(n_frames * reps),
        attrs=ATTRS,
    )
    pooled = pool(ds, time=n_frames)
    for w in range(reps):
        ref = derive(
            moments_to_dataset(
                [_concatenated(grid, frames[w * n_frames : (w + 1) * n_frames])],
                grid,
                [0.0],
                [0],
                attrs=ATTRS,
            )
        )
        for name in (
            "bead_count",
            "density",
            "packing_fraction",
            "velocity",
            "stress",
            "pressure",
            "velocity_gradient",
            "friction",
            "inertial_number",
        ):
            np.testing.assert_allclose(
                pooled[name].values[w],
                ref[name].values[0],
                rtol=1e-10,
                atol=1e-10 * np.abs(np.nan_to_num(ref[name].values)).max(),
                equal_nan=True,
                err_msg=name,
            )
