"""simulate(): the file it writes, resume, thread-count independence, seeds, scene files."""

import dataclasses

import h5py
import numpy as np
import pytest

import granflow as gf

GLASS = gf.Material(
    density=2500,
    friction=0.5,
    restitution_normal=0.56,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)


def _scene(seed=0, rpm=35):
    return gf.Scene.drum(
        rpm=rpm, drum_diameter=0.03, drum_length=0.012, fill=0.35, seed=seed, speed=0.2
    )


def _frames(path, name="position"):
    with h5py.File(path, "r") as f:
        return f[f"particles/beads/{name}/value"][()]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim") / "run.h5"
    # 80 ms: the beads fall from the initial grid and form a bed (many contacts)
    res = gf.simulate(_scene(), path, duration=0.08, snapshot_every=10000, progress=False)
    return path, res


def test_result_and_frames(run):
    path, res = run
    assert res.n_frames == 5 and res.steps == 40000 and res.steps_run == 40000
    assert res.particle_steps_per_second > 0
    with h5py.File(path, "r") as f:
        assert f["particles/beads/position/step"][()].tolist() == [0, 10000, 20000, 30000, 40000]
        scene = gf.Scene.from_json(
            f["parameters/scene"][()].decode()
            if isinstance(f["parameters/scene"][()], bytes)
            else f["parameters/scene"][()]
        )
        assert scene.n_beads == _scene().n_beads
        assert f["parameters"].attrs["dt"] == pytest.approx(2e-6)
        # frame 0 is the scene itself
        np.testing.assert_array_equal(f["particles/beads/position/value"][0], _scene().positions)


def test_force_per_bead_is_sum_of_listed_contacts(run):
    """Invariant of the file: force = sum of bead-bead (+ on alpha, - on beta) and wall forces."""
    path, _ = run
    with h5py.File(path, "r") as f:
        force = f["particles/beads/force/value"][-1]
        bb, bw = f["contacts/bead_bead"], f["contacts/bead_wall"]
        o, c = int(bb["offset"][-1]), int(bb["count"][-1])
        pairs, pf = bb["pairs"][o : o + c], bb["force"][o : o + c]
        o2, c2 = int(bw["offset"][-1]), int(bw["count"][-1])
        wb, wf = bw["bead"][o2 : o2 + c2], bw["force"][o2 : o2 + c2]
        n = force.shape[0]
        total = np.zeros((n, 3))
        np.add.at(total, pairs[:, 0], pf)
        np.add.at(total, pairs[:, 1], -pf)
        np.add.at(total, wb, wf)
        assert c > 10 and c2 > 5
        np.testing.assert_allclose(total, force, rtol=1e-9, atol=1e-12 * np.abs(force).max())
        # branch is x_alpha - x_beta (minimum image) and its length is about a diameter
        br = bb["branch"][o : o + c]
        assert np.all(np.linalg.norm(br, axis=1) < 0.0031)


def test_resume_equals_uninterrupted(tmp_path):
    full = tmp_path / "full.h5"
    part = tmp_path / "part.h5"
    gf.simulate(_scene(), full, duration=0.004, snapshot_every=500, progress=False)
    first = gf.simulate(_scene(), part, duration=0.002, snapshot_every=500, progress=False)
    assert first.n_frames == 3
    res = gf.simulate(None, part, duration=0.004, resume=True, progress=False)
    assert res.steps_run == 1000 and res.n_frames == 5
    for name in ("position", "velocity", "force", "angular_velocity"):
        np.testing.assert_array_equal(_frames(part, name), _frames(full, name))
    # resuming a finished run does nothing
    again = gf.simulate(None, part, duration=0.004, resume=True, progress=False)
    assert again.steps_run == 0


def test_thread_count_does_not_change_the_run(tmp_path):
    a, b = tmp_path / "t1.h5", tmp_path / "t2.h5"
    gf.simulate(_scene(), a, duration=0.002, snapshot_every=1000, progress=False, threads=1)
    gf.simulate(_scene(), b, duration=0.002, snapshot_every=1000, progress=False, threads=2)
    np.testing.assert_array_equal(_frames(a), _frames(b))
    np.testing.assert_array_equal(_frames(a, "angular_velocity"), _frames(b, "angular_velocity"))


def test_seed_reproducibility():
    np.testing.assert_array_equal(_scene(seed=4).velocities, _scene(seed=4).velocities)
    assert not np.array_equal(_scene(seed=4).velocities, _scene(seed=5).velocities)
    e1, e2 = gf.dem.Engine(_scene(seed=4)), gf.dem.Engine(_scene(seed=4))
    e1.step(300)
    e2.step(300)
    np.testing.assert_array_equal(e1.x, e2.x)


def test_refuses_to_overwrite(run):
    path, _ = run
    with pytest.raises(FileExistsError, match="already exists"):
        gf.simulate(_scene(), path, duration=0.0, progress=False)


