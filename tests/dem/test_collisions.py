"""Issue 2, test 1: two-body collisions realise en and tc (linear and no-tension laws).

The linear spring-dashpot's exact two-body solution has restitution en and contact
duration tc (docs/science.rst); the no-tension law is calibrated to the same answer. The
integrator's error at the default dt (tc/50) is <= 0.25 % in e and <= 0.05 % in tc
(measured, benchmarks/bench_dem.py), so the issue's 1 % bound holds with margin.
"""

import math

import pytest
from dem_helpers import GLASS0, STEEL0, drum_collision, pair_collision, wall_collision

import granflow as gf

TOL = 0.01


@pytest.mark.parametrize("no_tension", [False, True], ids=["linear", "no_tension"])
def test_bead_bead(no_tension):
    e, tc = pair_collision(no_tension=no_tension)
    assert e == pytest.approx(GLASS0.restitution_normal, rel=TOL)
    assert tc == pytest.approx(GLASS0.contact_duration, rel=TOL)


@pytest.mark.parametrize("no_tension", [False, True], ids=["linear", "no_tension"])
def test_bead_flat_wall(no_tension):
    e, tc = wall_collision(no_tension=no_tension)
    assert e == pytest.approx(STEEL0.restitution_normal, rel=TOL)
    assert tc == pytest.approx(STEEL0.contact_duration, rel=TOL)


@pytest.mark.parametrize("no_tension", [False, True], ids=["linear", "no_tension"])
def test_bead_drum(no_tension):
    e, tc = drum_collision(no_tension=no_tension)
    assert e == pytest.approx(STEEL0.restitution_normal, rel=TOL)
    assert tc == pytest.approx(STEEL0.contact_duration, rel=TOL)


def test_wall_uses_its_own_material():
    """Bead-wall contacts take the wall's en (0.3 here), not the bead's 0.56."""
    soft = gf.Material(
        density=1000,
        friction=0,
        restitution_normal=0.3,
        restitution_tangential=0.5,
        contact_duration=2e-4,
    )
    e, tc = wall_collision(wall_material=soft)
    assert e == pytest.approx(0.3, rel=TOL)
    assert tc == pytest.approx(2e-4, rel=TOL)


def test_no_tension_without_recalibration_differs():
    """The clipped law with the linear law's damping rebounds faster: the recalibration matters."""
    zeta = -math.log(0.56) / math.sqrt(math.pi**2 + math.log(0.56) ** 2)
    e_uncal, _ = gf.dem._materials.two_body_no_tension(zeta)
    assert e_uncal > 0.58  # YADE's 0.599 for en = 0.56
    e, _ = pair_collision(no_tension=True)
    assert abs(e - 0.56) < abs(e_uncal - 0.56) / 4


def test_error_shrinks_with_dt():
    """Halving dt from tc/25 to tc/100 brings e and tc closer to the exact answer."""
    coarse = pair_collision(dt=4e-6)
    fine = pair_collision(dt=1e-6)
    assert abs(fine[1] - 1e-4) < abs(coarse[1] - 1e-4)
    assert abs(fine[0] - 0.56) < 0.005


@pytest.mark.parametrize("no_tension", [False, True], ids=["linear", "no_tension"])
def test_head_on_frictional_beads_realise_en_and_tc(no_tension):
    """With friction switched on (the frictional kernel, whose contact law is a branch-free
    vectorised pass: onset weight, separation share, no-tension clip as selects), a head-on
    impact has no tangential motion, so the normal answer must be the same as without."""
    glass = gf.Material(
        density=2500,
        friction=0.5,
        restitution_normal=0.56,
        restitution_tangential=0.46,
        contact_duration=1e-4,
    )
    e, tc = pair_collision(material=glass, no_tension=no_tension)
    e0, tc0 = pair_collision(no_tension=no_tension)
    assert e == pytest.approx(0.56, rel=TOL) and tc == pytest.approx(1e-4, rel=TOL)
    assert e == pytest.approx(e0, rel=1e-9) and tc == pytest.approx(tc0, rel=1e-9)
