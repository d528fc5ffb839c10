"""granflow.open hands a request for exactly one block's frames the block's own arrays
(FieldSource._lend) instead of copying them: the same values, no shared memory between
variables, and nothing the caller writes is served again."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import xarray as xr

import granflow
from granflow.readers._backend import BLOCK_FRAMES, FieldSource

from .test_open import _contact_trajectory, _fs


@pytest.fixture
def path(tmp_path):
    p = tmp_path / "run.h5"
    _contact_trajectory(p, n_frames=BLOCK_FRAMES - 4)
    return p


def test_load_lending_gives_the_copying_path_s_dataset(path, monkeypatch):
    lent = granflow.open(path).load()
    monkeypatch.setattr(FieldSource, "_lend", lambda self, order, name: None)
    copied = granflow.open(path).load()
    xr.testing.assert_identical(lent, copied)


def test_loaded_variables_share_no_memory(path):
    ds = granflow.open(path).load()
    arrays = {name: ds[name].values for name in ds.data_vars}
    for (a, x), (b, y) in itertools.combinations(arrays.items(), 2):
        assert not np.shares_memory(x, y), (a, b)
    for name, x in arrays.items():
        assert x.flags.writeable, name


def test_a_lent_array_written_into_is_not_served_again(path):
    ref = granflow.open(path).load()
    ds = granflow.open(path)
    fs = _fs(ds)
    frames = np.arange(len(fs.frames))
    first = fs.get("density", frames)
    assert fs.n_binned == len(frames)
    first[...] = -1.0  # the caller's array now
    again = fs.get("density", frames)
    assert again is not first
    np.testing.assert_array_equal(again, ref["density"].values)
    assert fs.n_binned == 2 * len(frames)  # binned again: the cached copy was handed out
    # the other variables of those frames still come from the cache: copied out for
    # any other order, handed out for the block's
    np.testing.assert_array_equal(fs.get("pressure", frames[::-1]), ref["pressure"].values[::-1])
    np.testing.assert_array_equal(fs.get("pressure", frames), ref["pressure"].values)
    assert fs.n_binned == 2 * len(frames)
    # asked again after it was handed out: binned again, the same values
    np.testing.assert_array_equal(fs.get("pressure", frames[:2]), ref["pressure"].values[:2])
    assert fs.n_binned == 2 * len(frames) + 2
    xr.testing.assert_identical(ds.load(), ref)


def test_only_the_whole_time_axis_is_lent(path):
    """A part of the axis is copied out (more of the same variable often follows it,
    which would then bin those frames again); so is the axis in another order."""
    ref = granflow.open(path).load()
    ds = granflow.open(path)
    fs = _fs(ds)
    frames = np.arange(len(fs.frames))
    part = fs.get("density", frames[:3])
    whole = fs.get("density", frames)  # frames 0-2 cached, the others binned: two blocks
    assert not np.shares_memory(part, whole)
    backwards = fs.get("density", frames[::-1])
    assert not np.shares_memory(backwards, whole)
    assert fs.n_binned == len(frames)
    np.testing.assert_array_equal(whole, ref["density"].values)
    np.testing.assert_array_equal(backwards, ref["density"].values[::-1])


def _bases(ds):
    """Root base array -> the loaded variables that view it."""
    groups = {}
    for name in ds.data_vars:
        a = ds[name].values
        base = a
        while base.base is not None:
            base = base.base
        groups.setdefault(id(base), (base, []))[1].append(a)
    return groups.values()


@pytest.mark.parametrize("velocities", [True, False])
def test_loaded_variables_keep_no_memory_beyond_their_own(tmp_path, velocities):
    """Whatever was handed out, no loaded array keeps a larger block array alive than
    the variables viewing it span (without velocities most columns of the moment
    records are unused: those moments are copied, as before)."""
    import h5py

    p = tmp_path / "run.h5"
    _contact_trajectory(p, n_frames=BLOCK_FRAMES - 4)
    if not velocities:
        with h5py.File(p, "r+") as f:
            del f["particles/beads/velocity"]
    ds = granflow.open(p).load()
    assert ("velocity" in ds.data_vars) == velocities
    for base, arrays in _bases(ds):
        assert base.nbytes <= sum(a.nbytes for a in arrays)
