"""The MDAnalysis reader and H5MDSource: streaming, SI units, contacts, analyses."""

from __future__ import annotations

import h5py
import MDAnalysis as mda
import numpy as np
import pytest

import granflow.readers as gr
from granflow.readers import GranflowReader, H5MDSource

from .synthetic import DENSITY, DIAMETER, PERIOD, drum_parameters, random_beads, write_trajectory


def _traj(path, n_frames=4, n=50, seed=1, **kw):
    rng = np.random.default_rng(seed)
    pos = np.empty((n_frames, n, 3))
    vel = rng.normal(size=(n_frames, n, 3))
    for t in range(n_frames):
        pos[t], radius, mass = random_beads(rng, n)
    # contacts: frame t has t + 1 records, values encode (frame, record) for checking
    contacts = []
    walls = []
    for t in range(n_frames):
        m = t + 1
        pairs = np.stack([np.arange(m), np.arange(m) + 1], axis=1)
        force = np.full((m, 3), float(t)) + np.arange(m)[:, None]
        branch = pos[t, pairs[:, 0]] - pos[t, pairs[:, 1]]
        contacts.append((pairs, force, branch))
        walls.append(
            (
                np.array([t]),
                np.array([-1]),
                np.array([[0.0, 0.0, t + 0.5]]),
                np.array([[0.0, 0.0, -DIAMETER / 2]]),
            )
        )
    write_trajectory(
        path,
        pos,
        vel,
        radius,
        mass,
        contacts=contacts,
        wall_contacts=walls,
        force=vel * 2.0,
        parameters=drum_parameters(),
        observables={"kinetic_energy": np.arange(n_frames) * 1.5},
        **kw,
    )
    return pos, vel, radius, mass, contacts


def test_universe_matches_h5py_and_streams_frames(tmp_path):
    path = tmp_path / "t.h5"
    pos, vel, radius, mass, _ = _traj(path)
    u = gr.universe(path)
    assert len(u.atoms) == pos.shape[1]
    assert u.trajectory.n_frames == pos.shape[0]
    assert u.trajectory.units == {"time": "s", "length": "m", "velocity": "m/s", "force": "N"}
    np.testing.assert_array_equal(u.atoms.radii, radius)
    np.testing.assert_array_equal(u.atoms.masses, mass)
    reader = u.trajectory
    with h5py.File(path) as f:
        for t, ts in enumerate(u.trajectory):
            # float32 inside MDAnalysis: equal to h5py's values rounded to float32
            np.testing.assert_array_equal(
                ts.positions, f["particles/beads/position/value"][t].astype(np.float32)
            )
            np.testing.assert_array_equal(ts.velocities, vel[t].astype(np.float32))
            np.testing.assert_array_equal(ts.forces, (2 * vel[t]).astype(np.float32))
            assert ts.time == pytest.approx(0.01 * t)
            assert ts.data["step"] == 100 * t
            assert ts.data["kinetic_energy"] == 1.5 * t
            # streaming: one frame read per timestep, nothing preloaded
            assert reader.source.n_frame_reads == t + 1  # iteration reopens the file
    # full precision path
    np.testing.assert_array_equal(reader.source.read_frame(2)["position"], pos[2])


def test_contacts_alongside_timestep_and_accessor(tmp_path):
    path = tmp_path / "t.h5"
    pos, _, _, _, contacts = _traj(path)
    u = gr.universe(path)
    for t, ts in enumerate(u.trajectory):
        c = ts.data["contacts"]
        assert c.n_pairs == t + 1 and c.frame == t and c.step == 100 * t
        np.testing.assert_array_equal(c.pairs, contacts[t][0])
        np.testing.assert_array_equal(c.force, contacts[t][1])
        np.testing.assert_array_equal(c.branch, contacts[t][2])
        np.testing.assert_array_equal(c.wall_bead, [t])
        np.testing.assert_array_equal(c.wall, [-1])
        np.testing.assert_array_equal(c.wall_force, [[0, 0, t + 0.5]])
    u.trajectory[1]
    c = gr.contacts(u, 3)
    assert c.n_pairs == 4 and u.trajectory.frame == 1  # accessor does not move the frame
    c2 = gr.contacts(path, -1)
    np.testing.assert_array_equal(c2.force, c.force)
    assert gr.contacts(u).frame == 1  # default: the Universe's current frame
    with pytest.raises(TypeError, match=r"give the frame index when reading from a file"):
        gr.contacts(path)


