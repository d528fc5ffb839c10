"""Cell/Verlet lists against brute force; tangential history survives rebuilds."""

import numpy as np
import pytest

import granflow as gf
from granflow.dem import _neighbours as NB


# periods of 3, 2 (each neighbour cell visited once) and 1 cells along y
@pytest.mark.parametrize("period", [0.0, 0.012, 0.008, 0.0065])
def test_verlet_list_equals_brute_force(period):
    rng = np.random.default_rng(1)
    n = 400
    x = rng.uniform(0, 0.02, (n, 3))
    if period:
        x[:, 1] = rng.uniform(0, period, n)
    rad = rng.uniform(0.0008, 0.0015, n)
    skin = 0.0003
    start, nbr = NB.build_list(x, rad, skin, period)
    got = {(i, int(j)) for i in range(n) for j in nbr[start[i] : start[i + 1]]}
    # brute force in numpy: all pairs, minimum image along y
    d = x[None, :, :] - x[:, None, :]
    if period:
        d[..., 1] -= period * np.floor(d[..., 1] / period + 0.5)
    close = np.linalg.norm(d, axis=2) < rad[:, None] + rad[None, :] + skin
    want = {(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(close, 1)))}
    assert got == want and len(want) > 50
    # rows are sorted (the canonical order that makes results grid-independent)
    for i in range(n):
        row = nbr[start[i] : start[i + 1]]
        assert np.all(np.diff(row) > 0) and np.all(row > i)


def test_rows_longer_than_the_first_scan_holds_are_complete():
    # a 10 mm bead among 1 mm ones: its row has far more than the 16 entries that the
    # first scan keeps per bead (polydisperse beds take the second scan); the grid has two
    # cells along a non-periodic y, where the list once missed the lower neighbour cell
    rng = np.random.default_rng(3)
    n = 300
    u = rng.normal(size=(n, 3))
    x = 0.0055 * u / np.linalg.norm(u, axis=1)[:, None] * rng.uniform(0.95, 1.05, (n, 1))
    x[0] = 0.0
    rad = np.full(n, 0.0005)
    rad[0] = 0.005
    skin = 0.0003
    start, nbr = NB.build_list(x + 0.01, rad, skin, 0.0)
    got = {(i, int(j)) for i in range(n) for j in nbr[start[i] : start[i + 1]]}
    d = x[None, :, :] - x[:, None, :]
    close = np.linalg.norm(d, axis=2) < rad[:, None] + rad[None, :] + skin
    want = {(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(close, 1)))}
    assert got == want
    assert start[1] - start[0] > 100  # the big bead's row
    for i in range(n):
        row = nbr[start[i] : start[i + 1]]
        assert np.all(np.diff(row) > 0) and np.all(row > i)


def test_transpose_lists_each_entry_once():
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 0.01, (200, 3))
    rad = np.full(200, 0.001)
    start, nbr = NB.build_list(x, rad, 0.0002, 0.0)
    tstart, tidx = NB.transpose(start, nbr, 200)
    assert sorted(tidx.tolist()) == list(range(nbr.size))
    for j in range(200):
        assert np.all(nbr[tidx[tstart[j] : tstart[j + 1]]] == j)


def _sheared_pair():
    """Two frictional beads pressed together (gravity-free), one spinning: a lasting contact
    whose tangential spring is loaded."""
    R = 0.0015
    m = gf.Material(2500, 0.9, 0.56, 0.46, 1e-4)
    return gf.Scene(
        [[0, 0, 0], [2 * R - 3e-6, 0, 0]],
        R,
        velocities=[[0, 0.001, 0], [0, -0.001, 0]],
        material=m,
        gravity=(0, 0, 0),
    )


def test_history_survives_rebuild():
    a = gf.dem.Engine(_sheared_pair())
    b = gf.dem.Engine(_sheared_pair())
    a.step(10)
    b.step(10)
    assert np.abs(a.hist).max() > 0  # the spring is loaded
    b._rebuild()  # an extra rebuild must not change anything
    a.step(30)
    b.step(30)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.w, b.w)
    # and losing the history would: zero it in a copy
    c = gf.dem.Engine(_sheared_pair())
    c.step(10)
    c.hist[:] = 0.0
    c.step(30)
    assert not np.allclose(c.v, a.v, rtol=1e-6, atol=0)


def test_scattered_beads_capped_grid_still_exact():
    """Beads metres apart: the cell grid is capped (cells grow) and the list stays exact."""
    rng = np.random.default_rng(4)
    x = np.vstack(
        [rng.uniform(0, 0.01, (300, 3)), [[10.0, 0, 0], [0, 0, -7.0], [10.001, 0, 0.002]]]
    )
    rad = np.full(len(x), 0.001)
    lo, size, dims, cstart, cbeads = NB.build_cells(x, 0.0023, 0.0)
    assert dims.prod() <= max(4096, 8 * len(x))
    start, nbr = NB.build_list(x, rad, 0.0003, 0.0)
    d = np.linalg.norm(x[None] - x[:, None], axis=2)
    want = {(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(d < 0.0023, 1)))}
    got = {(i, int(j)) for i in range(len(x)) for j in nbr[start[i] : start[i + 1]]}
    assert got == want and (300, 302) in want


def test_contact_flags_survive_rebuild_without_friction():
    """Frictionless scenes keep no springs, but a rebuild in mid-contact must not make an
    ongoing contact look new (its dashpot would get the first-step weight again)."""
    from dem_helpers import GLASS0
    from dem_helpers import R as R0

    def scene():
        return gf.Scene(
            [[-R0 - 5e-6, 0, 0], [R0 + 5e-6, 0, 0]],
            R0,
            velocities=[[0.05, 0, 0], [-0.05, 0, 0]],
            gravity=(0, 0, 0),
            material=GLASS0,
        )

    a, b = gf.dem.Engine(scene()), gf.dem.Engine(scene())
    a.step(70)
    b.step(70)
    assert a.touch.tolist() == [1]  # in contact now (from step ~50 to ~100)
    b._rebuild()
    a.step(60)
    b.step(60)
    np.testing.assert_array_equal(a.v, b.v)
