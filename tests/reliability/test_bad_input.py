"""Issue 14 rows 9 and 10: inconsistent and structurally corrupt files are refused with
the documented errors (the TrajectoryError family), naming the dataset and the fix."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import granflow as gf
from granflow.errors import (
    CorruptFileError,
    GridSizeError,
    NonFiniteError,
    ShapeMismatchError,
    TrajectoryError,
    UnitError,
)
from granflow.h5md import H5MDSource

from .helpers import write_file

N = 6


@pytest.fixture
def good(tmp_path):
    path = tmp_path / "run.h5"
    write_file(path, frames=3, n=N)
    return path


def _edit(path, func):
    with h5py.File(path, "r+") as f:
        func(f)
    return path


def _set(name, index, value):
    def edit(f):
        data = f[name][()]
        data[index] = value
        f[name][...] = data

    return edit


def _replace(name, value):
    def edit(f):
        attrs = dict(f[name].attrs) if isinstance(f.get(name), h5py.Dataset) else {}
        del f[name]
        f[name] = value
        if isinstance(value, np.ndarray):
            f[name].attrs.update(attrs)

    return edit


POS = "particles/beads/position"
BB = "contacts/bead_bead"

ROW9 = {
    # two frames claiming the same contact rows: pressure counted twice
    "overlapping offsets": (_set(f"{BB}/offset", 1, 0), ShapeMismatchError, "must not overlap"),
    # 2**62 + 2**62 overflowed int64 and passed the range check
    "offset overflow": (
        lambda f: (_set(f"{BB}/offset", 2, 2**62)(f), _set(f"{BB}/count", 2, 2**62)(f)),
        ShapeMismatchError,
        "claims records",
    ),
    "unit 0 m": (
        lambda f: f[f"{POS}/value"].attrs.__setitem__("unit", "0 m"),
        UnitError,
        "finite and > 0",
    ),
    "unit -1 m s-1": (
        lambda f: f["particles/beads/velocity/value"].attrs.__setitem__("unit", "-1 m s-1"),
        UnitError,
        "finite and > 0",
    ),
    "NaN time": (_set(f"{POS}/time", 1, np.nan), NonFiniteError, "time"),
    "inf time": (_set(f"{POS}/time", 2, np.inf), NonFiniteError, "time"),
    "time backwards": (_set(f"{POS}/time", 2, -1.0), ShapeMismatchError, "time order"),
    "complex positions": (
        _replace(f"{POS}/value", np.zeros((3, N, 3), complex)),
        ShapeMismatchError,
        "dtype complex",
    ),
    "NaN forces": (
        _set("particles/beads/force/value", (1, 2, 0), np.nan),
        NonFiniteError,
        "forces",
    ),
}

ROW10 = {
    "soft-link loop": (
        _replace(f"{POS}/value", h5py.SoftLink(f"/{POS}/value")),
        CorruptFileError,
        "damaged",
    ),
    "dangling link": (
        _replace(f"{BB}/offset", h5py.SoftLink("/no/such")),
        CorruptFileError,
        "damaged",
    ),
    "external link": (
        _replace("particles/beads/radius", h5py.ExternalLink("gone.h5", "/r")),
        CorruptFileError,
        "damaged",
    ),
    "non-UTF-8 unit": (
        lambda f: f[f"{POS}/value"].attrs.__setitem__("unit", np.bytes_(b"\xff m")),
        UnitError,
        "UTF-8",
    ),
    "unit a number": (
        lambda f: f[f"{POS}/value"].attrs.__setitem__("unit", 3),
        UnitError,
        "not text",
    ),
    "group for a dataset": (
        lambda f: (f.__delitem__(f"{BB}/count"), f.create_group(f"{BB}/count")),
        CorruptFileError,
        "damaged",
    ),
    "text for numbers": (_replace(f"{BB}/count", "not numbers"), CorruptFileError, "damaged"),
    "scalar box": (_replace("particles/beads/box/edges/value", "x"), TrajectoryError, ""),
}


def _every_door(path):
    from granflow.readers import universe

    with H5MDSource(path) as src:
        for t in range(src.n_frames):
            src.read_frame(t, elements=tuple(src.elements))
            src.read_contacts(t)
    with gf.open(path) as ds:
        ds.load()
    u = universe(path)
    for _ in u.trajectory:
        pass
    u.trajectory.close()


@pytest.mark.parametrize("case", sorted(ROW9))
def test_inconsistent_files_are_refused(good, case):
    edit, error, words = ROW9[case]
    _edit(good, edit)
    with pytest.raises(error, match=words):
        _every_door(good)


@pytest.mark.parametrize("case", sorted(ROW10))
def test_structural_corruption_is_a_documented_error(good, case):
    edit, error, words = ROW10[case]
    _edit(good, edit)
    with pytest.raises(error, match=words) as info:
        _every_door(good)
    assert str(good) in str(info.value)


def test_tiny_period_is_refused(good):
    _edit(good, lambda f: f["parameters"].attrs.__setitem__("period", 1e-30))
    with pytest.raises(ShapeMismatchError, match="shorter than a bead"):
        gf.open(good)


def test_grid_larger_than_memory_is_refused_with_its_size(good):
    _edit(good, lambda f: f["parameters"].attrs.__setitem__("drum_radius", 1e4))
    with pytest.raises(GridSizeError, match=r"bins \(.* GiB per frame"):
        gf.open(good)
