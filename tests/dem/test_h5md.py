"""The H5MD writer: layout, round trip, validation, MDAnalysis compatibility, crash safety."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

import granflow.readers as readers
from granflow.errors import TrajectoryFormatError
from granflow.h5md import TrajectoryWriter, n_frames, read_checkpoint

N = 6


def _writer(path, n=N, **kw):
    args = dict(
        radius=np.full(n, 1.5e-3),
        mass=np.full(n, 3.5e-5),
        species=np.zeros(n, dtype=np.int32),
        scene_json=json.dumps({"kind": "test", "n": N}),
        parameters={
            "dt": 1.23e-6,
            "bead_diameter": 3e-3,
            "gravity": [0.0, 0.0, -9.81],
            "drum_radius": None,
        },
        period=0.024,
        box_edges=[0.15, 0.024, 0.15],
        angular_velocity=True,
    )
    args.update(kw)
    return TrajectoryWriter(path, **args)


def _frame(k, n_pairs=None, n_wall=None, n=N):
    """Deterministic snapshot k of n beads: arrays are functions of k, contact counts vary."""
    rng = np.random.default_rng(k)
    m = (k % 4) + 1 if n_pairs is None else n_pairs
    kw = (k % 3) if n_wall is None else n_wall
    x = rng.normal(size=(n, 3))
    every = np.array([(a, b) for a in range(n) for b in range(a + 1, n)], dtype=np.int32)
    pairs = every[np.sort(rng.choice(len(every), size=m, replace=False))]  # sorted, unique
    return dict(
        position=x,
        velocity=rng.normal(size=(n, 3)),
        force=rng.normal(size=(n, 3)),
        angular_velocity=rng.normal(size=(n, 3)),
        pairs=pairs,
        pair_force=rng.normal(size=(m, 3)),
        pair_branch=x[pairs[:, 0]] - x[pairs[:, 1]],
        wall_bead=rng.integers(0, n, kw),
        wall_id=np.full(kw, -1),
        wall_force=rng.normal(size=(kw, 3)),
        wall_branch=rng.normal(size=(kw, 3)),
        observables=dict(
            kinetic_energy=float(k),
            contact_count=m,
            wall_contact_count=kw,
            head=float(x[:, 2].max()),
            shoulder=np.nan,
            centre_of_mass=x.mean(axis=0),
        ),
    )


def _write(path, n, **kw):
    with _writer(path, **kw) as w:
        for k in range(n):
            w.append(100 * k, 1e-4 * k, **_frame(k))
            w.write_checkpoint(
                {
                    "step": 100 * k,
                    "time": 1e-4 * k,
                    "position": _frame(k)["position"],
                    "history": np.arange(3 * k, dtype=float).reshape(k, 3),
                }
            )
    return path


def test_layout_is_h5md_1_1_with_units_and_links(tmp_path):
    path = _write(tmp_path / "run.h5", 3)
    with h5py.File(path) as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/creator"].attrs["name"] == "granflow"
        assert f["h5md/modules/units"].attrs["system"] == "SI"
        assert list(f["h5md/modules/granflow"].attrs["version"]) == [1, 0]
        beads = f["particles/beads"]
        assert beads["box"].attrs["dimension"] == 3
        assert list(beads["box"].attrs["boundary"]) == ["none", "periodic", "none"]
        # every step/time is the same HDF5 object: one commit point for the file
        ref_step, ref_time = beads["position/step"].id, beads["position/time"].id
        series = [
            "particles/beads/velocity",
            "particles/beads/force",
            "particles/beads/angular_velocity",
            "particles/beads/box/edges",
            "contacts/bead_bead",
            "contacts/bead_wall",
            *[f"observables/{k}" for k in f["observables"]],
        ]
        for name in series:
            assert f[name]["step"].id == ref_step, name
            assert f[name]["time"].id == ref_time, name
        # unit attribute on every dataset
        missing = []
        f.visititems(
            lambda name, obj: (
                missing.append(name)
                if isinstance(obj, h5py.Dataset)
                and "unit" not in obj.attrs
                and not name.startswith(("granflow/", "parameters/"))
                else None
            )
        )
        assert missing == []
        assert beads["position/value"].attrs["unit"] == "m"
        assert beads["velocity/value"].attrs["unit"] == "m s-1"
        assert beads["force/value"].attrs["unit"] == "N"
        assert beads["position/time"].attrs["unit"] == "s"
        assert f["observables/kinetic_energy/value"].attrs["unit"] == "J"
        # one frame per chunk, compressed
        pos = beads["position/value"]
        assert pos.chunks == (1, N, 3) and pos.compression == "gzip"
        assert beads["box/edges/value"].shape == (3, 3)
        p = f["parameters"].attrs
        assert p["dt"] == 1.23e-6 and p["period"] == 0.024 and "drum_radius" not in p
        assert "granflow_version" in p
        assert json.loads(f["parameters/scene"].asstr()[()]) == {"kind": "test", "n": N}


def test_round_trip_and_ragged_contacts(tmp_path):
    path = _write(tmp_path / "run.h5", 7)
    with h5py.File(path) as f:
        assert f["particles/beads/position/step"][()].tolist() == [100 * k for k in range(7)]
        cc = f["contacts/bead_bead"]
        wc = f["contacts/bead_wall"]
        # offsets are the running sum of counts (ragged rows are contiguous, in order)
        for g in (cc, wc):
            count, offset = g["count"][()], g["offset"][()]
            assert offset.tolist() == np.concatenate([[0], np.cumsum(count)[:-1]]).tolist()
            assert g["force"].shape[0] == count.sum()
        for k in range(7):
            ref = _frame(k)
            for name in ("position", "velocity", "force", "angular_velocity"):
                np.testing.assert_array_equal(f[f"particles/beads/{name}/value"][k], ref[name])
            o, c = cc["offset"][k], cc["count"][k]
            np.testing.assert_array_equal(cc["pairs"][o : o + c], ref["pairs"])
            np.testing.assert_array_equal(cc["force"][o : o + c], ref["pair_force"])
            np.testing.assert_array_equal(cc["branch"][o : o + c], ref["pair_branch"])
            o, c = wc["offset"][k], wc["count"][k]
            np.testing.assert_array_equal(wc["bead"][o : o + c], ref["wall_bead"])
            np.testing.assert_array_equal(wc["wall"][o : o + c], ref["wall_id"])
            np.testing.assert_array_equal(
                f["observables/centre_of_mass/value"][k], ref["observables"]["centre_of_mass"]
            )
            assert f["observables/contact_count/value"][k] == ref["observables"]["contact_count"]
            assert np.isnan(f["observables/shoulder/value"][k])
    state = read_checkpoint(path)
    assert state["step"] == 600 and state["time"] == pytest.approx(6e-4)
    np.testing.assert_array_equal(state["position"], _frame(6)["position"])
    assert state["history"].shape == (6, 3)  # resized in place as the pair list grows


def test_box_edges_from_beads_without_period(tmp_path):
    path = tmp_path / "free.h5"
    with _writer(path, period=None, box_edges=None) as w:
        fr = _frame(0)
        w.append(0, 0.0, **fr)
    with h5py.File(path) as f:
        assert list(f["particles/beads/box"].attrs["boundary"]) == ["none"] * 3
        x = fr["position"]
        np.testing.assert_allclose(
            f["particles/beads/box/edges/value"][0], x.max(0) - x.min(0) + 3e-3, rtol=1e-12
        )


def test_refuses_to_overwrite(tmp_path):
    path = _write(tmp_path / "run.h5", 1)
    with pytest.raises(FileExistsError, match=r"run\.h5: file already exists; pass overwrite=True"):
        _writer(path)
    _writer(path, overwrite=True).close()
    assert n_frames(path) == 0


@pytest.mark.parametrize(
    "change, exc, match",
    [
        (
            dict(position=np.zeros((N + 1, 3))),
            ValueError,
            r"position has shape \(7, 3\); expected \(6, 3\)",
        ),
        (
            dict(velocity=np.zeros((N, 3), dtype=complex)),
            TypeError,
            "velocity has dtype complex128; expected a real float",
        ),
        (
            dict(pairs=np.zeros((2, 3), int)),
            ValueError,
            r"pairs has shape \(2, 3\); expected \(M, 2\)",
        ),
        (dict(pairs=np.array([[0, N]])), ValueError, r"pairs holds 1 value\(s\) outside \[0, 6\)"),
        (
            dict(pairs=np.zeros((2, 2), float) + 0.5),
            TypeError,
            "pairs has dtype float64; expected an integer",
        ),
        (
            dict(pairs=np.array([[0, 1], [3, 2]])),
            ValueError,
            r"pairs row 1 is \[3, 2\]: each pair must be listed once",
        ),
        (
            dict(pairs=np.array([[0, 2], [0, 1]])),
            ValueError,
            r"pairs rows 0 and 1 \(\[0, 2\], \[0, 1\]\) are out of order",
        ),
        (dict(pairs=np.array([[1, 2], [1, 2]])), ValueError, r"are out of order or repeated"),
        (
            dict(force=np.full((N, 3), np.nan)),
            ValueError,
            "force at step 0 is not finite for 6 bead",
        ),
        (
            dict(pair_force=np.zeros((9, 3))),
            ValueError,
            r"pair_force \(for \d pairs\) has shape \(9, 3\)",
        ),
        (
            dict(wall_id=np.full(5, -2)),
            ValueError,
            r"wall_id \(for \d wall contacts\) has shape \(5,\)",
        ),
        (dict(angular_velocity=None), ValueError, "angular_velocity is missing"),
        (
            dict(observables={"kinetic_energy": 1.0}),
            ValueError,
            r"observables lack \['contact_count'",
        ),
    ],
)
def test_append_validates_input(tmp_path, change, exc, match):
    with _writer(tmp_path / "run.h5") as w:
        frame = _frame(1)
        frame.update(change)
        with pytest.raises(exc, match=match):
            w.append(0, 0.0, **frame)
        # a rejected snapshot writes nothing, and the next good one is frame 0
        w.append(0, 0.0, **_frame(0))
        assert w.n_frames == 1
    assert n_frames(tmp_path / "run.h5") == 1


def test_append_refuses_steps_out_of_order_and_bad_observables(tmp_path):
    with _writer(tmp_path / "run.h5", angular_velocity=False) as w:
        fr = _frame(0)
        fr.pop("angular_velocity")
        w.append(10, 0.1, **fr)
        with pytest.raises(ValueError, match="step 10 is not after the last written step 10"):
            w.append(10, 0.2, **fr)
        with pytest.raises(ValueError, match="time 0.05 s at step 20 is before"):
            w.append(20, 0.05, **fr)
        with pytest.raises(ValueError, match="angular_velocity was given but this trajectory"):
            w.append(20, 0.2, angular_velocity=np.zeros((N, 3)), **fr)
        extra = dict(fr, observables=dict(fr["observables"], pressure=1.0))
        with pytest.raises(ValueError, match=r"observables \[.*'pressure'.*\] differ from those"):
            w.append(20, 0.2, **extra)
        with pytest.raises(
            ValueError, match="checkpoint step 5 differs from the last snapshot's step 10"
        ):
            w.write_checkpoint({"step": 5})
    with pytest.raises(ValueError, match="trajectory writer is closed"):
        w.append(30, 0.3, **fr)


def test_extra_observables_with_units(tmp_path):
    path = tmp_path / "run.h5"
    with _writer(path, observable_units={"drum_torque": "N m"}) as w:
        for k in range(2):
            fr = _frame(k)
            fr["observables"].update(drum_torque=0.5 * k, slip=np.arange(4) * k)
            w.append(k, k * 1e-3, **fr)
    with h5py.File(path) as f:
        assert f["observables/drum_torque/value"].attrs["unit"] == "N m"
        assert f["observables/slip/value"].attrs["unit"] == "1"
        np.testing.assert_array_equal(f["observables/slip/value"][1], np.arange(4))


def test_constructor_validation(tmp_path):
    with pytest.raises(ValueError, match="radius must be finite and > 0"):
        _writer(tmp_path / "a.h5", radius=np.r_[1e-3, 0.0, np.ones(N - 2)])
    with pytest.raises(ValueError, match=r"mass has shape \(5,\); expected \(6,\)"):
        _writer(tmp_path / "a.h5", mass=np.ones(N - 1))
    with pytest.raises(ValueError, match="period must be a positive length"):
        _writer(tmp_path / "a.h5", period=-1.0)
    with pytest.raises(ValueError, match="compression='zstd' is not one of"):
        _writer(tmp_path / "a.h5", compression="zstd")
    with pytest.raises(TypeError, match=r"parameters\['bad'\] = .* cannot be stored"):
        _writer(tmp_path / "b.h5", parameters={"bad": {"a": 1}})
    assert not (tmp_path / "b.h5").exists()  # no half-made file left to block a retry
    assert not (tmp_path / "a.h5").exists()


@pytest.mark.parametrize("compression", ["none", "lzf", ("gzip", 4)])
def test_compression_choices_round_trip(tmp_path, compression):
    path = _write(tmp_path / "run.h5", 2, compression=compression)
    with h5py.File(path) as f:
        np.testing.assert_array_equal(f["particles/beads/force/value"][1], _frame(1)["force"])


def test_resume_continues_and_drops_frames_after_checkpoint(tmp_path):
    path = tmp_path / "run.h5"
    with _writer(path) as w:
        for k in range(4):
            w.append(100 * k, 1e-4 * k, **_frame(k))
            if k < 3:  # the 4th frame is written but its checkpoint is not: it is redone
                w.write_checkpoint({"step": 100 * k, "seed_state": k, "x": _frame(k)["position"]})
    w = TrajectoryWriter.resume(path)
    assert (w.n_frames, w.last_step) == (3, 200)
    assert w.checkpoint["seed_state"] == 2
    assert json.loads(w.scene_json)["kind"] == "test"
    assert w.parameters["dt"] == 1.23e-6
    for k in range(3, 6):
        w.append(100 * k, 1e-4 * k, **_frame(k))
        w.write_checkpoint({"step": 100 * k, "seed_state": k, "x": _frame(k)["position"]})
    w.close()
    # identical to an uninterrupted run
    ref = _write(tmp_path / "ref.h5", 6)
    with h5py.File(path) as a, h5py.File(ref) as b:
        for name in (
            "particles/beads/position/value",
            "particles/beads/position/step",
            "contacts/bead_bead/pairs",
            "contacts/bead_bead/offset",
            "contacts/bead_wall/force",
            "observables/head/value",
        ):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)


def test_resume_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.h5: no such trajectory file"):
        TrajectoryWriter.resume(tmp_path / "nope.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(TrajectoryFormatError, match="junk.h5: cannot be opened as an HDF5 file"):
        TrajectoryWriter.resume(tmp_path / "junk.h5")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.create_group("h5md")
    with pytest.raises(TrajectoryFormatError, match="not a granflow trajectory"):
        TrajectoryWriter.resume(tmp_path / "other.h5")
    with _writer(tmp_path / "nock.h5") as w:
        w.append(0, 0.0, **_frame(0))
    with pytest.raises(TrajectoryFormatError, match="holds no complete checkpoint"):
        TrajectoryWriter.resume(tmp_path / "nock.h5")


class _SIH5MDReader:
    """Built lazily: MDAnalysis's stock H5MDReader plus the SI length unit 'm'."""

    @staticmethod
    def make():
        from MDAnalysis.coordinates.H5MD import H5MDReader

        class SIReader(H5MDReader):
            format = "GRANFLOW_TEST_H5MD_SI"
            _unit_translation = {
                **H5MDReader._unit_translation,
                "length": {**H5MDReader._unit_translation["length"], "m": "m"},
            }

        return SIReader