def test_mdanalysis_format_strings_and_analyses_run_unchanged(tmp_path):
    from MDAnalysis.analysis.msd import EinsteinMSD
    from MDAnalysis.analysis.rdf import InterRDF

    path = tmp_path / "t.h5"
    rng = np.random.default_rng(3)
    T, n = 5, 30
    pos0, radius, mass = random_beads(rng, n)
    # beads drifting at constant velocity w: MSD(lag) = |w|^2 (lag dt)^2 exactly
    w = np.array([1e-3, 0.0, 2e-3])
    pos = np.array([pos0 + w * 0.01 * t for t in range(T)])
    pos[:, :, 1] %= PERIOD
    write_trajectory(
        path,
        pos,
        np.broadcast_to(w, pos.shape),
        radius,
        mass,
        parameters=drum_parameters(),
        box_edges=(0.1, PERIOD, 0.1),
    )
    u = mda.Universe(str(path), str(path), format="GRANFLOW", topology_format="GRANFLOW")
    assert isinstance(u.trajectory, GranflowReader)
    msd = EinsteinMSD(u, select="all", msd_type="xz", fft=False).run()
    lag = np.arange(T) * 0.01
    np.testing.assert_allclose(msd.results.timeseries, (w @ w) * lag**2, rtol=1e-5, atol=1e-14)

    # RDF with the y-periodic box: count of pairs within r against a naive minimum-image count
    r_max = 0.03
    rdf = InterRDF(u.atoms, u.atoms, nbins=10, range=(0.0, r_max), exclusion_block=(1, 1)).run()
    naive = 0
    for t in range(T):
        d = pos[t][:, None, :] - pos[t][None, :, :]
        d[..., 1] -= PERIOD * np.round(d[..., 1] / PERIOD)
        r = np.sqrt((d**2).sum(-1))
        naive += np.count_nonzero((r > 0) & (r < r_max))
    # InterRDF counts pairs over all frames (with exclusion_block excluding self pairs)
    assert rdf.results.count.sum() == naive


def test_trailing_partial_frame_is_ignored(tmp_path):
    path = tmp_path / "t.h5"
    pos, *_ = _traj(path, partial_frame=True)
    with h5py.File(path) as f:
        assert f["particles/beads/position/value"].shape[0] == pos.shape[0] + 1
    src = H5MDSource(path)
    assert src.n_frames == pos.shape[0]
    np.testing.assert_array_equal(src.read_frame(-1)["position"], pos[-1])
    with pytest.raises(IndexError, match=r"frame 4 is out of range; the file has 4 frames"):
        src.read_frame(4)
    assert gr.universe(path).trajectory.n_frames == pos.shape[0]


def test_foreign_mdanalysis_written_file_in_si(tmp_path):
    """A file written by MDAnalysis's own H5MDWriter (Angstrom, ps) reads in SI."""
    from MDAnalysis.coordinates.H5MD import H5MDWriter

    rng = np.random.default_rng(5)
    n, T = 20, 3
    u0 = mda.Universe.empty(n, trajectory=True, velocities=True, forces=True)
    path = tmp_path / "mda.h5md"
    pos_A = []
    units = dict(
        timeunit="ps",
        lengthunit="Angstrom",
        velocityunit="Angstrom/ps",
        forceunit="kJ/(mol*Angstrom)",
    )
    with H5MDWriter(str(path), n, velocities=True, forces=True, **units) as w:
        for t in range(T):
            u0.trajectory.ts.positions = rng.uniform(0, 50, (n, 3))
            u0.trajectory.ts.velocities = np.full((n, 3), 3.0)  # A/ps
            u0.trajectory.ts.forces = np.full((n, 3), 1.0)  # kJ/(mol A)
            u0.trajectory.ts.dimensions = [60.0, 60.0, 60.0, 90, 90, 90]
            u0.trajectory.ts.time = 2.0 * t
            u0.trajectory.ts.frame = t
            pos_A.append(u0.trajectory.ts.positions.copy())
            w.write(u0.atoms)
    with h5py.File(path) as f:
        assert "trajectory" in f["particles"]
        assert f["particles/trajectory/position/value"].attrs["unit"] == "Angstrom"
    u = gr.universe(path)
    with pytest.raises(mda.exceptions.NoDataError):
        _ = u.atoms.radii  # the file has no radii: absent, not invented
    for t, ts in enumerate(u.trajectory):
        np.testing.assert_allclose(ts.positions, pos_A[t] * 1e-10, rtol=1e-6)
        np.testing.assert_allclose(ts.velocities, 3.0 * 1e-10 / 1e-12, rtol=1e-6)
        np.testing.assert_allclose(ts.forces, 1e3 / 6.02214076e23 / 1e-10, rtol=1e-6)
        assert ts.time == pytest.approx(2.0e-12 * t)
        np.testing.assert_allclose(ts.dimensions[:3], 60e-10, rtol=1e-6)
    # with a diameter and density the topology gets radii and masses
    u2 = gr.universe(path, bead_diameter=DIAMETER, particle_density=DENSITY)
    np.testing.assert_allclose(u2.atoms.radii, DIAMETER / 2)
    np.testing.assert_allclose(u2.atoms.masses, DENSITY * np.pi / 6 * DIAMETER**3)


