"""granflow.h5md.source._member: the reader's HDF5 lookups give what h5py's give."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from granflow.h5md.source import _member, _outside, _read_step_or_time, _series_length


def test_member_is_h5py_getitem_for_every_object(tmp_path):
    path = tmp_path / "t.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("particles/beads/position")
        g.create_dataset("value", data=np.arange(24.0).reshape(2, 4, 3), chunks=(1, 4, 3))
        g["step"] = np.array([0, 10])
        g["time"] = 0.5  # the H5MD scalar form
        f["particles/beads/velocity/step"] = g["step"]  # a hard link, as granflow writes
        f["particles/beads/soft"] = h5py.SoftLink("/particles/beads/position/value")
        f.create_group("parameters").attrs["dt"] = 1e-6
    with h5py.File(path, "r") as f:
        names = []
        f.visit(names.append)
        for name in [*names, "particles/beads/soft"]:
            parent, _, child = name.rpartition("/")
            for group, key in ((f, name), (f[parent] if parent else f, child), (f, "/" + name)):
                ours, theirs = _member(group, key), group[key]
                assert type(ours) is type(theirs) and ours.name == theirs.name
                assert ours == theirs  # the same HDF5 object
                if isinstance(theirs, h5py.Dataset):
                    assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
                    np.testing.assert_array_equal(ours[()], theirs[()])
        with pytest.raises(KeyError):
            _member(f, "particles/beads/absent")
        with pytest.raises(KeyError):
            f["particles/beads/absent"]


def test_contacts_read_into_buffers_are_read_contacts(tmp_path):
    """Records read into reused arrays (granflow.open's reader) equal read_contacts', frame
    after frame, frames of different sizes and an empty one included."""
    import dataclasses

    from granflow.h5md import H5MDSource
    from tests.readers.synthetic import drum_parameters, random_beads, write_trajectory

    rng = np.random.default_rng(2)
    counts = [5, 0, 9, 2]
    n = 20
    pos = np.stack([random_beads(rng, n)[0] for _ in counts])
    _, radius, mass = random_beads(rng, n)
    contacts, walls = [], []
    for m in counts:
        pairs = np.sort(rng.choice(n, size=(m, 2), replace=True), axis=1)
        contacts.append((pairs, rng.normal(size=(m, 3)), rng.normal(size=(m, 3))))
        walls.append(
            (rng.integers(0, n, m // 2), -np.ones(m // 2, int), *rng.normal(size=(2, m // 2, 3)))
        )
    path = write_trajectory(
        tmp_path / "c.h5",
        pos,
        np.zeros_like(pos),
        radius,
        mass,
        contacts=contacts,
        wall_contacts=walls,
        parameters=drum_parameters(),
    )
    with H5MDSource(path) as src:
        buffers = src._contact_buffers()
        assert len(buffers[("bead_bead", "pairs")]) == max(counts)
        for t in [0, 1, 2, 3, 2, 0]:
            ref = src.read_contacts(t)
            got = src._read_contacts(t, widen=False, buffers=buffers)
            for field in dataclasses.fields(ref):
                a, b = getattr(ref, field.name), getattr(got, field.name)
                np.testing.assert_array_equal(b, a)
                if isinstance(a, np.ndarray) and field.name not in ("pairs", "wall_bead", "wall"):
                    assert a.dtype == b.dtype


@pytest.mark.parametrize("dtype", [np.int8, np.int32, np.int64, np.uint16, np.uint32])
def test_outside_agrees_with_min_and_max(dtype):
    """The one-pass range check of the contacts' bead indices is min() < 0 or max() >= n."""
    info = np.iinfo(dtype)
    rng = np.random.default_rng(0)
    values = [0, 1, 2, info.max, info.min, info.max - 1]
    if info.min < 0:
        values += [-1, info.min + 1]
    for n in (0, 1, 2, 3, 100, int(info.max), int(info.max) + 1):
        for extra in values:
            idx = np.append(rng.integers(0, max(1, min(n, 100)), 50), extra).astype(dtype)
            for arr in (idx, idx.reshape(-1, 3)[:, ::2], idx[::-1]):
                want = bool(arr.min() < 0 or arr.max() >= n)
                assert _outside(arr, n) == want, (dtype, n, extra)


@pytest.mark.parametrize("shape", [(), (5,), (7,), (5, 1)])
def test_series_length_is_the_length_of_what_is_read(tmp_path, shape):
    """The elements other than the position are checked by the lengths of their step and
    time series (_series_length), without reading them: the lengths of the reads."""
    with h5py.File(tmp_path / "t.h5", "w") as f:
        d = f.create_dataset("step", data=np.arange(int(np.prod(shape))).reshape(shape) + 3)
        d.attrs["offset"] = 100
        for n in (0, 5, 6):
            assert _series_length(d, n) == len(_read_step_or_time(d, n))
