"""H5MD unit strings to SI factors, with dimension checks."""

from __future__ import annotations

import pytest

from granflow.h5md.units import AVOGADRO, parse_unit, si_factor
from granflow.readers import UnitError


@pytest.mark.parametrize(
    "unit, quantity, factor",
    [
        ("m", "length", 1.0),
        ("mm", "length", 1e-3),
        ("nm", "length", 1e-9),
        ("Angstrom", "length", 1e-10),
        ("A", "length", 1e-10),
        ("1e-3 m", "length", 1e-3),
        ("ps", "time", 1e-12),
        ("s", "time", 1.0),
        ("m s-1", "velocity", 1.0),
        ("Angstrom ps-1", "velocity", 100.0),
        ("nm ps-1", "velocity", 1000.0),
        ("mm ms-1", "velocity", 1.0),
        ("N", "force", 1.0),
        ("kg m s-2", "force", 1.0),
        ("J m-1", "force", 1.0),
        # per-mole energies become per-particle: 1 kJ/mol/nm = 1e3 / N_A / 1e-9 N
        ("kJ mol-1 nm-1", "force", 1e3 / AVOGADRO / 1e-9),
        ("kcal mol-1 Angstrom-1", "force", 4184.0 / AVOGADRO / 1e-10),
        ("kg", "mass", 1.0),
        ("g", "mass", 1e-3),
        ("rad s-1", "angular_velocity", 1.0),
        ("s-1", "angular_velocity", 1.0),
    ],
)
def test_known_units(unit, quantity, factor):
    assert si_factor(unit, quantity, where="f.h5: /x") == pytest.approx(factor, rel=1e-12)


def test_powers_compose():
    f, dim = parse_unit("kg m2 s-2")
    assert f == 1.0 and dim == (2, 1, -2, 0)
    f, dim = parse_unit("cm^3")
    assert f == pytest.approx(1e-6) and dim == (3, 0, 0, 0)


def test_errors_name_unit_dataset_and_fix():
    with pytest.raises(
        UnitError, match=r"f\.h5: /particles/beads/velocity/value: unit 'm' is not a velocity unit"
    ):
        si_factor("m", "velocity", where="f.h5: /particles/beads/velocity/value")
    with pytest.raises(
        UnitError, match=r"unit 'parsec' has no known conversion to SI .*units=\{'force': 'N'\}"
    ):
        si_factor("parsec", "force", where="f.h5: /particles/beads/force/value")
    with pytest.raises(UnitError, match=r"unknown unit symbol 'Xm'"):
        si_factor("Xm", "length", where="f.h5: /a/position/value")
