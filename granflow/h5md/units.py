"""Unit strings of the H5MD units module, converted to SI factors.

H5MD writes a unit as space-separated symbols with optional integer powers and an optional
leading numerical factor: ``"m s-1"``, ``"kJ mol-1 nm-1"``, ``"Angstrom ps-1"``,
``"1e-3 m"``. :func:`si_factor` returns the factor that converts a value in that unit to SI
and checks its dimension (so a force labelled ``"m"`` is refused instead of silently
mis-scaled). ``mol`` is Avogadro's number of particles: ``kJ mol-1`` becomes joule per
particle, the quantity a per-particle trajectory means.
"""

from __future__ import annotations

import math
import re

from granflow.errors import UnitError

AVOGADRO = 6.02214076e23

# dimension exponents: (length, mass, time, temperature)
L = (1, 0, 0, 0)
M = (0, 1, 0, 0)
T = (0, 0, 1, 0)
K = (0, 0, 0, 1)
ONE = (0, 0, 0, 0)


def _dim(l=0, m=0, t=0, k=0):
    return (l, m, t, k)


#: expected dimension of each granflow quantity
DIMENSIONS = {
    "length": _dim(l=1),
    "time": _dim(t=1),
    "velocity": _dim(l=1, t=-1),
    "force": _dim(l=1, m=1, t=-2),
    "mass": _dim(m=1),
    "angular_velocity": _dim(t=-1),
    "energy": _dim(l=2, m=1, t=-2),
    "dimensionless": ONE,
}

# symbol -> (factor to SI, dimension, accepts SI prefixes)
_SYMBOLS = {
    "m": (1.0, _dim(l=1), True),
    "metre": (1.0, _dim(l=1), False),
    "meter": (1.0, _dim(l=1), False),
    "Angstrom": (1e-10, _dim(l=1), False),
    "angstrom": (1e-10, _dim(l=1), False),
    "A": (1e-10, _dim(l=1), False),
    "\u00c5": (1e-10, _dim(l=1), False),
    "g": (1e-3, _dim(m=1), True),
    "u": (1.66053906660e-27, _dim(m=1), False),
    "amu": (1.66053906660e-27, _dim(m=1), False),
    "Da": (1.66053906660e-27, _dim(m=1), True),
    "s": (1.0, _dim(t=1), True),
    "second": (1.0, _dim(t=1), False),
    "sec": (1.0, _dim(t=1), False),
    "AKMA": (4.888821e-14, _dim(t=1), False),
    "min": (60.0, _dim(t=1), False),
    "N": (1.0, _dim(l=1, m=1, t=-2), True),
    "Newton": (1.0, _dim(l=1, m=1, t=-2), False),
    "J": (1.0, _dim(l=2, m=1, t=-2), True),
    "cal": (4.184, _dim(l=2, m=1, t=-2), True),
    "eV": (1.602176634e-19, _dim(l=2, m=1, t=-2), True),
    "Pa": (1.0, _dim(l=-1, m=1, t=-2), True),
    "W": (1.0, _dim(l=2, m=1, t=-3), True),
    "K": (1.0, _dim(k=1), False),
    "mol": (AVOGADRO, ONE, True),
    "rad": (1.0, ONE, False),
    "1": (1.0, ONE, False),
}

_PREFIXES = {
    "Y": 1e24,
    "Z": 1e21,
    "E": 1e18,
    "P": 1e15,
    "T": 1e12,
    "G": 1e9,
    "M": 1e6,
    "k": 1e3,
    "h": 1e2,
    "da": 1e1,
    "d": 1e-1,
    "c": 1e-2,
    "m": 1e-3,
    "u": 1e-6,
    "\u00b5": 1e-6,
    "n": 1e-9,
    "p": 1e-12,
    "f": 1e-15,
    "a": 1e-18,
    "z": 1e-21,
    "y": 1e-24,
}

_TOKEN = re.compile(r"^([^\d+\-^]+)\^?([+-]?\d+)?$")


def _symbol(sym: str):
    if sym in _SYMBOLS:
        factor, dim, _ = _SYMBOLS[sym]
        return factor, dim
    for prefix in sorted(_PREFIXES, key=len, reverse=True):
        if sym.startswith(prefix):
            base = sym[len(prefix) :]
            if base in _SYMBOLS and _SYMBOLS[base][2]:
                factor, dim, _ = _SYMBOLS[base]
                return _PREFIXES[prefix] * factor, dim
    return None


