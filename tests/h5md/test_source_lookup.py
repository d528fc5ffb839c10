"""granflow.h5md.source._member: the reader's HDF5 lookups give what h5py's give."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from granflow.h5md.source import _member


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
