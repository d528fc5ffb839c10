"""Contact coefficients (Pournin forms of docs/science.rst) and the no-tension calibration."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import granflow as gf
from granflow.dem._materials import contact_factors, no_tension_factors, two_body_no_tension


def test_linear_factors_match_science_formulas():
    glass = gf.dem.GLASS
    kn, gn, kt, gt, mu = contact_factors(glass, None, no_tension=False)
    en, et, tc = 0.56, 0.46, 1e-4
    assert kn == pytest.approx((math.pi**2 + math.log(en) ** 2) / tc**2, rel=1e-14)
    assert gn == pytest.approx(-2 * math.log(en) / tc, rel=1e-14)
    assert kt == pytest.approx((math.pi**2 + math.log(et) ** 2) / tc**2, rel=1e-14)
    assert gt == pytest.approx(-2 * math.log(et) / tc, rel=1e-14)
    assert mu == 0.5
    # bead-drum uses the drum's values
    assert contact_factors(glass, gf.dem.STEEL, no_tension=False)[4] == 0.95


def _ode_no_tension(k, g):
    """Integrate xi'' = -(k xi + g xi') while that force is repulsive, by scipy (independent)."""

    def rhs(t, y):
        f = k * y[0] + g * y[1]
        return [y[1], -f if f > 0 else 0.0]

    def closed(t, y):
        return y[0]

    closed.terminal = True
    closed.direction = -1
    sol = solve_ivp(
        rhs,
        (0, 10 / math.sqrt(k)),
        [0.0, 1.0],
        events=closed,
        rtol=1e-11,
        atol=1e-16,
        max_step=0.005 / math.sqrt(k),
        first_step=1e-6 / math.sqrt(k),
    )
    return -sol.y_events[0][0][1], sol.t_events[0][0]


@pytest.mark.parametrize("en", [0.3, 0.46, 0.56, 0.9])
def test_no_tension_calibration_realises_en_and_tc(en):
    tc = 1e-4
    k, g = no_tension_factors(en, tc)
    e, t = _ode_no_tension(k, g)
    assert e == pytest.approx(en, rel=1e-5)
    assert t == pytest.approx(tc, rel=1e-5)


def test_two_body_no_tension_limits():
    assert two_body_no_tension(0.0) == (1.0, math.pi)
    e1, _ = two_body_no_tension(0.2)
    e2, _ = two_body_no_tension(0.4)
    assert 1 > e1 > e2 > 0  # restitution falls with damping


def test_unreachable_no_tension_restitution_is_refused():
    with pytest.raises(ValueError, match="lowest an underdamped no-tension contact realises"):
        no_tension_factors(0.01, 1e-4)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(density=0), r"Material.density must be > 0 kg m-3; got 0.0"),
        (dict(friction=-0.1), r"Material.friction must be >= 0"),
        (dict(restitution_normal=0), r"Material.restitution_normal must be in \(0, 1\]; got 0.0"),
        (dict(restitution_tangential=1.2), r"Material.restitution_tangential must be in \(0, 1\]"),
        (dict(contact_duration=-1e-4), r"Material.contact_duration must be > 0 s"),
        (dict(density=float("nan")), r"Material.density must be finite"),
    ],
)
def test_material_validation(kwargs, match):
    base = dict(
        density=2500,
        friction=0.5,
        restitution_normal=0.56,
        restitution_tangential=0.46,
        contact_duration=1e-4,
    )
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        gf.Material(**base)


def test_material_round_trip():
    m = gf.dem.STEEL
    assert gf.Material.from_dict(m.to_dict()) == m
    with pytest.raises(ValueError, match="unknown Material key"):
        gf.Material.from_dict({**m.to_dict(), "colour": "grey"})
    assert np.isfinite(contact_factors(m, None, no_tension=True)).all()