def parse_unit(unit: str) -> tuple[float, tuple[int, int, int, int]]:
    """Parse an H5MD unit string into (factor to SI, dimension exponents).

    Raises
    ------
    ValueError
        With the offending token, when a symbol is unknown.
    """
    factor = 1.0
    dim = [0, 0, 0, 0]
    # a leading number ("1e-3 m") is a scale factor
    tokens = unit.replace("*", " ").split() or ["1"]
    for i, tok in enumerate(tokens):
        if i == 0:
            try:
                factor *= float(tok)
                continue
            except ValueError:
                pass
        match = _TOKEN.match(tok)
        parsed = _symbol(match.group(1)) if match else None
        if parsed is None:
            raise ValueError(f"unknown unit symbol {tok!r}")
        power = int(match.group(2)) if match.group(2) else 1
        f, d = parsed
        factor *= f**power
        for k in range(4):
            dim[k] += power * d[k]
    return factor, tuple(dim)


def si_factor(unit: str | bytes, quantity: str, *, where: str) -> float:
    """Factor converting values labelled ``unit`` to SI, checking it is a ``quantity``.

    Parameters
    ----------
    unit : str
        The ``unit`` attribute (H5MD units module syntax).
    quantity : str
        A key of :data:`DIMENSIONS` ("length", "velocity", ...).
    where : str
        "file.h5: /particles/beads/position/value", for the message.

    Raises
    ------
    UnitError
        When the unit is unknown or has another dimension than ``quantity``.
    """
    if isinstance(unit, bytes):
        try:
            unit = unit.decode()
        except UnicodeDecodeError:
            raise UnitError(
                f"{where}: unit {unit!r} is not UTF-8 text. Fix: rewrite the 'unit' "
                f"attribute as text such as {_EXAMPLES[quantity]!r}."
            ) from None
    elif not isinstance(unit, str):
        raise UnitError(
            f"{where}: unit {unit!r} is a {type(unit).__name__}, not text. Fix: rewrite the "
            f"'unit' attribute as text such as {_EXAMPLES[quantity]!r}."
        )
    expected = DIMENSIONS[quantity]
    try:
        factor, dim = parse_unit(unit)
    except ValueError as exc:
        raise UnitError(
            f"{where}: unit {unit!r} has no known conversion to SI ({exc}); expected a "
            f"{quantity} unit such as {_EXAMPLES[quantity]!r}. Fix: correct the 'unit' "
            f"attribute in the file, or pass units={{{_element_hint(where)!r}: "
            f"{_EXAMPLES[quantity]!r}}} to granflow.open / granflow.readers.universe to "
            "say what the values are."
        ) from None
    if dim != expected:
        raise UnitError(
            f"{where}: unit {unit!r} is not a {quantity} unit (its dimension is "
            f"{_format_dim(dim)}, a {quantity} is {_format_dim(expected)}). Fix: correct "
            f"the 'unit' attribute, or pass units={{{_element_hint(where)!r}: "
            f"{_EXAMPLES[quantity]!r}}}."
        )
    if not (math.isfinite(factor) and factor > 0):
        # "0 m" would zero every position, "-1 m s-1" flip every velocity
        raise UnitError(
            f"{where}: unit {unit!r} has the factor {factor!r}; a unit's factor must be "
            f"finite and > 0. Fix: correct the 'unit' attribute (e.g. {_EXAMPLES[quantity]!r})."
        )
    return factor


_EXAMPLES = {
    "length": "m",
    "time": "s",
    "velocity": "m s-1",
    "force": "N",
    "mass": "kg",
    "angular_velocity": "rad s-1",
    "energy": "J",
    "dimensionless": "1",
}


def _element_hint(where: str) -> str:
    parts = [p for p in where.split(":")[-1].strip().split("/") if p]
    for name in reversed(parts):
        if name not in ("value", "time", "step", "edges"):
            return name
    return parts[-1] if parts else "position"


def _format_dim(dim) -> str:
    names = ("m", "kg", "s", "K")
    out = [f"{n}{'' if p == 1 else p}" for n, p in zip(names, dim) if p]
    return " ".join(out) if out else "dimensionless"
