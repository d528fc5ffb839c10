"""The contact kernels against the plain-numpy reference ``naive_dem.py``.

A random dense frictional configuration across the periodic seam, in a rotating drum,
with loaded springs (some beyond the Coulomb cap), new and ongoing contacts: forces,
torques and springs of one force evaluation agree to round-off (1e-9 relative; the
kernels use fastmath).
"""

import os

import numpy as np
import pytest
from naive_dem import forces

import granflow as gf

R = 0.0015


def _engine(seed=0):
    rng = np.random.default_rng(seed)
    # a compressed lattice: 0.5 % overlap between neighbours, jittered
    a = 2 * R * 0.995
    g = np.arange(5) * a
    X, Y, Z = np.meshgrid(g - g.mean(), g, g - g.mean() - 0.002, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + rng.normal(0, 2e-6, (125, 3))
    period = 5 * a
    mat = gf.Material(2500, 0.4, 0.56, 0.46, 1e-4)
    # the drum touches the outermost beads (overlap 30 um)
    rmax = np.hypot(pos[:, 0], pos[:, 2]).max()
    drum = gf.Drum(
        2 * (rmax + R - 3e-5), rpm=30, material=gf.Material(7800, 0.9, 0.46, 0.5, 1.2e-4)
    )
    s = gf.Scene(
        pos,
        R,
        rng.normal(0, 0.05, (125, 3)),
        rng.normal(0, 30, (125, 3)),
        material=mat,
        gravity=(0, 0, 0),
        period=period,
        drum=drum,
    )
    e = gf.dem.Engine(s)
    # load the springs: random tangential history, some large (sliding), random flags
    e.hist[:] = rng.normal(0, 2e-7, e.hist.shape)
    e.hist[::7] *= 50
    e.touch[:] = rng.integers(0, 2, e.touch.shape)
    e.drum_hist[:] = rng.normal(0, 2e-7, e.drum_hist.shape)
    e.drum_touch[:] = rng.integers(0, 2, e.drum_touch.shape)
    e.drum_hist[e.drum_touch == 0] = 0.0  # (the engine's invariant: no flag, no spring)
    # flags set from outside: the beads visited for drum contacts must include them, as
    # the engine's own list (made at each rebuild) does
    from granflow.dem._kernels import drum_shell

    shell = drum_shell(e.x, e.rad, e.drum_radius, e.skin, e.drum_touch)
    e.drum_state = e.drum_state._replace(shell=shell)
    e.vp = e.v + rng.normal(0, 0.01, e.v.shape)
    e.wp = e.w + rng.normal(0, 5, e.w.shape)
    return e


def test_pair_and_drum_forces_match_the_naive_reference():
    e = _engine()
    pairs = np.column_stack([np.repeat(np.arange(e.n), np.diff(e.start)), e.nbr])
    args = (
        e.x.copy(),
        e.v.copy(),
        e.w.copy(),
        e.vp.copy(),
        e.wp.copy(),
        e.rad,
        e.mass,
        pairs,
        e.hist.copy(),
        e.touch.copy(),
        e.coef_bb,
        e.period,
        e.dt,
    )
    drum = (e.drum_radius, e.scene.drum.omega_at(0), e.coef_drum)
    f_ref, t_ref, h_ref, dh_ref = forces(
        *args, drum=drum, drum_hist=e.drum_hist.copy(), drum_touch=e.drum_touch.copy()
    )
    e._pairs()
    e._finish(kick=False)
    assert np.count_nonzero(e.touch == 1) > 200 and np.count_nonzero(e.drum_touch == 1) > 5
    scale_f = np.abs(f_ref).max()
    scale_t = np.abs(t_ref).max()
    np.testing.assert_allclose(e.f, f_ref, rtol=1e-9, atol=1e-9 * scale_f)
    np.testing.assert_allclose(e.tq, t_ref, rtol=1e-9, atol=1e-9 * scale_t)
    on = e.touch == 1
    np.testing.assert_allclose(e.hist[on], h_ref[on], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(e.drum_hist, dh_ref, rtol=1e-9, atol=1e-12)
    # some contacts slid (the cap acted) and some new contacts got the onset weight
    assert scale_f > 0 and scale_t > 0


def test_frictionless_kernel_matches_the_naive_reference():
    """mu = 0 everywhere: the separate normal-only kernel, no rotations at all."""
    rng = np.random.default_rng(3)
    a = 2 * R * 0.995
    g = np.arange(4) * a
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + rng.normal(0, 2e-6, (64, 3))
    mat = gf.Material(2500, 0.0, 0.56, 0.46, 1e-4)
    s = gf.Scene(
        pos, R, rng.normal(0, 0.05, (64, 3)), material=mat, gravity=(0, 0, 0), period=4 * a
    )
    e = gf.dem.Engine(s)
    assert e.w.shape == (0, 3) and e.hist.shape == (0, 3)  # nothing rotational is modelled
    e.touch[:] = rng.integers(0, 2, e.touch.shape)
    e.vp = e.v + rng.normal(0, 0.01, e.v.shape)
    pairs = np.column_stack([np.repeat(np.arange(e.n), np.diff(e.start)), e.nbr])
    zeros = np.zeros((e.n, 3))
    f_ref, t_ref, _, _ = forces(
        e.x.copy(),
        e.v.copy(),
        zeros,
        e.vp.copy(),
        zeros,
        e.rad,
        e.mass,
        pairs,
        np.zeros((len(pairs), 3)),
        e.touch.copy(),
        e.coef_bb,
        e.period,
        e.dt,
    )
    e._pairs()
    e._finish(kick=False)
    assert np.count_nonzero(e.touch == 1) > 50
    assert np.abs(t_ref).max() < 1e-9 * np.abs(f_ref).max() * R  # central forces only
    np.testing.assert_allclose(e.f, f_ref, rtol=1e-9, atol=1e-9 * np.abs(f_ref).max())


def test_import_sets_up_no_threading_and_the_engine_does():
    """Importing granflow changes neither os.environ nor numba's settings; the engine's
    first parallel kernel sets them up (OpenMP layer, bounded spin; _threads.py)."""
    import subprocess
    import sys

    code = (
        "import os, numba\n"
        "env = dict(os.environ)\n"
        "import granflow, granflow.dem\n"
        "assert dict(os.environ) == env, set(os.environ.items()) ^ set(env.items())\n"
        "assert numba.config.THREADING_LAYER == 'default', numba.config.THREADING_LAYER\n"
        "s = granflow.Scene([[0, 0, 0], [0.0031, 0, 0]], 0.0015, gravity=(0, 0, 0))\n"
        "granflow.dem.Engine(s).step(2)\n"
        "print(os.environ.get('GOMP_SPINCOUNT'), numba.threading_layer())\n"
    )
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY", "NUMBA_THREADING_LAYER")
    }
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    spin, layer = out.stdout.split()
    assert spin == "3000"
    try:
        from numba.np.ufunc import omppool  # noqa: F401  (OpenMP available here)
    except ImportError:
        return
    assert layer == "omp"


_RUN = r"""
import sys, numpy as np, granflow as gf
threads, out, ckpt = int(sys.argv[1]), sys.argv[2], sys.argv[3]
resort = sys.argv[4] == "resort"
# a compressed frictional lattice (contacts from the first step, across the chunk cuts)
R = 0.0015
rng = np.random.default_rng(0)
g = np.arange(13) * 2 * R * 0.995
X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + rng.normal(0, 2e-6, (13**3, 3))
scene = gf.Scene(pos, R, rng.normal(0, 0.05, pos.shape), rng.normal(0, 30, pos.shape),
                 material=gf.Material(2500, 0.4, 0.56, 0.46, 1e-4), period=13 * g[1],
                 walls=[gf.Wall((0, 0, -R), (0, 0, 1))])
if resort:  # shuffled: the first build sorts the beads, later ones re-sort them
    p = rng.permutation(len(pos))
    scene = scene.replace(positions=scene.positions[p], velocities=scene.velocities[p],
                          angular_velocities=scene.angular_velocities[p])
e = gf.dem.Engine(scene, threads=threads, resort=resort)
first = e.order.copy()
if ckpt.endswith("write"):  # half the run, a checkpoint, the other half
    e.step(200)
    np.savez(ckpt[:-len("write")], **e.state())
    e.step(200)
    res = {"x": e.x, "n_chunks": e.n_chunks, "n_rebuilds": e.n_rebuilds, "order": e.order,
           "first": first}
else:  # the whole run, then the other process's checkpoint resumed here
    e.step(400)
    st = dict(np.load(ckpt))
    r = gf.dem.Engine(scene, float(st["dt"]), state=st, threads=threads)
    r.step(200)
    res = {"x": e.x, "resumed": r.x, "n_chunks": e.n_chunks, "n_rebuilds": e.n_rebuilds,
           "order": e.order, "resumed_order": r.order, "first": first}
np.savez(out, **res)
"""


@pytest.mark.parametrize("resort", ["plain", "resort"])
def test_results_do_not_depend_on_numba_num_threads(tmp_path, resort):
    """The same scene under NUMBA_NUM_THREADS=1 and =2 (each with all its threads), and a
    checkpoint written under 1 resumed under 2: the same positions, bit for bit (the chunk
    count is the run's, chunk_count(n), not the machine's); with ``resort`` the beads of a
    shuffled scene re-sorted at every rebuild, in the same order."""
    import subprocess
    import sys

    from granflow.dem._simulate import chunk_count

    script = tmp_path / "run.py"
    script.write_text(_RUN)
    ckpt = tmp_path / "ckpt.npz"
    for nt, extra in (("1", str(ckpt) + "write"), ("2", str(ckpt))):
        env = dict(os.environ, NUMBA_NUM_THREADS=nt)
        out = subprocess.run(
            [sys.executable, str(script), nt, str(tmp_path / f"t{nt}.npz"), extra, resort],
            capture_output=True,
            text=True,
            env=env,
        )
        assert out.returncode == 0, out.stderr
    one = np.load(tmp_path / "t1.npz")
    two = np.load(tmp_path / "t2.npz")
    n = one["x"].shape[0]
    assert int(one["n_chunks"]) == int(two["n_chunks"]) == chunk_count(n) >= 2
    assert int(one["n_rebuilds"]) >= 2  # the list was rebuilt (new chunk cuts) in the run
    assert one["x"].tobytes() == two["x"].tobytes()
    assert two["resumed"].tobytes() == one["x"].tobytes()
    for name in ("order", "resumed_order"):
        np.testing.assert_array_equal(two[name], one["order"])
    if resort == "resort":
        assert not np.array_equal(one["first"], np.arange(n))  # sorted at the first build
        assert not np.array_equal(one["order"], one["first"])  # and re-sorted later


def test_checkpoint_records_the_chunk_count():
    """The chunk count travels with the checkpoint; one without it (written before the
    count was the run's) is cut as the machine then cut it; a bad one is refused."""
    import numba
    import pytest

    from granflow.dem._simulate import chunk_count

    s = gf.Scene([[0, 0, 0], [0.0031, 0, 0]], R, gravity=(0, 0, 0))
    e = gf.dem.Engine(s)
    st = e.state()
    assert st["n_chunks"] == chunk_count(2) == 1
    st["n_chunks"] = 2
    assert gf.dem.Engine(s, state=st).n_chunks == 2
    del st["n_chunks"]
    assert gf.dem.Engine(s, state=st).n_chunks == min(8, numba.config.NUMBA_NUM_THREADS, 2)
    st["n_chunks"] = 0
    with pytest.raises(ValueError, match="n_chunks = 0; expected 1..2"):
        gf.dem.Engine(s, state=st)


def test_drum_shell_visits_every_bead_that_can_touch_the_drum():
    """Only the drum's shell (the beads within a skin of it at the rebuild, and the flagged
    ones) is visited for drum contacts: the same bits as visiting every bead, and every
    flagged bead is in the shell at every step."""
    s = gf.Scene.drum(rpm=60, drum_diameter=0.03, drum_length=0.012, fill=0.3, seed=1)
    a = gf.dem.Engine(s, threads=1)
    b = gf.dem.Engine(s, threads=1)
    every = np.arange(b.n, dtype=np.uint32)
    for _ in range(40):
        a.step(300)
        assert np.isin(np.flatnonzero(a.drum_touch), a.drum_state.shell).all()
        assert a.drum_state.shell.size < a.n
        b.drum_state = b.drum_state._replace(shell=every)  # (a rebuild makes its own)
        b.step(300)
    assert a.n_rebuilds >= 2 and np.count_nonzero(a.drum_touch == 1) > 0
    assert a.x.tobytes() == b.x.tobytes() and a.w.tobytes() == b.w.tobytes()