def test_scene_round_trips(tmp_path):
    s = _scene().replace(walls=[gf.Wall((0, 0, -0.0149), (0, 0, 1))], no_tension=True)
    for name in ("scene.json", "scene.toml"):
        p = s.to_file(tmp_path / name)
        back = gf.Scene.from_file(p)
        np.testing.assert_array_equal(back.positions, s.positions)
        np.testing.assert_array_equal(back.velocities, s.velocities)
        assert back.drum == s.drum and back.walls == s.walls and back.material == s.material
        assert back.period == s.period and back.no_tension
    back = gf.Scene.from_json(s.to_json())
    np.testing.assert_array_equal(back.radii, s.radii)
    # a hand-written TOML with just Scene.drum arguments
    (tmp_path / "short.toml").write_text("[drum_scene]\nrpm = 14\nfill = 0.3\n")
    short = gf.Scene.from_file(tmp_path / "short.toml")
    assert short.drum.rpm == 14 and short.n_beads == gf.Scene.drum(rpm=14, fill=0.3).n_beads
    with pytest.raises(gf.dem.SceneError, match="unknown scene file type '.yaml'"):
        s.to_file(tmp_path / "scene.yaml")


def test_from_run_continues_the_last_frame(run):
    path, _ = run
    s = gf.Scene.from_run(path, rpm=42)
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(s.positions, f["particles/beads/position/value"][-1])
        np.testing.assert_array_equal(
            s.angular_velocities, f["particles/beads/angular_velocity/value"][-1]
        )
    assert s.drum.rpm == 42 and s.period == 0.012
    s0 = gf.Scene.from_run(path, frame=0)
    np.testing.assert_array_equal(s0.positions, _scene().positions)
    with pytest.raises(gf.dem.SceneError, match="frame 9 out of range; the run has 5 frames"):
        gf.Scene.from_run(path, frame=9)


def test_default_drum_scene_is_the_peers_scene():
    s = gf.Scene.drum()
    # 0.4 x pi 0.075^2 x 0.024 x 0.61 / (pi/6 0.003^3) = 7320
    assert s.n_beads == 7320
    assert s.drum.diameter == 0.15 and s.period == 0.024 and s.drum.rpm == 35
    assert s.material == gf.dem.GLASS and s.drum.material == gf.dem.STEEL


def test_interrupted_run_resumes_to_the_same_result(tmp_path, monkeypatch):
    """A run that dies between snapshots (here: an exception inside stepping, as a kill
    would) leaves a file whose resume equals the uninterrupted run."""
    full, cut = tmp_path / "full.h5", tmp_path / "cut.h5"
    gf.simulate(_scene(), full, duration=0.004, snapshot_every=500, progress=False)
    calls = {"n": 0}
    real_step = gf.dem.Engine._step

    def dying_step(self, n):
        calls["n"] += 1
        if calls["n"] == 4:  # part-way between two snapshots
            real_step(self, n // 2)
            raise KeyboardInterrupt("simulated kill")
        real_step(self, n)

    monkeypatch.setattr(gf.dem.Engine, "_step", dying_step)
    with pytest.raises(KeyboardInterrupt):
        gf.simulate(_scene(), cut, duration=0.004, snapshot_every=500, progress=False)
    monkeypatch.setattr(gf.dem.Engine, "_step", real_step)
    res = gf.simulate(None, cut, duration=0.004, resume=True, progress=False)
    assert 0 < res.steps_run < 2000
    np.testing.assert_array_equal(_frames(cut), _frames(full))
    np.testing.assert_array_equal(_frames(cut, "velocity"), _frames(full, "velocity"))


def test_bead_sorting_is_invisible_in_the_file(tmp_path):
    """simulate steps the beads in cell order; the file is in the scene's order and holds
    the same run as unsorted stepping, to round-off (the sums differ only in order)."""
    order = gf.dem._simulate.cell_order(_scene())
    assert not np.array_equal(order, np.arange(order.size))  # a real permutation
    a, b = tmp_path / "sorted.h5", tmp_path / "plain.h5"
    gf.simulate(_scene(), a, duration=0.002, snapshot_every=500, progress=False)
    gf.simulate(_scene(), b, duration=0.002, snapshot_every=500, progress=False, sort_beads=False)
    np.testing.assert_allclose(_frames(a), _frames(b), rtol=0, atol=1e-12)
    np.testing.assert_allclose(_frames(a, "velocity"), _frames(b, "velocity"), rtol=0, atol=1e-9)
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for name in ("pairs", "force"):
            np.testing.assert_allclose(
                fa[f"contacts/bead_bead/{name}"][()],
                fb[f"contacts/bead_bead/{name}"][()],
                atol=1e-9,
            )


def test_resume_from_a_checkpoint_holding_ended_contacts(tmp_path):
    """Contact flags are 0, 1 or 2 (the step a contact ended): a checkpoint written at such
    a step resumes, and the resumed run equals the uninterrupted one."""
    soft = {"contact_duration": 8e-4}
    scene = gf.Scene.drum(
        rpm=35,
        drum_diameter=0.045,
        drum_length=0.0072,
        seed=1,
        material=dataclasses.replace(gf.dem.GLASS, **soft),
        drum_material=dataclasses.replace(gf.dem.STEEL, **soft),
    )
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    gf.simulate(scene, full, duration=0.06, dt=4e-5, snapshot_every=125, progress=False)
    gf.simulate(scene, part, duration=0.04, dt=4e-5, snapshot_every=125, progress=False)
    state = gf.dem.read_checkpoint(part)
    flags = np.concatenate([np.ravel(state[k]) for k in ("touch", "drum_touch") if k in state])
    assert (flags == 2).any(), "the checkpoint should hold a contact that just ended"
    gf.simulate(None, part, duration=0.06, resume=True, progress=False)
    np.testing.assert_array_equal(_frames(part), _frames(full))
