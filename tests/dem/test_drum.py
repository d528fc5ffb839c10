"""Issue 2, test 5: a settled bed in a slowly rotating, high-friction drum turns with it.

A 30 mm drum of 146 beads (softer contacts, tc = 1 ms, so that settling is quick), settled
at rest, then ramped to 2 rpm (the Drum ramp) and followed: far below the avalanche angle
the bed must move as a rigid body, v = Omega y x r and w = Omega y. Tolerances: 5 % mean
velocity deviation (contacts keep small elastic oscillations), 2 % in the bed's angular
velocity, 3 % in the beads' spin (both measured within 1 % here).
"""

import numpy as np
import pytest

import granflow as gf

GLASS = gf.Material(
    density=2500,
    friction=0.9,
    restitution_normal=0.56,
    restitution_tangential=0.46,
    contact_duration=1e-3,
)
STEEL = gf.Material(
    density=7800,
    friction=0.95,
    restitution_normal=0.46,
    restitution_tangential=0.46,
    contact_duration=1e-3,
)
RPM = 2.0
OMEGA = RPM * 2 * np.pi / 60


@pytest.fixture(scope="module")
def settled():
    s = gf.Scene.drum(
        rpm=0,
        drum_diameter=0.03,
        drum_length=0.012,
        fill=0.4,
        material=GLASS,
        drum_material=STEEL,
        speed=0.02,
    )
    e = gf.dem.Engine(s)
    # settled: kinetic energy below 1e-8 J (146 beads of 35 mg); how long that takes
    # depends on the packing the fall happens to reach (15 000 - 20 000 steps)
    e.step(12_500)
    while e.kinetic_energy() >= 1e-8 and e.step_index < 40_000:
        e.step(2_500)
    assert e.kinetic_energy() < 1e-8
    return s.replace(positions=e.x, velocities=e.v, angular_velocities=e.w)


def _bed_rotation(e):
    x, v = e.x, e.v
    rigid = np.column_stack([OMEGA * x[:, 2], np.zeros(len(x)), -OMEGA * x[:, 0]])
    dev = np.linalg.norm(v - rigid, axis=1).mean() / np.linalg.norm(rigid, axis=1).mean()
    r2 = x[:, 0] ** 2 + x[:, 2] ** 2
    omega_bed = (e.mass * (x[:, 2] * v[:, 0] - x[:, 0] * v[:, 2])).sum() / (e.mass * r2).sum()
    return dev, omega_bed


def test_bed_turns_rigidly_with_the_drum(settled):
    drum = gf.Drum(0.03, rpm=0, rpm_final=RPM, ramp_steps=2000, material=STEEL)
    e = gf.dem.Engine(settled.replace(drum=drum))
    e.step(12_500)
    dev, omega_bed = _bed_rotation(e)
    assert dev < 0.05
    assert omega_bed == pytest.approx(OMEGA, rel=0.02)
    assert e.w[:, 1].mean() == pytest.approx(OMEGA, rel=0.03)
    assert e.scene.drum.rpm_at(e.step_index) == RPM


def test_smooth_drum_speed_is_irrelevant(settled):
    """With mu = 0 at the wall, the drum's speed cannot act on the bed: +2 and -2 rpm give
    the same run bit for bit (the frictional test above could not pass by accident)."""
    smooth = gf.Material(
        density=7800,
        friction=0.0,
        restitution_normal=0.46,
        restitution_tangential=0.46,
        contact_duration=1e-3,
    )
    runs = []
    for rpm in (RPM, -RPM):
        e = gf.dem.Engine(settled.replace(drum=gf.Drum(0.03, rpm=rpm, material=smooth)))
        e.step(3000)
        runs.append(e)
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].w, runs[1].w)


def test_reversed_drum_turns_the_bed_the_other_way(settled):
    drum = gf.Drum(0.03, rpm=0, rpm_final=-RPM, ramp_steps=2000, material=STEEL)
    e = gf.dem.Engine(settled.replace(drum=drum))
    e.step(8000)
    _, omega_bed = _bed_rotation(e)
    assert omega_bed == pytest.approx(-OMEGA, rel=0.05)


def test_rpm_ramp_is_linear():
    d = gf.Drum(0.45, rpm=21, rpm_final=28, ramp_steps=1000)
    assert d.rpm_at(0) == 21 and d.rpm_at(500) == 24.5 and d.rpm_at(1000) == 28
    assert d.rpm_at(5000) == 28
    assert d.omega_at(1000) == pytest.approx(28 * 2 * np.pi / 60)


def test_compiled_step_loop_turns_the_drum_as_the_scene_says():
    # the step loop runs in compiled code with its own copy of the ramp: the same numbers
    from granflow.dem._kernels import _omega_at

    d = gf.Drum(0.45, rpm=21, rpm_final=28, ramp_steps=1000)
    for step in (0, 1, 333, 999, 1000, 1001, 10**6):
        assert _omega_at(step, 21.0, 28.0, 1000) == d.omega_at(step)
    steady = gf.Drum(0.45, rpm=35)
    assert _omega_at(77, 35.0, np.nan, 1) == steady.omega_at(77)