def test_mdanalysis_h5md_reader_reads_the_same_positions(tmp_path):
    import MDAnalysis as mda
    from MDAnalysis.coordinates.H5MD import H5MDReader

    path = _write(tmp_path / "run.h5", 4)
    # the stock reader refuses SI lengths whatever convert_units says (its table lacks 'm')
    with pytest.raises(RuntimeError, match="length unit 'm' is not recognized"):
        H5MDReader(str(path), convert_units=False)
    # and without a topology it looks for /particles/trajectory
    with pytest.raises(KeyError, match="trajectory"):
        H5MDReader.parse_n_atoms(str(path))
    # with 'm' known and a topology of N atoms, MDAnalysis's H5MD machinery reads the file
    reader_cls = _SIH5MDReader.make()
    u = mda.Universe.empty(N, trajectory=False)
    u.load_new(str(path), format=reader_cls, convert_units=False)
    assert u.trajectory.n_frames == 4
    with h5py.File(path) as f:
        for ts in u.trajectory:
            k = ts.frame
            np.testing.assert_allclose(
                ts.positions, f["particles/beads/position/value"][k], rtol=1e-6
            )
            np.testing.assert_allclose(
                ts.velocities, f["particles/beads/velocity/value"][k], rtol=1e-6
            )
            np.testing.assert_allclose(ts.forces, f["particles/beads/force/value"][k], rtol=1e-6)
            assert ts.time == pytest.approx(1e-4 * k)
            assert ts.data["step"] == 100 * k
            np.testing.assert_allclose(ts.dimensions[:3], [0.15, 0.024, 0.15], rtol=1e-6)
            assert ts.data["kinetic_energy"] == k


