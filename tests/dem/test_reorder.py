"""Re-sorting the beads by cell at neighbour-list rebuilds (``Engine(resort=True)``, the
default of ``simulate``): the same physics in the scene's bead order, exact resumes.

Tolerances: re-sorting changes only the order of the sums of the forces on each bead (a
bead's pair forces are added in another entry order, some through a chunk's spill), so a
force differs by a few ulp (~1e-16 relative) and the runs separate at the rate a dense
packing amplifies round-off. Measured over 600 steps of the 198-bead soft drum: positions
within 1e-19 m, velocities within 2e-16 m/s. The bounds below (1e-12 m, 1e-9 m/s: 1e-9
of a bead diameter, of a drum's wall speed) leave many orders of magnitude for that
growth over the few hundred steps of each test, and still catch a bead's state handed to
another bead (differences of a bead diameter, 3e-3 m) or a spring with the wrong sign
(which changes the tangential forces at first order: ~1e-4 N here, ~1e-6 m/s per step).
"""

import dataclasses

import h5py
import numpy as np
import pytest

import granflow as gf
from granflow.dem._simulate import cell_order

X_TOL = 1e-12  # m
V_TOL = 1e-9  # m/s


#: a soft drum (tc = 0.8 ms) at dt = tc/20: its beads fall into contacts with each other
#: and the drum within a few hundred steps (~50 list rebuilds in 600 steps)
SOFT = {"contact_duration": 8e-4}
DT = 4e-5


def _drum(seed=1):
    return gf.Scene.drum(
        rpm=35,
        drum_diameter=0.045,
        drum_length=0.0072,
        seed=seed,
        material=dataclasses.replace(gf.dem.GLASS, **SOFT),
        drum_material=dataclasses.replace(gf.dem.STEEL, **SOFT),
    )


def _shuffled(scene, seed=1):
    p = np.random.default_rng(seed).permutation(scene.n_beads)
    return scene.replace(
        positions=scene.positions[p],
        radii=scene.radii[p],
        velocities=scene.velocities[p],
        angular_velocities=scene.angular_velocities[p],
    )


def _box(seed=0):
    """A periodic frictional bed falling onto a flat floor (soft, as :func:`_drum`), in
    shuffled order: the walls' contacts."""
    r = 0.0015
    rng = np.random.default_rng(seed)
    steel = dataclasses.replace(gf.dem.STEEL, **SOFT)
    g = np.arange(6) * 2 * r * 1.02
    X, Y, Z = np.meshgrid(g, g, g[:4], indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel() + r * 1.01])
    pos += rng.normal(0, 2e-5, pos.shape)
    scene = gf.Scene(
        pos,
        r,
        rng.normal(0, 0.01, pos.shape),
        rng.normal(0, 3, pos.shape),
        material=gf.Material(2500, 0.4, 0.56, 0.46, SOFT["contact_duration"]),
        period=6 * g[1],
        walls=[gf.Wall((0, 0, 0), (0, 0, 1), steel), gf.Wall((0, 0, 0.05), (0, 0, -1), steel)],
    )
    return _shuffled(scene, seed + 1)


def _canonical_pairs(pairs, force):
    pairs = pairs.copy()
    force = force.copy()
    flip = pairs[:, 0] > pairs[:, 1]
    pairs[flip] = pairs[flip][:, ::-1]
    force[flip] *= -1.0
    rank = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[rank], force[rank]


