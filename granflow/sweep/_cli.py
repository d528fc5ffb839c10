"""``granflow sweep``: the command line of :func:`granflow.sweep.sweep`.

Every scalar parameter of :meth:`granflow.Scene.drum` becomes a flag (``--drum-diameter``,
``--fill``, ...), read from its signature, so the command follows the scene without a
hand-kept list.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from typing import Any

from granflow.errors import SweepError

from ._run import sweep

__all__ = ["add_parser"]

DESCRIPTION = (
    "``granflow sweep``: the test space of the reference, nine drum speeds on dask.distributed."
)

# Scene.drum parameters set by the sweep itself or not expressible as one flag
_NOT_FLAGS = {"rpm", "seed", "material", "drum_material", "gravity"}


def _scene_parameters() -> list[tuple[str, Any, str]]:
    """(name, default, annotation) of the scalar Scene.drum parameters."""
    try:
        from granflow.dem import Scene

        sig = inspect.signature(Scene.drum)
    except (ImportError, AttributeError):  # engine not in this build: the pinned set
        return [
            ("drum_diameter", 0.15, "float"),
            ("drum_length", 0.024, "float"),
            ("bead_diameter", 0.003, "float"),
            ("fill", 0.4, "float"),
        ]
    out = []
    for name, par in sig.parameters.items():
        if name in _NOT_FLAGS or par.kind in (par.VAR_KEYWORD, par.VAR_POSITIONAL):
            continue
        d = par.default
        if d is inspect.Parameter.empty or not (d is None or isinstance(d, (bool, int, float))):
            continue
        out.append((name, d, str(par.annotation)))
    return out


def _flag_type(default, annotation: str):
    if isinstance(default, bool):
        return None
    if isinstance(default, int) or "int" in annotation and "float" not in annotation:
        return int
    return float


def _command(args: argparse.Namespace) -> int:
    scene = {}
    for name, default, _ in _scene_parameters():
        value = getattr(args, name, None)
        if value is not None and value != default:
            scene[name] = value
    try:
        seeds = [int(s) for s in str(args.seeds).split(",") if s.strip()]
        res = sweep(
            args.rpm,
            args.output,
            scene=scene,
            seeds=seeds,
            settle=args.settle,
            duration=args.duration,
            snapshot_every=args.snapshot_every,
            settle_snapshot_every=args.settle_snapshot_every,
            dt=args.dt,
            scheduler=args.scheduler,
            workers=args.workers,
            threads=args.threads,
        )
    except (SweepError, ValueError, FileNotFoundError) as exc:
        # a refusal, like every other command's: one line on stderr, exit status 2
        text = str(exc).strip()
        msg = text.splitlines()[0] if text else type(exc).__name__
        print(f"granflow sweep: error: {msg}", file=sys.stderr)
        return 2
    print(
        f"{len(res.rpm)} speeds x {len(res.seeds)} seed(s) in {res.seconds:.1f} s "
        f"({len(res.reused)} run files reused)"
    )
    for paths in res.runs.values():
        for p in paths:
            print(p)
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow sweep --rpm 7:63:7 -o DIR [scene flags] ...``."""
    parser = subparsers.add_parser(
        "sweep",
        help="run the test space (several drum speeds) on dask.distributed",
        description=DESCRIPTION,
    )
    parser.add_argument(
        "--rpm",
        default="7:63:7",
        help="speeds: start:stop:step (stop included) or a list (default 7:63:7)",
    )
    parser.add_argument("-o", "--output", default="sweep", help="output folder (default sweep/)")
    parser.add_argument(
        "--settle",
        type=float,
        default=1.0,
        help="simulated seconds of settling at each speed (default 1.0)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=2.0,
        help="simulated seconds recorded at each speed (default 2.0)",
    )
    parser.add_argument(
        "--snapshot-every", type=int, default=10_000, help="steps between snapshots (default 10000)"
    )
    parser.add_argument(
        "--settle-snapshot-every",
        type=int,
        default=None,
        help="steps between snapshots while settling (default --snapshot-every)",
    )
    parser.add_argument(
        "--dt", type=float, default=None, help="time step in s (default: engine rule)"
    )
    parser.add_argument(
        "--seeds", default="0", help="comma-separated seeds, one chain each (default 0)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="address of an existing dask scheduler (default: a LocalCluster)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="LocalCluster worker processes (default: CPU count)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="numba threads per simulation (default: CPUs // workers)",
    )
    group = parser.add_argument_group("scene (granflow.Scene.drum parameters)")
    for name, default, ann in _scene_parameters():
        flag = "--" + name.replace("_", "-")
        if isinstance(default, bool):
            group.add_argument(
                flag,
                action="store_true",
                default=default,
                help=f"Scene.drum {name} (default {default})",
            )
        else:
            group.add_argument(
                flag,
                type=_flag_type(default, ann),
                default=default,
                help=f"Scene.drum {name} (default {default})",
            )
    parser.set_defaults(func=_command)
