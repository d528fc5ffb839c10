"""Issue 2, test 3: elastic frictionless beads conserve energy and momentum.

en = et = 1, mu = 0, no gravity. Energy: beads in a box with elastic walls in x and z and
a periodic y axis; the total (kinetic + spring) energy of velocity Verlet oscillates by
O((w0 dt)^2) during contacts and drifts only through the kink of the force at contact
onset. Measured: |E/E0 - 1| < 2e-4 over 5e3 steps (fast) and < 1e-3 over 1e5 steps
(slow; ~4e4 collisions). Momentum: a free cluster (no walls, periodic y) conserves all
three components to round-off, since each pair force is stored once and applied with
opposite signs.
"""

import numpy as np
import pytest

import granflow as gf

R = 0.0015
ELASTIC = gf.Material(
    density=2500,
    friction=0.0,
    restitution_normal=1.0,
    restitution_tangential=1.0,
    contact_duration=1e-4,
)


def _box(n_side=4, spacing=2.4 * R, speed=0.5, seed=3, walls=True):
    g = (np.arange(n_side) + 0.5) * spacing
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    rng = np.random.default_rng(seed)
    vel = rng.normal(0, speed, pos.shape)
    L = n_side * spacing
    wall_list = []
    if walls:
        wall_list = [
            gf.Wall((0, 0, 0), (1, 0, 0), ELASTIC),
            gf.Wall((L, 0, 0), (-1, 0, 0), ELASTIC),
            gf.Wall((0, 0, 0), (0, 0, 1), ELASTIC),
            gf.Wall((0, 0, L), (0, 0, -1), ELASTIC),
        ]
    return gf.Scene(pos, R, vel, material=ELASTIC, gravity=(0, 0, 0), period=L, walls=wall_list)


def _wall_energy(e):
    pe = 0.0
    for wk, wall in enumerate(e.scene.walls):
        dist = (e.x - np.asarray(wall.point)) @ np.asarray(wall.normal)
        delta = np.clip(e.rad - dist, 0, None)
        pe += 0.5 * np.sum(e.mass * e.coef_walls[wk, 0] * delta**2)
    return pe


def _energy(e):
    return e.kinetic_energy() + e.potential_energy() + _wall_energy(e)


def _drift(n_steps):
    e = gf.dem.Engine(_box())
    e0 = _energy(e)
    worst = 0.0
    for _ in range(n_steps // 100):
        e.step(100)
        worst = max(worst, abs(_energy(e) / e0 - 1))
    return worst, e


def test_energy_drift_fast():
    worst, e = _drift(5_000)
    assert e.n_rebuilds > 1  # beads moved: collisions and rebuilds happened
    assert worst < 2e-4


@pytest.mark.slow
def test_energy_drift_1e5_steps():
    worst, _ = _drift(100_000)
    assert worst < 1e-3


def test_momentum_conserved_to_round_off():
    scene = _box(walls=False, spacing=2.1 * R, speed=0.3)
    e = gf.dem.Engine(scene)
    p0 = (e.mass[:, None] * e.v).sum(0)
    scale = np.sum(e.mass * np.linalg.norm(e.v, axis=1))
    contacts = 0
    for _ in range(20):
        e.step(100)
        contacts += int(e.touch.sum())
    p = (e.mass[:, None] * e.v).sum(0)
    assert contacts > 0
    assert np.all(np.abs(p - p0) < 1e-13 * scale)


def test_dissipative_beads_lose_energy():
    """A check that the energy test can fail: en = 0.5 loses energy in the same box."""
    lossy = gf.Material(
        density=2500,
        friction=0.0,
        restitution_normal=0.5,
        restitution_tangential=1.0,
        contact_duration=1e-4,
    )
    s = _box()
    s = s.replace(material=lossy)
    e = gf.dem.Engine(s)
    k0 = e.kinetic_energy()
    e.step(5000)
    assert e.kinetic_energy() < 0.9 * k0
