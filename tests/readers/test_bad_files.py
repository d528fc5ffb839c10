"""Bad files give specific errors naming the file, the dataset, the problem and the fix."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import granflow.readers as gr
from granflow.readers import (
    H5MDSource,
    MissingDataError,
    NonFiniteError,
    NotHDF5Error,
    ShapeMismatchError,
    TrajectoryError,
    TruncatedFileError,
    UnitError,
)

from .synthetic import linear_flow_trajectory


@pytest.fixture
def good(tmp_path):
    return linear_flow_trajectory(tmp_path / "good.h5", n_frames=3, n=20)


def _edit(path, fn):
    with h5py.File(path, "r+") as f:
        fn(f)
    return path


def test_hierarchy():
    for cls in (
        NotHDF5Error,
        TruncatedFileError,
        MissingDataError,
        ShapeMismatchError,
        NonFiniteError,
        UnitError,
    ):
        assert issubclass(cls, TrajectoryError) and issubclass(cls, ValueError)


def test_not_hdf5(tmp_path):
    p = tmp_path / "notes.h5"
    p.write_text("time,x\n0,1\n")
    with pytest.raises(
        NotHDF5Error, match=r"notes\.h5: not an HDF5 file .*11 bytes.*Fix: pass the \.h5 file"
    ):
        H5MDSource(p)
    with pytest.raises(NotHDF5Error, match="not an HDF5 file"):
        gr.universe(p)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.h5: no such file"):
        H5MDSource(tmp_path / "nope.h5")


def test_truncated(good, tmp_path):
    data = open(good, "rb").read()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(
        TruncatedFileError, match=r"cut\.h5: the HDF5 file is truncated .*Fix: copy it again"
    ):
        H5MDSource(cut)


def test_missing_particles_group(tmp_path):
    p = tmp_path / "empty.h5"
    with h5py.File(p, "w") as f:
        f.create_group("h5md")
    with pytest.raises(
        MissingDataError, match=r"empty\.h5: no /particles group.*top-level groups: \['h5md'\]"
    ):
        H5MDSource(p)


def test_missing_position(good):
    _edit(good, lambda f: f.move("particles/beads/position", "particles/beads/pos_old"))
    with pytest.raises(
        MissingDataError, match=r"no /particles/<group>/position element \(groups: \['beads'\]\)"
    ):
        H5MDSource(good)


def test_missing_step(good):
    _edit(good, lambda f: f.__delitem__("particles/beads/velocity/step"))
    with pytest.raises(MissingDataError, match=r"/particles/beads/velocity has no 'step' dataset"):
        H5MDSource(good)


def test_mismatched_particle_counts(good):
    def shrink(f):
        del f["particles/beads/radius"]
        f["particles/beads/radius"] = np.full(19, 1e-3)
        f["particles/beads/radius"].attrs["unit"] = "m"

    _edit(good, shrink)
    with pytest.raises(
        ShapeMismatchError, match=r"/particles/beads/radius has shape \(19,\); expected \(20,\)"
    ):
        H5MDSource(good)


def test_mismatched_velocity_shape(good):
    def bad(f):
        v = f["particles/beads/velocity"]
        del v["value"]
        v["value"] = np.zeros((3, 21, 3))
        v["value"].attrs["unit"] = "m s-1"

    _edit(good, bad)
    with pytest.raises(
        ShapeMismatchError,
        match=r"velocity/value has shape \(3, 21, 3\), expected \(frames, 20, 3\)",
    ):
        H5MDSource(good)


def test_value_shorter_than_step(good):
    def bad(f):
        v = f["particles/beads/velocity"]
        del v["value"]
        v["value"] = np.zeros((2, 20, 3))
        v["value"].attrs["unit"] = "m s-1"

    _edit(good, bad)
    with pytest.raises(
        ShapeMismatchError, match=r"velocity has 2 frames but /particles/beads/position/step has 3"
    ):
        H5MDSource(good)


def test_contacts_past_the_end(tmp_path):
    from .synthetic import write_trajectory

    pos = np.zeros((2, 3, 3))
    pos[:, :, 0] = [0.0, 0.003, 0.006]
    c = [(np.array([[0, 1]]), np.ones((1, 3)), np.ones((1, 3)))] * 2
    p = write_trajectory(tmp_path / "c.h5", pos, pos, np.full(3, 1e-3), np.ones(3), contacts=c)
    _edit(p, lambda f: f["contacts/bead_bead/count"].__setitem__(1, 5))
    with pytest.raises(
        ShapeMismatchError,
        match=r"/contacts/bead_bead frame 1 claims records 1:6 but the record arrays hold 2 rows",
    ):
        H5MDSource(p)


def test_nan_positions(good):
    def nan(f):
        f["particles/beads/position/value"][1, 7, 2] = np.nan

    _edit(good, nan)
    src = H5MDSource(good)
    src.read_frame(0)  # frames before it are fine
    with pytest.raises(
        NonFiniteError,
        match=r"position/value frame 1 \(step 100\) has 1 particles with NaN or infinite positions \(first: particle 7\).*frames=slice\(0, 1\)",
    ):
        src.read_frame(1)
    u = gr.universe(good)
    with pytest.raises(NonFiniteError, match="NaN or infinite positions"):
        u.trajectory[1]


def test_unknown_unit(good):
    _edit(good, lambda f: f["particles/beads/position/value"].attrs.__setitem__("unit", "furlong"))
    with pytest.raises(
        UnitError,
        match=r"position/value: unit 'furlong' has no known conversion to SI \(unknown unit symbol 'furlong'\).*pass units=\{'position': 'm'\}",
    ):
        H5MDSource(good)
    # the documented fix works
    assert H5MDSource(good, units={"position": "m"}).n_frames == 3


def test_wrong_dimension_unit(good):
    _edit(good, lambda f: f["particles/beads/velocity/value"].attrs.__setitem__("unit", "m"))
    with pytest.raises(
        UnitError,
        match=r"velocity/value: unit 'm' is not a velocity unit \(its dimension is m, a velocity is m s-1\)",
    ):
        H5MDSource(good)


def test_missing_unit(good):
    _edit(good, lambda f: f["particles/beads/mass"].attrs.__delitem__("unit"))
    with pytest.raises(
        UnitError,
        match=r"/particles/beads/mass has no 'unit' attribute.*units=\{'mass': '<unit>'\}",
    ):
        H5MDSource(good)


def test_non_si_units_are_converted(good):
    def to_mm(f):
        v = f["particles/beads/position/value"]
        v[...] = v[...] * 1e3
        v.attrs["unit"] = "mm"

    with h5py.File(good) as f:
        ref = f["particles/beads/position/value"][2]
    _edit(good, to_mm)
    np.testing.assert_allclose(H5MDSource(good).read_frame(2)["position"], ref, rtol=1e-15)


def test_damaged_chunk(tmp_path):
    """A compressed chunk overwritten with garbage: the read names dataset and frame."""
    p = tmp_path / "z.h5"
    rng = np.random.default_rng(0)
    with h5py.File(p, "w") as f:
        g = f.create_group("particles/beads/position")
        g["step"] = np.arange(3)
        g["time"] = np.arange(3) * 0.1
        g["time"].attrs["unit"] = "s"
        d = g.create_dataset(
            "value", data=rng.normal(size=(3, 500, 3)), chunks=(1, 500, 3), compression="gzip"
        )
        d.attrs["unit"] = "m"
    with h5py.File(p) as f:
        info = f["particles/beads/position/value"].id.get_chunk_info(1)
    with open(p, "r+b") as fh:
        fh.seek(info.byte_offset + 10)
        fh.write(b"\xff" * 64)
    src = H5MDSource(p)
    src.read_frame(0)
    with pytest.raises(
        TruncatedFileError,
        match=r"/particles/beads/position/value frame 1 could not be read .*the file is damaged there",
    ):
        src.read_frame(1)


def test_no_complete_frame(good):
    def empty(f):
        for name in ("position", "velocity"):
            g = f[f"particles/beads/{name}"]
            if "step" in g:
                g["step"].resize((0,))

    _edit(good, empty)
    assert H5MDSource(good).n_frames == 0
    with pytest.raises(
        TrajectoryError,
        match=r"position has no complete frame \(a run killed before its first snapshot\)",
    ):
        gr.universe(good)


def test_nan_contact_force(tmp_path):
    from .synthetic import write_trajectory

    pos = np.zeros((1, 3, 3))
    pos[0, :, 0] = [0.0, 0.003, 0.006]
    c = [(np.array([[0, 1], [1, 2]]), np.array([[1.0, 0, 0], [np.nan, 0, 0]]), np.ones((2, 3)))]
    p = write_trajectory(tmp_path / "c.h5", pos, pos, np.full(3, 1e-3), np.ones(3), contacts=c)
    with pytest.raises(
        NonFiniteError,
        match=r"/contacts/bead_bead/force frame 0 has 1 records with NaN or infinite values \(first: record 1",
    ):
        gr.contacts(p, 0)


@pytest.mark.parametrize("name", ["radius", "mass"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 0.0, -0.0, -1e-3])
def test_constant_not_finite_and_positive_is_refused(good, name, bad):
    """Radii and masses are checked by two reductions (finite sum, positive minimum): the
    same entries are refused, with the same message, as by isfinite and <= 0."""

    def edit(f):
        d = f[f"particles/beads/{name}"]
        values = d[()]
        values[7] = bad
        d[...] = values

    _edit(good, edit)
    with pytest.raises(
        NonFiniteError, match=rf"/particles/beads/{name}\[7\] = .*finite and positive"
    ):
        H5MDSource(good)


@pytest.mark.parametrize(
    "dtype, unit", [(np.float64, None), (np.float32, None), (np.float32, "mm")]
)
def test_constants_scaled_as_before(good, dtype, unit):
    """A constant read, converted to float64 and scaled in place: the values of
    ``astype(float64) * factor``."""
    factor = {None: 1.0, "mm": 1e-3}[unit]

    def edit(f):
        d = f["particles/beads/radius"]
        values = (d[()] / factor).astype(dtype)
        del f["particles/beads/radius"]
        f["particles/beads/radius"] = values
        f["particles/beads/radius"].attrs["unit"] = unit or "m"

    _edit(good, edit)
    with h5py.File(good, "r") as f:
        stored = f["particles/beads/radius"][()]
    with H5MDSource(good) as src:
        np.testing.assert_array_equal(src.radius, stored.astype(np.float64) * factor)
        assert src.radius.dtype == np.float64
