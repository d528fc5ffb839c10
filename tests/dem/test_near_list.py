"""The near list: pass 1 scans only the entries within ``near_gap``, with the same bits.

The near list (``granflow.dem._state.NearList``) leaves out the neighbour-list entries
whose surfaces were ``near_gap`` apart or more at the split, and the list is split again
before any bead can have moved ``near_gap / 2``. No left-out entry can touch in between,
so the contacts, and every bit of the trajectory, are those of a scan of the whole list
(``near_gap = inf``). A hot granular gas makes many contacts from beyond the gap within
one split period; a dense bed in a drum keeps long contacts and their springs.
"""

import numpy as np
import pytest

import granflow as gf

R = 0.0015


def _gas(friction: float, seed: int = 0, n_side: int = 6, speed: float = 0.5) -> gf.Scene:
    """Beads on a loose lattice across a periodic y axis, flying at ``speed`` m/s."""
    rng = np.random.default_rng(seed)
    a = 2 * R * 1.08  # gaps of 0.24 mm, ~16 near gaps of the default (skin / 8)
    g = (np.arange(n_side) - (n_side - 1) / 2) * a
    X, Y, Z = np.meshgrid(g, g - g.min(), g, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + rng.normal(0, 1e-5, (n_side**3, 3))
    vel = rng.normal(0, speed, pos.shape)
    mat = gf.Material(2500, friction, 0.56, 0.46, 1e-4)
    return gf.Scene(pos, R, vel, material=mat, gravity=(0, 0, 0), period=n_side * a)


def _state(e) -> dict:
    return {
        name: np.array(getattr(e, name))
        for name in ("x", "v", "w", "f", "tq", "hist", "touch", "fpair", "drum_hist")
    }


def _assert_same_bits(a: dict, b: dict, label: str) -> None:
    for name in a:
        assert a[name].tobytes() == b[name].tobytes(), f"{label}: {name} differs"


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_any_near_gap_gives_the_bits_of_the_whole_list(friction):
    scene = _gas(friction)
    runs = {}
    for gap in (np.inf, None, 2e-6, 1e-4):
        e = gf.dem.Engine(scene, dt=2e-6, near_gap=gap)
        contacts = 0
        for _ in range(16):  # (each call splits at its start, and advance ~every 4 steps)
            e.step(25)
            contacts += int(np.count_nonzero(e.touch == 1))
        runs[gap] = (_state(e), contacts, e.n_rebuilds)
    whole, contacts, rebuilds = runs[np.inf]
    assert contacts > 200 and rebuilds > 2  # a gas that collides and flows: a real test
    for gap, (state, _, _) in runs.items():
        _assert_same_bits(whole, state, f"near_gap={gap}")


def test_two_threads_and_resume_keep_the_bits():
    scene = _gas(0.5, seed=1)
    one = gf.dem.Engine(scene, dt=2e-6, threads=1)
    one.step(300)
    two = gf.dem.Engine(scene, dt=2e-6, threads=2)
    two.step(120)
    resumed = gf.dem.Engine(scene, dt=2e-6, threads=2, state=two.state())
    resumed.step(180)
    _assert_same_bits(_state(one), _state(resumed), "2 threads, resumed")


def _gaps(e) -> np.ndarray:
    i = e.owner.astype(np.int64)
    j = e.nbr_u.astype(np.int64)
    d = e.x[j] - e.x[i]
    if e.period > 0:
        d[:, 1] -= e.period * np.round(d[:, 1] / e.period)
    return np.linalg.norm(d, axis=1) - e.rad[i] - e.rad[j]


def test_the_split_keeps_exactly_the_near_and_flagged_entries_in_list_order():
    e = gf.dem.Engine(_gas(0.5, seed=2), dt=2e-6)
    e.step(50)
    e.touch[::97] = 2  # flags set from outside are kept whatever the gap
    e._split()
    starts = e.start[e.chunks[:-1]]
    kept = np.concatenate([e.near.k[s:t] for s, t in zip(starts, e.near.end, strict=True)])
    expected = np.flatnonzero((_gaps(e) < e.near_gap) | (e.touch != 0))
    np.testing.assert_array_equal(kept, expected)
    i = np.concatenate([e.near.i[s:t] for s, t in zip(starts, e.near.end, strict=True)])
    j = np.concatenate([e.near.j[s:t] for s, t in zip(starts, e.near.end, strict=True)])
    np.testing.assert_array_equal(i, e.owner[kept])
    np.testing.assert_array_equal(j, e.nbr_u[kept])


def test_every_contact_of_a_run_is_in_the_near_list():
    # the invariant the bits rest on, at the end of calls of 25 steps: the near list is
    # then the one advance split last, some steps before
    e = gf.dem.Engine(_gas(0.0, seed=3, speed=1.0), dt=2e-6)
    in_contact = 0
    for _ in range(30):
        e.step(25)
        starts = e.start[e.chunks[:-1]]
        near = np.zeros(e.nbr.size, bool)
        for s, t in zip(starts, e.near.end, strict=True):
            near[e.near.k[s:t]] = True
        touching = _gaps(e) < 0
        in_contact += int(touching.sum())
        assert not (touching & ~near).any()
    assert in_contact > 100


@pytest.mark.parametrize("gap_in_near_gaps", [0.5, 1.01, 1.1, 1.5, 1.99, 2.5])
def test_a_head_on_pair_from_beyond_the_gap_is_caught_in_time(gap_in_near_gaps):
    # the worst case of the bound: both beads close the gap at the same speed, so the
    # surfaces close twice what either bead moved; a split a bead's half gap late misses
    # the contact (checked: with gap instead of gap / 2, 1.1 - 1.99 fail)
    skin = 0.3e-3
    near_gap = skin / 8
    gap0 = gap_in_near_gaps * near_gap
    scene = gf.Scene(
        [[-R - gap0 / 2, 0, 0], [R + gap0 / 2, 0, 0]],
        R,
        velocities=[[0.5, 0, 0], [-0.5, 0, 0]],
        gravity=(0, 0, 0),
        material=gf.Material(2500, 0.5, 0.56, 0.46, 1e-4),
    )
    runs = []
    for gap in (np.inf, near_gap):
        e = gf.dem.Engine(scene, dt=1e-6, skin=skin, near_gap=gap)
        e.step(400)  # one call: advance's own splits, contact and rebound inside it
        runs.append((_state(e), e.v[0, 0]))
    assert runs[0][1] < 0  # it rebounded
    _assert_same_bits(runs[0][0], runs[1][0], f"gap {gap_in_near_gaps} x near_gap")


@pytest.mark.parametrize("bad", [0.0, -1e-5, float("nan")])
def test_a_bad_near_gap_is_refused_with_its_name(bad):
    with pytest.raises(ValueError, match="near_gap"):
        gf.dem.Engine(_gas(0.0), near_gap=bad)
