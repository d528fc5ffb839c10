"""``granflow bench convert``: LAMMPS dump conversion speed against pandas and numpy.

The test dump is made of the committed fixture (tests/data/lammps, 174 beads, 3 frames):
``--copies`` copies per frame with offset ids (40: 6960 beads, the scaled drum's size) and
``--frames`` frames, so the figures are those of real LAMMPS text (13 significant digits). Three readings of the same bytes are timed, best of ``--repeat``:

* ``granflow parse``: :class:`granflow.readers._dump.DumpReader` over every frame of the
  atoms dump (headers, ids, one float64 block per frame);
* ``pandas.read_csv`` and ``numpy.loadtxt``: the same numbers, the frame headers removed
  beforehand (they cannot skip LAMMPS's headers themselves), so they do less work;
* ``MDAnalysis`` ``LAMMPSDUMP``: its reader over the atoms dump (topology, frame index
  and every column, ``additional_columns=True``), the route of a ``Universe``;
* ``granflow convert``: the whole conversion of atoms + contacts (parse, reorder, branch
  vectors, force balance, H5MD write with gzip), in MB of dump text per second;
* the two routes from an atoms dump to its kinetic fields (density, velocity, kinetic
  stress, L of every frame): ``granflow.open(universe)`` of an MDAnalysis ``LAMMPSDUMP``
  Universe, against converting the atoms dump and opening the file.

Usage: ``granflow bench convert [--frames 6] [--copies 40] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import gzip
import os
import pathlib
import sys
import tempfile
import time
import warnings

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "lammps"


def _frames(path: pathlib.Path) -> list[str]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        text = f.read()
    return ["ITEM: TIMESTEP\n" + p for p in text.split("ITEM: TIMESTEP\n")[1:]]


def _tiled(frames: list[str], n_frames: int, copies: int, id_columns: tuple[str, ...]) -> str:
    """``n_frames`` frames, each ``copies`` copies of a fixture frame with ids offset.

    The copies overlap in space but not in ids, so every frame is ``copies`` independent
    drums to the converter (their contacts and force balance are each copy's own): the
    size of a production frame, the numbers of real LAMMPS text.
    """
    out = []
    for k in range(n_frames):
        lines = frames[k % len(frames)].split("\n")
        columns = lines[8].split()[2:]
        rows = [line.split() for line in lines[9:] if line.strip()]
        ids = [columns.index(c) for c in id_columns]
        body = []
        for c in range(copies):
            for row in rows:
                row = list(row)
                for i in ids:
                    row[i] = str(int(row[i]) + 100000 * c)
                body.append(" ".join(row))
        lines[1] = str(2000 + 200 * k)
        lines[3] = str(len(body))
        out.append("\n".join(lines[:9] + body) + "\n")
    return "".join(out)


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="granflow bench convert", description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=6)
    p.add_argument(
        "--copies", type=int, default=40, help="fixture drums per frame (174 beads each)"
    )
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)

    import pandas as pd

    from granflow.readers import lammps
    from granflow.readers._dump import DumpReader

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        atoms, contacts = tmp / "atoms.dump", tmp / "contacts.dump"
        atoms.write_text(_tiled(_frames(DATA / "atoms.si.dump"), args.frames, args.copies, ("id",)))
        contacts.write_text(
            _tiled(
                _frames(DATA / "contacts.si.dump.gz"),
                args.frames,
                args.copies,
                ("c_pid[1]", "c_pid[2]"),
            )
        )
        # the numbers alone, for readers that cannot skip the frame headers
        rows = tmp / "rows.txt"
        with open(atoms) as f, open(rows, "w") as g:
            g.writelines(line for line in f if line[:1] in "-0123456789" and line.count(" ") > 3)
        mb_atoms = atoms.stat().st_size / 1e6
        mb_all = mb_atoms + contacts.stat().st_size / 1e6

        def parse():
            with DumpReader(atoms, "ATOMS") as r:
                for _ in r:
                    pass

        def read_csv():
            pd.read_csv(rows, sep=" ", header=None, dtype=np.float64, engine="c")

        def loadtxt():
            np.loadtxt(rows, dtype=np.float64)

        def mdanalysis():
            import MDAnalysis as mda

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                u = mda.Universe(
                    str(atoms),
                    topology_format="LAMMPSDUMP",
                    format="LAMMPSDUMP",
                    lammps_coordinate_convention="unscaled",
                    additional_columns=True,
                )
                for _ in u.trajectory:
                    pass

        def convert():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                lammps.convert(
                    atoms,
                    tmp / "run.h5",
                    contacts=contacts,
                    dt=5e-6,
                    preset="lammps",
                    drum_radius=0.018,
                    gravity=9.81,
                    overwrite=True,
                    progress=False,
                )

        def universe_fields():
            import MDAnalysis as mda

            import granflow

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                u = mda.Universe(
                    str(atoms),
                    topology_format="LAMMPSDUMP",
                    format="LAMMPSDUMP",
                    dt=5e-6,
                    additional_columns=["radius"],
                )
                granflow.open(u, units="si", drum_radius=0.018).load()

        def convert_fields():
            import granflow

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                lammps.convert(
                    atoms,
                    tmp / "atoms.h5",
                    dt=5e-6,
                    drum_radius=0.018,
                    gravity=9.81,
                    overwrite=True,
                    progress=False,
                )
                granflow.open(tmp / "atoms.h5").load()

        results = [
            ("granflow parse (atoms)", mb_atoms, _best(parse, args.repeat)),
            (
                "pandas.read_csv (atoms rows)",
                rows.stat().st_size / 1e6,
                _best(read_csv, args.repeat),
            ),
            ("numpy.loadtxt (atoms rows)", rows.stat().st_size / 1e6, _best(loadtxt, args.repeat)),
            ("MDAnalysis LAMMPSDUMP (atoms)", mb_atoms, _best(mdanalysis, args.repeat)),
            ("granflow convert (atoms+contacts)", mb_all, _best(convert, args.repeat)),
            ("fields: open(Universe) (atoms)", mb_atoms, _best(universe_fields, args.repeat)),
            ("fields: convert + open (atoms)", mb_atoms, _best(convert_fields, args.repeat)),
        ]
    print(
        f"{args.frames} frames of {174 * args.copies} beads; atoms dump {mb_atoms:.2f} MB, with contacts "
        f"{mb_all:.2f} MB; best of {args.repeat}; python {sys.version.split()[0]}, "
        f"{os.cpu_count()} cores"
    )
    print(f"{'reader':36s} {'MB':>7s} {'s':>8s} {'MB/s':>8s}")
    for name, mb, s in results:
        print(f"{name:36s} {mb:7.2f} {s:8.3f} {mb / s:8.1f}")
    fastest = max(r[1] / r[2] for r in results[1:3])
    print(
        f"granflow parse / fastest of pandas and numpy: {results[0][1] / results[0][2] / fastest:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
