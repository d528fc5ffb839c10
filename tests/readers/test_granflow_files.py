"""Files from granflow's own writer and engine open and satisfy the contract."""

from __future__ import annotations

import json

import numpy as np

import granflow
import granflow.fields as fields
import granflow.readers as gr

from .test_open import check_contract

N = 30
D = 3e-3


def _writer_file(path, n_frames=3, seed=0):
    from granflow.h5md import TrajectoryWriter

    rng = np.random.default_rng(seed)
    R, period = 0.03, 0.012
    radius = np.full(N, D / 2)
    mass = np.full(N, 2500 * np.pi / 6 * D**3)
    frames = []
    with TrajectoryWriter(
        path,
        radius=radius,
        mass=mass,
        species=np.zeros(N, np.int32),
        scene_json=json.dumps({"test": True}),
        parameters={
            "bead_diameter": D,
            "particle_density": 2500.0,
            "period": period,
            "drum_radius": R,
            "drum_rpm": 10.0,
            "gravity": [0.0, 0.0, -9.81],
            "dt": 1e-6,
        },
        period=period,
        box_edges=[2 * R, period, 2 * R],
        angular_velocity=False,
    ) as w:
        for k in range(n_frames):
            x = np.c_[
                rng.uniform(-0.015, 0.015, N),
                rng.uniform(0, period, N),
                rng.uniform(-0.015, 0.015, N),
            ]
            v = rng.normal(scale=0.05, size=(N, 3))
            pairs = np.array([[0, 1], [2, 5], [7, 20]], np.int32)
            br = x[pairs[:, 0]] - x[pairs[:, 1]]
            br[:, 1] -= period * np.round(br[:, 1] / period)
            pf = 0.5 * br
            wb = np.array([3, 4])
            wf = np.array([[0.0, 0.0, 1e-3], [1e-3, 0.0, 0.0]])
            wbr = np.array([[0.0, 0.0, D / 2], [D / 2, 0.0, 0.0]])
            frame = dict(
                position=x,
                velocity=v,
                force=np.zeros((N, 3)),
                pairs=pairs,
                pair_force=pf,
                pair_branch=br,
                wall_bead=wb,
                wall_id=np.full(2, -1),
                wall_force=wf,
                wall_branch=wbr,
                observables=dict(
                    kinetic_energy=0.0,
                    contact_count=3,
                    wall_contact_count=2,
                    head=float(x[:, 2].max()),
                    shoulder=np.nan,
                    centre_of_mass=x.mean(0),
                ),
            )
            w.append(100 * k, 1e-4 * k, **frame)
            frames.append(frame)
    return frames


def test_trajectory_writer_file(tmp_path):
    path = tmp_path / "w.h5"
    frames = _writer_file(path)
    u = gr.universe(path)
    assert u.trajectory.n_frames == 3 and len(u.atoms) == N
    for k, ts in enumerate(u.trajectory):
        np.testing.assert_array_equal(ts.positions, frames[k]["position"].astype(np.float32))
        c = ts.data["contacts"]
        np.testing.assert_array_equal(c.pairs, frames[k]["pairs"])
        np.testing.assert_array_equal(c.force, frames[k]["pair_force"])
        np.testing.assert_array_equal(c.wall_bead, frames[k]["wall_bead"])
        np.testing.assert_array_equal(c.wall_branch, frames[k]["wall_branch"])
    ds = granflow.open(path)
    check_contract(ds)
    f = ds.isel(time=2).load()
    fr = frames[2]
    # total virial over the partition: bead-bead plus bead-wall records
    virial = np.einsum("mi,mj->ij", fr["pair_force"], fr["pair_branch"]) + np.einsum(
        "mi,mj->ij", fr["wall_force"], fr["wall_branch"]
    )
    np.testing.assert_allclose(
        (f.stress_contact * f.bin_volume).sum(["x", "z"]).values, -virial, rtol=1e-12, atol=1e-20
    )
    assert int(f["bead_count"].sum()) == N
    # without the wall records only the pairs count
    f2 = granflow.open(path, wall_contacts=False).isel(time=2).load()
    np.testing.assert_allclose(
        (f2.stress_contact * f2.bin_volume).sum(["x", "z"]).values,
        -np.einsum("mi,mj->ij", fr["pair_force"], fr["pair_branch"]),
        rtol=1e-12,
        atol=1e-20,
    )


def test_pool_on_open_result(tmp_path):
    """granflow.fields.pool on a lazily opened file equals binning the frames together."""
    path = tmp_path / "w.h5"
    _writer_file(path, n_frames=4)
    ds = granflow.open(path)
    pooled = fields.pool(ds, time=2)
    sums = ds["moment_mass"].values
    np.testing.assert_allclose(
        pooled["moment_mass"].values,
        sums[0:2].sum(0, keepdims=True).tolist() + sums[2:4].sum(0, keepdims=True).tolist(),
        rtol=1e-14,
    )
    np.testing.assert_allclose(
        pooled["density"].values[0], (sums[0] + sums[1]) / (2 * ds.bin_volume.values), rtol=1e-14
    )


def test_tiny_simulation_opens(tmp_path):
    """A real (tiny) engine run: ~2 s warm, ~30 s with a cold numba cache (DEM compile)."""
    scene = granflow.Scene.drum(rpm=35, drum_diameter=0.03, drum_length=0.012, fill=0.3)
    out = tmp_path / "run.h5"
    granflow.simulate(scene, out, duration=0.004, snapshot_every=500, progress=False)
    ds = granflow.open(out)
    check_contract(ds)
    last = ds.isel(time=-1).load()
    u = gr.universe(out)
    assert int(last["bead_count"].sum()) == len(u.atoms)
    import h5py

    with h5py.File(out) as f:
        if "angular_velocity" in f["particles/beads"]:  # scenes with friction
            np.testing.assert_array_equal(
                u.trajectory[-1].data["angular_velocity"],
                f["particles/beads/angular_velocity/value"][len(ds.time) - 1],
            )
    np.testing.assert_allclose(
        (last.density * last.bin_volume).sum().item(), u.atoms.masses.sum(), rtol=1e-12
    )