def test_source_pickles_and_reopens(tmp_path):
    import pickle

    path = tmp_path / "t.h5"
    pos, *_ = _traj(path)
    u = gr.universe(path)
    u.trajectory[2]
    u2 = pickle.loads(pickle.dumps(u))
    np.testing.assert_array_equal(u2.trajectory.ts.positions, u.trajectory.ts.positions)
    np.testing.assert_array_equal(u2.trajectory[3].positions, pos[3].astype(np.float32))


def test_mdanalysis_parallel_backend(tmp_path):
    """The Universe pickles: MDAnalysis's multiprocessing backend equals the serial run."""
    from MDAnalysis.analysis.rdf import InterRDF

    path = tmp_path / "t.h5"
    _traj(path, n_frames=4, n=60)
    u = gr.universe(path, contacts=False)
    serial = InterRDF(u.atoms, u.atoms, nbins=8, range=(0.0, 0.02), exclusion_block=(1, 1)).run()
    par = InterRDF(u.atoms, u.atoms, nbins=8, range=(0.0, 0.02), exclusion_block=(1, 1)).run(
        backend="multiprocessing", n_workers=2
    )
    np.testing.assert_array_equal(par.results.count, serial.results.count)
    np.testing.assert_allclose(par.results.rdf, serial.results.rdf, rtol=1e-12)


def test_file_held_open_for_writing_by_another_process(tmp_path):
    """A running simulation holds HDF5's write lock: read what it flushed, with a warning."""
    import subprocess
    import sys

    path = tmp_path / "t.h5"
    pos, *_ = _traj(path)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import h5py, sys, time\nf = h5py.File(sys.argv[1], 'r+')\nprint('open', flush=True)\n"
            "sys.stdin.read()\n",
            str(path),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "open"
        with pytest.warns(
            gr.ConcurrentWriteWarning,
            match=r"t\.h5: the file is open for writing by another process",
        ):
            src = H5MDSource(path)
        np.testing.assert_array_equal(src.read_frame(1)["position"], pos[1])
        src.close()
    finally:
        holder.communicate("")


def test_foreign_h5md_fixed_step_and_box(tmp_path):
    """H5MD's other forms: a group not called beads, fixed-interval step/time, a fixed box."""
    path = tmp_path / "other.h5"
    rng = np.random.default_rng(9)
    T, n = 3, 8
    pos_nm = rng.uniform(0, 5, (T, n, 3))
    with h5py.File(path, "w") as f:
        f.create_group("h5md").attrs["version"] = [1, 1]
        g = f.create_group("particles/all")
        box = g.create_group("box")
        box.attrs["dimension"] = 3
        box.attrs["boundary"] = np.array(["periodic"] * 3, dtype="S8")
        box.create_dataset("edges", data=[5.0, 5.0, 5.0]).attrs["unit"] = "nm"
        p = g.create_group("position")
        p.create_dataset("step", data=10)  # every 10 steps
        p["step"].attrs["offset"] = 100
        p.create_dataset("time", data=0.5)  # every 0.5 ps
        p["time"].attrs["unit"] = "ps"
        p.create_dataset("value", data=pos_nm).attrs["unit"] = "nm"
    src = H5MDSource(path)
    assert src.particle_group == "all" and src.n_frames == T
    np.testing.assert_array_equal(src.step, [100, 110, 120])
    np.testing.assert_allclose(src.time, [0.0, 0.5e-12, 1.0e-12])
    np.testing.assert_allclose(src.box(2), [5e-9] * 3)
    np.testing.assert_allclose(src.read_frame(1)["position"], pos_nm[1] * 1e-9, rtol=1e-15)
    u = gr.universe(path)
    np.testing.assert_allclose(
        u.trajectory[2].dimensions, [5e-9, 5e-9, 5e-9, 90, 90, 90], rtol=1e-6
    )
    assert u.trajectory.ts.data["step"] == 120
