"""Issue 2, test 6: impossible scenes and unstable time steps raise documented errors."""

import numpy as np
import pytest

import granflow as gf
from granflow.dem import SceneError, TimeStepError, TimeStepWarning

R = 0.0015


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(drum_diameter=0), r"drum_diameter must be > 0; got 0.0"),
        (dict(bead_diameter=-0.003), r"bead_diameter must be > 0"),
        (dict(fill=0), r"fill must be in \(0, 1\) \(fraction of the drum volume\); got 0.0"),
        (dict(fill=1.2), r"fill must be in \(0, 1\)"),
        (dict(bead_diameter=0.2), r"bead_diameter 0.2 m does not fit in drum_diameter 0.15 m"),
        (dict(drum_length=0.004), r"drum_length 0.004 m is shorter than two bead diameters"),
        (dict(fill=0.95), r"do not fit on the initial grid of the drum"),
    ],
)
def test_impossible_drum_scenes(kwargs, match):
    with pytest.raises(SceneError, match=match):
        gf.Scene.drum(**kwargs)


def test_non_positive_radius():
    with pytest.raises(SceneError, match=r"Scene radii must be > 0 m; got min -0.001"):
        gf.Scene([[0, 0, 0]], -0.001)


def test_overlapping_beads():
    with pytest.raises(SceneError, match=r"1 pair\(s\) of initial beads overlap by more than 5%"):
        gf.Scene([[0, 0, 0], [1.5 * R, 0, 0]], R)
    # a tiny overlap (a settled bed) is accepted
    gf.Scene([[0, 0, 0], [2 * R - 1e-6, 0, 0]], R)


def test_overlap_across_the_seam_is_found():
    with pytest.raises(SceneError, match="overlap by more than"):
        gf.Scene([[0, 0.0005, 0], [0, 0.0115, 0]], R, period=0.012)


def test_bead_outside_drum():
    drum = gf.Drum(0.03)
    with pytest.raises(SceneError, match=r"1 bead\(s\) do not fit in the drum of diameter 0.03 m"):
        gf.Scene([[0.0149, 0, 0]], R, drum=drum)


def test_bead_behind_wall():
    wall = gf.Wall((0, 0, 0), (0, 0, 1))
    with pytest.raises(SceneError, match=r"do not fit on the bead side of walls\[0\]"):
        gf.Scene([[0, 0, 0.0005]], R, walls=[wall])


def test_period_shorter_than_two_beads():
    with pytest.raises(
        SceneError, match=r"Scene period 0.005 m is shorter than two bead diameters"
    ):
        gf.Scene([[0, 0, 0]], R, period=0.005)


def test_restitution_out_of_range():
    with pytest.raises(ValueError, match=r"restitution_normal must be in \(0, 1\]; got 1.5"):
        gf.Material(2500, 0.5, 1.5, 0.5, 1e-4)


def test_bad_shapes():
    with pytest.raises(SceneError, match=r"positions must have shape \(N, 3\); got \(2,\)"):
        gf.Scene([0, 0], R)
    with pytest.raises(SceneError, match=r"velocities must have shape \(2, 3\)"):
        gf.Scene([[0, 0, 0], [0.01, 0, 0]], R, velocities=[[0, 0, 0]])
    with pytest.raises(SceneError, match="Scene has no beads"):
        gf.Scene(np.zeros((0, 3)), R)


def test_dt_above_stability_limit():
    s = gf.Scene([[0, 0, 0]], R, gravity=(0, 0, 0))
    limit = gf.dem.stability_limit(s)
    # tc = 1e-4 s, en = 0.56: w0 = sqrt(pi^2 + ln^2 0.56)/tc, zeta = -ln(0.56)/(w0 tc)
    assert 2e-5 < limit < 1e-4 / np.pi * 2
    with pytest.raises(TimeStepError, match=r"is above the stability limit .* use dt <= "):
        gf.dem.Engine(s, dt=1.01 * limit, dt_limit="contact")
    # a packing's limit, 0.4 x, is the default refusal (measured: docs/stability.rst)
    assert gf.dem.packing_limit(s) == pytest.approx(0.4 * limit, rel=1e-12)
    with pytest.raises(TimeStepError, match=r"above the limit of a packing .* dt_limit="):
        gf.dem.Engine(s, dt=0.5 * limit)
    with pytest.warns(
        TimeStepWarning, match=r"resolves the contact duration tc = 0.0001 s with only 10.0 steps"
    ):
        gf.dem.Engine(s, dt=1e-5)
    with pytest.raises(TimeStepError, match=r"dt must be > 0 s; got -1e-06"):
        gf.dem.Engine(s, dt=-1e-6)


def test_stability_limit_is_real():
    """Just above the limit the explicit scheme blows up; just below it does not.

    A bead pressed on an elastic floor by gravity oscillates about its static overlap
    g/w0^2 with amplitude half of it: stable, it never leaves the floor; unstable, the
    oscillation grows until it bounces off.
    """
    import warnings

    elastic = gf.Material(2500, 0.0, 1.0, 1.0, 1e-4)
    g = 100.0
    w0 = np.pi / 1e-4
    delta_eq = g / w0**2
    s = gf.Scene(
        [[0, 0, R - 1.5 * delta_eq]],
        R,
        gravity=(0, 0, -g),
        material=elastic,
        walls=[gf.Wall((0, 0, 0), (0, 0, 1), elastic)],
    )
    limit = gf.dem.stability_limit(s)
    assert limit == pytest.approx(2 / w0, rel=1e-12)  # undamped: 2/w0

    def amplitude(factor):
        # one bead on one wall: a single contact, whose limit is the one-contact limit
        # (dt_limit="contact"); the default refuses above 0.4 x of it, a packing's limit
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TimeStepWarning)
            e = gf.dem.Engine(s, dt=0.9 * limit, dt_limit="contact")
        e.dt = factor * limit  # bypass the check, to show what it protects against
        worst = 0.0
        for _ in range(60):
            e.step(1)
            worst = max(worst, abs(R - e.x[0, 2] - delta_eq))
        return worst / delta_eq

    assert amplitude(0.95) < 0.6
    assert amplitude(1.05) > 2.0


def test_unknown_scene_change():
    s = gf.Scene([[0, 0, 0]], R)
    with pytest.raises(SceneError, match=r"unknown change\(s\) \['colour'\]"):
        s.replace(colour="red")
    with pytest.raises(SceneError, match=r"changes \['rpm'\] need a drum"):
        s.replace(rpm=3)
    with pytest.raises(SceneError, match=r"rpm_final=28.0 needs ramp_steps > 0"):
        gf.Drum(0.45, rpm=21, rpm_final=28)


def test_blow_up_is_reported_not_propagated():
    """An unstable run stops with a clear error instead of writing NaN frames."""
    import warnings

    elastic = gf.Material(2500, 0.0, 1.0, 1.0, 1e-4)
    s = gf.Scene([[0, 0, 0], [2 * R - 2e-5, 0, 0]], R, gravity=(0, 0, 0), material=elastic)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeStepWarning)
        e = gf.dem.Engine(s, dt=1e-5)
    e.v[0, 0] = np.nan  # what an explosion leaves behind
    with pytest.raises(
        gf.dem.UnstableRunError, match=r"the run became unstable at step 1 .* lower dt"
    ):
        e.step(5)