_KILLED_WRITER = textwrap.dedent(
    """
    import sys, numpy as np
    sys.path.insert(0, {tests!r})
    from test_h5md import _writer, _frame
    w = _writer(sys.argv[1], n=64, overwrite=True)
    k = 0
    while True:
        fr = _frame(k % 7, n_pairs=500 + 37 * (k % 5), n_wall=50, n=64)
        w.append(100 * k, 1e-4 * k, **fr)
        w.write_checkpoint({{"step": 100 * k, "k": k, "x": fr["position"],
                            "pairs": fr["pairs"]}})
        if k == 2:
            print("ready", flush=True)
        k += 1
    """
)


@pytest.mark.parametrize("delay", [0.0, 0.13, 0.31, 0.57])
def test_killed_writer_leaves_a_valid_resumable_file(tmp_path, delay):
    """SIGKILL a writer subprocess mid-run: the file opens, frames are consistent, resume works."""
    path = tmp_path / "killed.h5"
    script = tmp_path / "writer.py"
    script.write_text(_KILLED_WRITER.format(tests=os.path.dirname(__file__)))
    proc = subprocess.Popen(
        [sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    with h5py.File(path) as f:
        t = f["particles/beads/position/step"].shape[0]
        assert t >= 3
        assert f["particles/beads/position/time"].shape[0] == t
        # every other series holds the t committed frames, maybe one partial frame more
        for name in ("position", "velocity", "force", "angular_velocity", "box/edges"):
            assert f[f"particles/beads/{name}/value"].shape[0] in (t, t + 1), name
        off, cnt = f["contacts/bead_bead/offset"][:t], f["contacts/bead_bead/count"][:t]
        assert f["contacts/bead_bead/pairs"].shape[0] >= off[-1] + cnt[-1]
        for k in range(t):
            ref = _frame(k % 7, n_pairs=500 + 37 * (k % 5), n_wall=50, n=64)
            np.testing.assert_array_equal(f["particles/beads/position/value"][k], ref["position"])
            np.testing.assert_array_equal(
                f["contacts/bead_bead/pairs"][off[k] : off[k] + cnt[k]], ref["pairs"]
            )
    w = TrajectoryWriter.resume(path)
    try:
        k = w.checkpoint["k"]
        assert w.n_frames == k + 1 and w.last_step == 100 * k and w.n_frames in (t - 1, t)
        np.testing.assert_array_equal(w.checkpoint["x"], _frame(k % 7, n=64)["position"])
        fr = _frame((k + 1) % 7, n_pairs=500 + 37 * ((k + 1) % 5), n_wall=50, n=64)
        w.append(100 * (k + 1), 1e-4 * (k + 1), **fr)
        w.write_checkpoint(
            {"step": 100 * (k + 1), "k": k + 1, "x": fr["position"], "pairs": fr["pairs"]}
        )
    finally:
        w.close()
    with h5py.File(path) as f:
        t2 = f["particles/beads/position/step"].shape[0]
        assert t2 == k + 2
        for name in ("position", "velocity", "force", "angular_velocity", "box/edges"):
            assert f[f"particles/beads/{name}/value"].shape[0] == t2
        cc = f["contacts/bead_bead"]
        assert cc["pairs"].shape[0] == cc["offset"][-1] + cc["count"][-1]
        np.testing.assert_array_equal(cc["pairs"][cc["offset"][-1] :], fr["pairs"])


def test_granflow_reader_reads_what_the_writer_wrote(tmp_path):
    """The writer and granflow.readers agree on the layout (positions, contacts, frames)."""
    path = _write(tmp_path / "run.h5", 3)
    u = readers.universe(str(path))
    assert u.trajectory.n_frames == 3
    for ts in u.trajectory:
        ref = _frame(ts.frame)
        # MDAnalysis stores float32 coordinates: compare at float32 resolution
        np.testing.assert_allclose(ts.positions, ref["position"], rtol=1e-6, atol=1e-7)
        c = readers.contacts(str(path), ts.frame)
        np.testing.assert_array_equal(c.pairs, ref["pairs"])
        np.testing.assert_array_equal(c.force, ref["pair_force"])
        np.testing.assert_array_equal(c.wall_bead, ref["wall_bead"])


@pytest.mark.parametrize("damage", ["link_missing", "newest_slot_incomplete", "partial_frame"])
def test_resume_from_each_kill_window(tmp_path, damage):
    """Reproduce, deterministically, the file a kill leaves in each window of a snapshot."""
    path = _write(tmp_path / "run.h5", 4)  # frames 0..3, checkpoints alternate slots
    with h5py.File(path, "r+") as f:
        if damage == "link_missing":  # killed between deleting and re-creating the link
            del f["granflow/checkpoint"]
        elif damage == "newest_slot_incomplete":  # killed while the newest slot was written
            slot = f.get("granflow/checkpoint", getlink=True).path
            f[slot].attrs["complete"] = False
        else:  # killed after the series of frame 4 were extended, before step/time
            for name in ("position", "velocity", "force", "angular_velocity"):
                ds = f[f"particles/beads/{name}/value"]
                ds.resize(5, axis=0)
                ds[4] = 7.0
            cc = f["contacts/bead_bead"]
            cc["offset"].resize(5, axis=0)
            cc["pairs"].resize(cc["pairs"].shape[0] + 3, axis=0)
    w = TrajectoryWriter.resume(path)
    expect = 2 if damage == "newest_slot_incomplete" else 3
    try:
        assert w.last_step == 100 * expect and w.n_frames == expect + 1
        assert w.checkpoint["step"] == 100 * expect
        np.testing.assert_array_equal(w.checkpoint["position"], _frame(expect)["position"])
        # the file is cut back to the checkpoint and can go on from there
        k = expect + 1
        w.append(100 * k, 1e-4 * k, **_frame(k))
        w.write_checkpoint({"step": 100 * k, "time": 1e-4 * k, "position": _frame(k)["position"]})
    finally:
        w.close()
    with h5py.File(path) as f:
        assert f["particles/beads/position/step"][()].tolist() == [100 * j for j in range(k + 1)]
        assert f["particles/beads/position/value"].shape[0] == k + 1
        cc = f["contacts/bead_bead"]
        assert cc["offset"].shape[0] == k + 1
        assert cc["pairs"].shape[0] == cc["offset"][-1] + cc["count"][-1]
        np.testing.assert_array_equal(f["particles/beads/position/value"][k], _frame(k)["position"])
        target = f.get("granflow/checkpoint", getlink=True).path
        assert f[target].attrs["complete"] and f[target].attrs["checkpoint_step"] == 100 * k
    assert read_checkpoint(path)["step"] == 100 * k