@pytest.mark.parametrize("make", [_drum, _box], ids=["drum", "walls"])
def test_resorted_engine_is_the_same_run_in_another_order(make):
    """Engine(resort=True) against the scene's order: the same beads (mapped by
    ``order``), contacts, wall contacts and observables, to round-off."""
    scene = make() if make is _box else _shuffled(make())
    plain = gf.dem.Engine(scene, DT)
    resorted = gf.dem.Engine(scene, DT, resort=True)
    order = resorted.order
    assert not np.array_equal(order, np.arange(scene.n_beads))  # sorted at the first build
    np.testing.assert_array_equal(np.sort(order), np.arange(scene.n_beads))
    first = order.copy()
    for e in (plain, resorted):
        e.step(600)
    assert resorted.n_rebuilds >= 3
    assert not np.array_equal(resorted.order, first)  # re-sorted at a later rebuild
    order = resorted.order
    np.testing.assert_allclose(resorted.x, plain.x[order], rtol=0, atol=X_TOL)
    np.testing.assert_allclose(resorted.v, plain.v[order], rtol=0, atol=V_TOL)
    np.testing.assert_allclose(resorted.w, plain.w[order], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(resorted.rad, plain.rad[order])
    np.testing.assert_array_equal(resorted.mass, plain.mass[order])
    pa, fa = plain.contacts()[:2]
    pb, fb = resorted.contacts()[:2]
    pa, fa = _canonical_pairs(pa, fa)
    pb, fb = _canonical_pairs(order[pb], fb)
    assert pa.shape[0] >= 10
    np.testing.assert_array_equal(pb, pa)
    np.testing.assert_allclose(fb, fa, rtol=1e-7, atol=1e-9)
    wa, ida, wfa = plain.wall_contacts()[:3]
    wb, idb, wfb = resorted.wall_contacts()[:3]
    ra, rb = np.lexsort((ida, wa)), np.lexsort((idb, order[wb]))
    assert wa.size >= 5
    np.testing.assert_array_equal(order[wb][rb], wa[ra])
    np.testing.assert_array_equal(idb[rb], ida[ra])
    np.testing.assert_allclose(wfb[rb], wfa[ra], rtol=1e-7, atol=1e-9)
    oa, ob = plain.observables(), resorted.observables()
    assert oa.keys() == ob.keys()
    for k in oa:
        np.testing.assert_allclose(ob[k], oa[k], rtol=1e-9, err_msg=k)


def _frames(path, name="position"):
    with h5py.File(path, "r") as f:
        return f[f"particles/beads/{name}/value"][()]


def _contacts(path, kind, name):
    with h5py.File(path, "r") as f:
        return f[f"contacts/{kind}/{name}"][()]


def _observables(path):
    with h5py.File(path, "r") as f:
        return {k: f[f"observables/{k}/value"][()] for k in f["observables"]}


def test_every_output_is_in_the_scene_order(tmp_path):
    """simulate re-sorting (default) against the scene's order (``sort_beads=False``),
    on a shuffled scene: frames, contact lists, observables and the checkpoint (mapped
    back through ``order`` and ``bead_order``) agree to round-off."""
    scene = _shuffled(_drum())
    a, b = tmp_path / "resorted.h5", tmp_path / "plain.h5"
    kw = dict(duration=600 * DT, dt=DT, snapshot_every=100, progress=False)
    gf.simulate(scene, a, **kw)
    gf.simulate(scene, b, sort_beads=False, **kw)
    for name, tol in (
        ("position", X_TOL),
        ("velocity", V_TOL),
        ("angular_velocity", 1e-6),
        ("force", 1e-9),
    ):
        np.testing.assert_allclose(_frames(a, name), _frames(b, name), rtol=0, atol=tol)
    for kind, name in (("bead_bead", "pairs"), ("bead_wall", "bead"), ("bead_wall", "wall")):
        np.testing.assert_array_equal(_contacts(a, kind, name), _contacts(b, kind, name))
    for kind in ("bead_bead", "bead_wall"):
        np.testing.assert_allclose(
            _contacts(a, kind, "force"), _contacts(b, kind, "force"), rtol=1e-7, atol=1e-9
        )
    oa, ob = _observables(a), _observables(b)
    assert oa.keys() == ob.keys()
    for k in oa:
        np.testing.assert_allclose(oa[k], ob[k], rtol=1e-9, err_msg=k)
    sa, sb = gf.dem.read_checkpoint(a), gf.dem.read_checkpoint(b)
    assert sa["resort"] and not sb["resort"]
    total = sa["order"][sa["bead_order"]]
    assert not np.array_equal(sa["bead_order"], np.arange(scene.n_beads))
    assert not np.array_equal(total, np.arange(scene.n_beads))
    np.testing.assert_array_equal(sb["order"], np.arange(scene.n_beads))
    for name, tol in (("x", X_TOL), ("v", V_TOL), ("drum_touch", 0), ("drum_hist", 1e-12)):
        back = np.empty_like(sa[name])
        back[total] = sa[name]
        np.testing.assert_allclose(back, sb[name], rtol=0, atol=tol, err_msg=name)


def test_resume_across_a_resort_is_exact(tmp_path):
    """A run cut at a checkpoint and resumed equals the uninterrupted run bit for bit,
    with re-sorts both before the checkpoint and after the resume."""
    scene = _shuffled(_drum())
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    kw = dict(dt=DT, snapshot_every=100, progress=False)
    gf.simulate(scene, full, duration=600 * DT, **kw)
    gf.simulate(scene, part, duration=300 * DT, **kw)
    cut = gf.dem.read_checkpoint(part)["bead_order"]
    assert not np.array_equal(cut, np.arange(scene.n_beads))
    gf.simulate(None, part, duration=600 * DT, resume=True, progress=False)
    assert not np.array_equal(gf.dem.read_checkpoint(part)["bead_order"], cut)
    for name in ("position", "velocity", "angular_velocity", "force"):
        assert _frames(part, name).tobytes() == _frames(full, name).tobytes(), name
    for kind, name in (("bead_bead", "pairs"), ("bead_bead", "force"), ("bead_wall", "force")):
        assert _contacts(part, kind, name).tobytes() == _contacts(full, kind, name).tobytes()


def test_checkpoint_without_resort_resumes_as_before(tmp_path):
    """A checkpoint written before re-sorting (no ``resort``, no ``bead_order``) resumes
    without re-sorting: the same bits as a run sorted once at the start."""
    scene = _drum()
    full, part = tmp_path / "full.h5", tmp_path / "part.h5"
    kw = dict(dt=DT, snapshot_every=100, progress=False, sort_beads="start")
    gf.simulate(scene, full, duration=600 * DT, **kw)
    gf.simulate(scene, part, duration=300 * DT, **kw)
    with h5py.File(part, "r+") as f:
        slot = f["granflow/checkpoint"]
        assert "bead_order" not in slot and not slot.attrs["resort"]
        del slot.attrs["resort"]
    gf.simulate(None, part, duration=600 * DT, resume=True, progress=False)
    assert _frames(part).tobytes() == _frames(full).tobytes()
    st = gf.dem.read_checkpoint(part)
    assert not st["resort"] and "bead_order" not in st


def test_engine_state_carries_the_bead_order():
    """Engine.state() of a re-sorting engine resumes in an Engine of the same scene, bit
    for bit; a bad bead_order is refused; simulate's sort_beads is checked."""
    scene = _shuffled(_drum())
    e = gf.dem.Engine(scene, DT, resort=True)
    e.step(300)
    st = e.state()
    assert st["resort"] is True
    r = gf.dem.Engine(scene, float(st["dt"]), state=st)
    assert r.resort and np.array_equal(r.order, e.order)
    e.step(300)
    r.step(300)
    assert r.x.tobytes() == e.x.tobytes() and np.array_equal(r.order, e.order)
    bad = dict(st, bead_order=np.zeros(scene.n_beads, np.int64))
    with pytest.raises(ValueError, match="bead_order is not a permutation"):
        gf.dem.Engine(scene, state=bad)
    with pytest.raises(ValueError, match="sort_beads must be one of"):
        gf.simulate(scene, "unused.h5", sort_beads="always", progress=False)


def test_cell_order_is_the_engines_first_sort():
    """simulate sorts by cell_order and the engine's first build then finds the beads
    sorted (its re-sort at construction is the identity)."""
    scene = _drum()
    order = cell_order(scene)
    sorted_scene = scene.replace(
        positions=scene.positions[order],
        radii=scene.radii[order],
        velocities=scene.velocities[order],
        angular_velocities=scene.angular_velocities[order],
    )
    e = gf.dem.Engine(sorted_scene, DT, resort=True)
    np.testing.assert_array_equal(e.order, np.arange(scene.n_beads))


def test_kernels_gather_and_carry_against_a_reference():
    """The gathers and the spring carry-over against numpy and a dict of pairs: random
    beads, a random permutation, the new list built from the permuted beads."""
    from granflow.dem import _neighbours as NB
    from granflow.dem import _reorder as RO
    from granflow.dem._state import Beads

    rng = np.random.default_rng(3)
    n, r, skin = 400, 0.001, 0.0004
    x = rng.uniform(0, 0.02, (n, 3))
    rad = np.full(n, r)
    start, nbr = NB.build_list(x, rad, skin, 0.0)
    m = nbr.shape[0]
    hist = rng.normal(size=(m, 3))
    touch = rng.integers(0, 3, m).astype(np.uint8)
    perm = rng.permutation(n)
    # move the beads a little: some pairs end, some begin
    x2 = x[perm] + rng.normal(0, 1e-4, (n, 3))
    start2, nbr2 = NB.build_list(x2, rad, skin, 0.0)
    hist2 = np.full((nbr2.shape[0], 3), np.nan)
    touch2 = np.full(nbr2.shape[0], 9, np.uint8)
    RO.carry_history_permuted(start, nbr, hist, touch, perm, start2, nbr2, hist2, touch2)
    old = {}
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            old[(i, int(nbr[k]))] = k
    kept = 0
    for a in range(n):
        for k in range(start2[a], start2[a + 1]):
            i, j = int(perm[a]), int(perm[nbr2[k]])
            sign = 1.0 if i < j else -1.0
            q = old.get((min(i, j), max(i, j)))
            if q is None:
                assert touch2[k] == 0 and not hist2[k].any()
            else:
                kept += 1
                assert touch2[k] == touch[q]
                np.testing.assert_array_equal(hist2[k], sign * hist[q])
    assert 0 < kept < nbr2.shape[0]
    for rot in (True, False):
        nr = n if rot else 0
        src = Beads(
            *(
                rng.normal(size=(n if name not in ("w", "wp", "tq") else nr, 3))
                for name in Beads._fields[:8]
            ),
            *(rng.uniform(1, 2, n) for _ in range(4)),
        )
        dst = Beads(*(np.zeros_like(a) for a in src))
        RO.gather_beads(perm, src, dst)
        for name in Beads._fields:
            want = (
                src.x[perm]
                if name == "x_ref"
                else getattr(src, name)[perm[:nr] if name in ("w", "wp", "tq") else perm]
            )
            np.testing.assert_array_equal(getattr(dst, name), want, err_msg=name)
    for per in (1, 3):
        a = rng.normal(size=(n * per, 3))
        flags = rng.integers(0, 3, n * per).astype(np.uint8)
        out, fout = np.zeros_like(a), np.zeros_like(flags)
        RO.gather_rows(a, perm, per, out)
        RO.gather_flags(flags, perm, per, fout)
        np.testing.assert_array_equal(out.reshape(n, per, 3), a.reshape(n, per, 3)[perm])
        np.testing.assert_array_equal(fout.reshape(n, per), flags.reshape(n, per)[perm])
