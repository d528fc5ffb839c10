"""Rewrite an ``atom_style sphere`` LAMMPS data file from units si to units cgs, exactly.

The numbers are scaled as decimal text (``decimal.Decimal``), so the cgs run starts from
the state of the si run to the last digit written: the two runs of the fixture are twins.
Usage: ``python3 si_to_cgs.py data.settled.si data.settled.cgs``.
"""

import sys
from decimal import Decimal

L = Decimal(100)  # cm per m
M = Decimal(1000)  # g per kg
# scale factors of the columns of each section (None: copy the column unchanged)
ATOMS = (
    None,
    None,
    L,
    M / L**3,
    L,
    L,
    L,
    None,
    None,
    None,
)  # id type diameter density x y z ix iy iz
VELOCITIES = (None, L, L, L, None, None, None)  # id vx vy vz omegax omegay omegaz (rad s-1)


def scaled(token: str, factor) -> str:
    return token if factor is None else format((Decimal(token) * factor).normalize(), "g")


def main(src: str, dst: str) -> None:
    section = None
    out = []
    for line in open(src):
        words = line.split()
        if line[:1].isalpha() and not line.startswith("LAMMPS"):
            section = words[0]
        elif len(words) == 4 and words[2].endswith("lo"):  # "xlo xhi" box lines
            words = [scaled(w, L) for w in words[:2]] + words[2:]
            line = " ".join(words) + "\n"
        elif words and section in ("Atoms", "Velocities"):
            factors = ATOMS if section == "Atoms" else VELOCITIES
            line = " ".join(scaled(w, f) for w, f in zip(words, factors)) + "\n"
        out.append(line)
    open(dst, "w").writelines(out)


if __name__ == "__main__":
    main(*sys.argv[1:3])
