"""Issue 2, test 2: a bead sliding on a frictional wall ends rolling at 5/7 of its speed.

Analytic answer: while it slides, friction mu m g decelerates the centre at mu g and spins
the bead up at 5 mu g / (2 R); rolling (v = R w) starts at t = 2 v0 / (7 mu g), at speed
5/7 v0, and the speed then stays constant (no rolling resistance in the model).
"""

import numpy as np
import pytest

import granflow as gf
from granflow.dem._materials import contact_factors

R = 0.0015
G = 9.81


def _sliding_engine(mu=0.4, v0=0.5):
    glass = gf.Material(
        density=2500,
        friction=0.5,
        restitution_normal=0.56,
        restitution_tangential=0.46,
        contact_duration=1e-4,
    )
    floor = gf.Material(
        density=7800,
        friction=mu,
        restitution_normal=0.46,
        restitution_tangential=0.46,
        contact_duration=1e-4,
    )
    # start at the static overlap m g / kn (wall: m_eff = m) so that the bead does not bounce
    kn_over_m = contact_factors(glass, floor, no_tension=False)[0]
    z0 = R - G / kn_over_m
    scene = gf.Scene(
        [[0, 0, z0]],
        R,
        velocities=[[v0, 0, 0]],
        material=glass,
        gravity=(0, 0, -G),
        walls=[gf.Wall((0, 0, 0), (0, 0, 1), floor)],
    )
    return gf.dem.Engine(scene)


def test_sliding_then_rolling_at_five_sevenths():
    mu, v0 = 0.4, 0.5
    e = _sliding_engine(mu, v0)
    t_roll = 2 * v0 / (7 * mu * G)
    times, vx, wy = [], [], []
    n_total = int(1.6 * t_roll / e.dt)
    for _ in range(n_total // 50):
        e.step(50)
        times.append(e.time)
        vx.append(e.v[0, 0])
        wy.append(e.w[0, 1])
    times, vx, wy = map(np.array, (times, vx, wy))
    # sliding phase: constant deceleration mu g (fit over the middle of the phase)
    sel = (times > 0.1 * t_roll) & (times < 0.8 * t_roll)
    slope = np.polyfit(times[sel], vx[sel], 1)[0]
    assert slope == pytest.approx(-mu * G, rel=0.01)
    spin = np.polyfit(times[sel], wy[sel], 1)[0]
    assert spin == pytest.approx(2.5 * mu * G / R, rel=0.01)
    # rolling phase: 5/7 v0 and v = R w
    late = times > 1.2 * t_roll
    assert vx[late].mean() == pytest.approx(5 / 7 * v0, rel=0.005)
    assert np.allclose(R * wy[late], vx[late], rtol=0.01)
    # the bead stayed on the floor (no bounce), sliding on y = 0
    assert abs(e.x[0, 1]) < 1e-12 and abs(e.v[0, 2]) < 1e-3


def test_frictionless_floor_keeps_sliding():
    """mu = 0: nothing decelerates the bead (a check that the friction above is real)."""
    e = _sliding_engine(mu=0.0, v0=0.5)
    e.step(5000)
    assert e.v[0, 0] == pytest.approx(0.5, rel=1e-9)
    assert abs(e.w[0, 1]) < 1e-9
