"""Shared helpers of the DEM physics tests: two-body collisions measured step by step."""

from __future__ import annotations

import numpy as np

import granflow as gf

R = 0.0015  # bead radius [m]
GLASS0 = gf.Material(
    density=2500,
    friction=0.0,
    restitution_normal=0.56,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)
STEEL0 = gf.Material(
    density=7800,
    friction=0.0,
    restitution_normal=0.46,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)


def measure_collision(engine, overlap, normal_speed, max_steps=20000):
    """Step ``engine`` through one collision.

    ``overlap(engine)`` returns the current overlap [m]; ``normal_speed(engine)`` the
    approach speed along the normal (> 0 before impact). Returns (restitution, duration):
    the rebound over impact normal speed, and the time of geometric overlap, its ends
    interpolated linearly between steps.
    """
    v_in = normal_speed(engine)
    d_prev = overlap(engine)
    assert d_prev < 0, "start the beads apart"
    t_on = t_off = None
    for _ in range(max_steps):
        engine.step(1)
        d = overlap(engine)
        if t_on is None and d > 0:
            t_on = engine.time - engine.dt * d / (d - d_prev)
        elif t_on is not None and d <= 0:
            t_off = engine.time - engine.dt * d / (d - d_prev)
            break
        d_prev = d
    assert t_off is not None, "the collision did not end"
    engine.step(3)  # let the separation step's correction act
    return -normal_speed(engine) / v_in, t_off - t_on


def pair_collision(
    material=GLASS0, no_tension=False, dt=None, v0=0.1, gap=1e-5, friction_spin=False
):
    """Two equal beads meeting head on along x."""
    scene = gf.Scene(
        [[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]],
        R,
        velocities=[[v0 / 2, 0, 0], [-v0 / 2, 0, 0]],
        gravity=(0, 0, 0),
        material=material,
        no_tension=no_tension,
    )
    e = gf.dem.Engine(scene, dt)
    return measure_collision(
        e, lambda e: 2 * R - np.linalg.norm(e.x[1] - e.x[0]), lambda e: e.v[0, 0] - e.v[1, 0]
    )


def wall_collision(wall_material=STEEL0, no_tension=False, dt=None, v0=0.1, gap=1e-5):
    """A bead falling (no gravity) onto the flat wall z = 0."""
    scene = gf.Scene(
        [[0, 0, R + gap]],
        R,
        velocities=[[0, 0, -v0]],
        gravity=(0, 0, 0),
        material=GLASS0,
        walls=[gf.Wall((0, 0, 0), (0, 0, 1), wall_material)],
        no_tension=no_tension,
    )
    e = gf.dem.Engine(scene, dt)
    return measure_collision(e, lambda e: R - e.x[0, 2], lambda e: -e.v[0, 2])


def drum_collision(
    drum_material=STEEL0, no_tension=False, dt=None, v0=0.1, gap=1e-5, diameter=0.03, rpm=0.0
):
    """A bead moving radially (along +x) into the drum wall."""
    rd = diameter / 2
    scene = gf.Scene(
        [[rd - R - gap, 0, 0]],
        R,
        velocities=[[v0, 0, 0]],
        gravity=(0, 0, 0),
        material=GLASS0,
        drum=gf.Drum(diameter, rpm=rpm, material=drum_material),
        no_tension=no_tension,
    )
    e = gf.dem.Engine(scene, dt)
    return measure_collision(
        e, lambda e: np.hypot(e.x[0, 0], e.x[0, 2]) + R - rd, lambda e: e.v[0, 0]
    )
