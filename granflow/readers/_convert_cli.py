"""``granflow convert lammps|liggghts|yade ...``: another engine's run into granflow's layout.

Column mappings are given as ``key=column`` pairs separated by commas, a vector as a
range ``c_pl[2:4]`` (= ``c_pl[2] c_pl[3] c_pl[4]``)::

    granflow convert lammps atoms.dump --contacts contacts.dump --dt 5e-6 \\
        --contact-columns id1=c_pid[1],id2=c_pid[2],normal_force=c_pl[2:4],tangential_force=c_pl[5:7] \\
        --wall-columns flag=f_wall[1],force=f_wall[2:4] --drum-radius 0.018 --gravity 9.81 -o run.h5

or in a TOML file (``--columns map.toml``) with ``[contact_columns]`` and ``[wall_columns]``
tables whose vector values are lists of three names (or a range string).
"""

from __future__ import annotations

import argparse
import re
import sys

_RANGE = re.compile(r"^(?P<stem>.+)\[(?P<a>\d+):(?P<b>\d+)\]$")
_VECTORS = {"force", "normal_force", "tangential_force", "point"}


def _expand(key: str, value) -> object:
    if isinstance(value, (list, tuple)):
        return tuple(str(v) for v in value)
    m = _RANGE.match(str(value))
    if m:
        a, b = int(m["a"]), int(m["b"])
        if b - a != 2:
            raise argparse.ArgumentTypeError(
                f"{key}={value}: a range names three columns, e.g. c_pl[2:4]"
            )
        return tuple(f"{m['stem']}[{k}]" for k in range(a, b + 1))
    if key in _VECTORS:
        raise argparse.ArgumentTypeError(
            f"{key}={value}: {key} is a vector; give a range of three columns, e.g. {key}=c_pl[2:4]"
        )
    return str(value)


def parse_columns(text: str) -> dict:
    """``id1=c_pid[1],force=c_pl[2:4]`` -> ``{"id1": "c_pid[1]", "force": (...)}``."""
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value:
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected key=column (e.g. id1=c_pid[1] or force=c_pl[2:4])"
            )
        out[key.strip()] = _expand(key.strip(), value.strip())
    return out


def _mapping_file(path: str) -> dict:
    import tomllib

    with open(path, "rb") as f:
        data = tomllib.load(f)
    return {
        name: {k: _expand(k, v) for k, v in data[name].items()}
        for name in ("contact_columns", "wall_columns")
        if name in data
    }


def _command(args: argparse.Namespace) -> int:
    from granflow.readers import lammps

    mapping = _mapping_file(args.columns) if args.columns else {}
    if args.contact_columns is not None:
        mapping["contact_columns"] = args.contact_columns
    if args.wall_columns is not None:
        mapping["wall_columns"] = args.wall_columns
    gravity = None
    if args.gravity is not None:
        gravity = args.gravity[0] if len(args.gravity) == 1 else args.gravity
    preset = args.preset or ("liggghts" if args.engine == "liggghts" else None)
    try:
        out = lammps.convert(
            args.atoms,
            args.output,
            contacts=args.contacts,
            wall_contacts=args.wall_contacts,
            dt=args.dt,
            units=args.units,
            drum_radius=args.drum_radius,
            drum_axis=args.drum_axis,
            gravity=gravity,
            particle_density=args.particle_density,
            overwrite=args.overwrite,
            preset=preset,
            progress=None if not args.quiet else False,
            **mapping,
        )
    except (ValueError, OSError) as exc:  # every refusal names the file and the fix
        print(f"granflow convert: {exc}", file=sys.stderr)
        return 1
    print(out)
    return 0


def _yade_command(args: argparse.Namespace) -> int:
    from granflow.readers import yade

    try:
        out = yade.convert(
            args.frames,
            args.output,
            drum_radius=args.drum_radius,
            drum_axis=args.drum_axis,
            overwrite=args.overwrite,
            progress=None if not args.quiet else False,
        )
    except (ValueError, OSError) as exc:
        print(f"granflow convert: {exc}", file=sys.stderr)
        return 1
    print(out)
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow convert lammps ATOMS [--contacts FILE] --dt DT ... -o run.h5``."""
    parser = subparsers.add_parser(
        "convert",
        help="convert another engine's dumps (LAMMPS, LIGGGHTS, YADE) into a granflow H5MD file",
        description=__doc__.split("\n\n")[0],
    )
    engines = parser.add_subparsers(dest="engine", metavar="ENGINE", required=True)
    for engine, helptext in (
        ("lammps", "LAMMPS dump custom (+ dump local contacts)"),
        ("liggghts", "LIGGGHTS dump custom + pair/gran/local and wall/gran/local dumps"),
    ):
        p = engines.add_parser(
            engine,
            help=helptext,
            description=__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.add_argument("atoms", help="dump custom text file (plain or .gz)")
        p.add_argument("-o", "--output", required=True, help="H5MD file to write")
        p.add_argument("--contacts", help="dump local file of the pair contacts")
        p.add_argument("--wall-contacts", help="dump local file of the wall contacts (LIGGGHTS)")
        p.add_argument("--dt", type=float, required=True, help="the run's time step (run units)")
        p.add_argument("--units", default="si", help="the run's LAMMPS units style: si or cgs")
        p.add_argument(
            "--contact-columns",
            type=parse_columns,
            default=None,
            help="id1=...,id2=...,force=a[1:3] or normal_force=...,tangential_force=...",
        )
        p.add_argument(
            "--wall-columns",
            type=parse_columns,
            default=None,
            help="flag=f_wall[1],force=f_wall[2:4][,point=f_wall[5:7]]; with "
            "--wall-contacts: id=...,force=...[,point=...]",
        )
        p.add_argument("--columns", help="TOML file with [contact_columns] and [wall_columns]")
        p.add_argument(
            "--preset",
            choices=["lammps", "liggghts"],
            default=None,
            help="the column names of the recipe of docs/importers.rst",
        )
        p.add_argument("--drum-radius", type=float, help="drum radius (run units)")
        p.add_argument("--drum-axis", default="y", choices=["x", "y", "z"], help="drum axis")
        p.add_argument(
            "--gravity",
            type=float,
            nargs="+",
            help="fix gravity acceleration: g (meaning 0 0 -g) or gx gy gz (run units)",
        )
        p.add_argument("--particle-density", type=float, help="bead density for dumps without mass")
        p.add_argument("--overwrite", action="store_true", help="replace the output file")
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
        p.set_defaults(func=_command)
    p = engines.add_parser(
        "yade",
        help="a folder of frames written inside YADE by granflow's exporter",
        description="Convert the frames of granflow/readers/yade_export.py (run inside YADE) "
        "into a granflow H5MD file; `python -m granflow.readers.yade --exporter` "
        "prints the exporter's path.",
    )
    p.add_argument("frames", help="the exporter's folder (meta.json, frame_*.npz)")
    p.add_argument("-o", "--output", required=True, help="H5MD file to write")
    p.add_argument("--drum-radius", type=float, help="drum radius [m], axis through the origin")
    p.add_argument("--drum-axis", default="y", choices=["x", "y", "z"], help="drum axis")
    p.add_argument("--overwrite", action="store_true", help="replace the output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_yade_command)
