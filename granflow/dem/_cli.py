"""``granflow simulate``: run the DEM engine from the shell.

Four ways to say what to run (exactly one)::

    granflow simulate --rpm 35 --drum-diameter 0.15 --fill 0.4 --duration 1.0 -o run.h5
    granflow simulate scene.toml -o run.h5              # Scene.from_file (.toml or .json)
    granflow simulate --from-run rpm28.h5 --rpm 35 -o rpm35.h5   # Scene.from_run, last frame
    granflow simulate --resume run.h5 [--duration 2.0]  # continue a finished or killed run

Without a scene file, ``--from-run`` or ``--resume`` the flags build ``Scene.drum`` (the
scaled drum of the reference study by default). ``--write-scene scene.toml`` writes the
scene the flags describe and stops, a starting point for hand-edited scenes.

User errors (impossible scenes, a missing file, an existing output) print one line on
stderr and exit with status 2; an interrupted run (Ctrl-C) says how to resume it and exits
with status 130.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

__all__ = ["add_parser", "run"]

#: flags that build Scene.drum: (flag, Scene.drum keyword, type, help)
_DRUM_FLAGS = (
    ("--drum-diameter", "drum_diameter", "length", "drum inner diameter [m] (default 0.15)"),
    ("--drum-length", "drum_length", "length", "periodic axial length [m] (default 0.024)"),
    ("--bead-diameter", "bead_diameter", "length", "bead diameter [m] (default 0.003)"),
    ("--fill", "fill", "fraction", "fraction of the drum volume filled, in (0, 1) (default 0.4)"),
    ("--seed", "seed", "int", "seed of the initial random velocities (default 0)"),
    ("--speed", "speed", "nonneg", "std of each initial velocity component [m s-1] (default 0.1)"),
)
#: flags that change the drum's speed; they also apply to a scene file and to --from-run
_SPEED_FLAGS = (
    ("--rpm", "rpm", "float", "drum speed [rev min-1] (default 35)"),
    (
        "--rpm-final",
        "rpm_final",
        "float",
        "ramp the speed linearly to this rpm (needs --ramp-steps)",
    ),
    ("--ramp-steps", "ramp_steps", "int", "length of the speed ramp [integrator steps]"),
)


class UserError(Exception):
    """A mistake on the command line: printed as one line, exit status 2."""


# ------------------------------------------------------------------------- arg types
def _number(kind: str):
    def convert(text: str):
        try:
            value = int(text) if kind in ("int", "posint") else float(text)
        except ValueError:
            what = "an integer" if kind in ("int", "posint") else "a number"
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if kind != "int" and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if kind in ("length", "posint", "positive") and value <= 0:
            raise argparse.ArgumentTypeError(f"expected a value > 0, got {text!r}")
        if kind == "nonneg" and value < 0:
            raise argparse.ArgumentTypeError(f"expected a value >= 0, got {text!r}")
        if kind == "fraction" and not 0 < value < 1:
            raise argparse.ArgumentTypeError(f"expected a fraction in (0, 1), got {text!r}")
        return value

    convert.__name__ = {"int": "integer", "posint": "positive integer", "fraction": "fraction"}.get(
        kind, "number"
    )
    return convert


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``granflow simulate`` on the ``granflow`` command's subparsers."""
    p = subparsers.add_parser(
        "simulate",
        help="run the DEM engine and write an H5MD trajectory",
        description="Run the DEM engine and write an H5MD trajectory. Say what to run with "
        "one of: a scene file, --from-run, --resume, or the Scene.drum flags below.",
        epilog="examples:\n"
        "  granflow simulate --rpm 35 --fill 0.4 --duration 1.0 -o run.h5\n"
        "  granflow simulate scene.toml -o run.h5\n"
        "  granflow simulate --from-run rpm28.h5 --rpm 35 --duration 2 -o rpm35.h5\n"
        "  granflow simulate --resume run.h5 --duration 2.0",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_argument_group("what to run (one of)")
    src.add_argument(
        "scene",
        nargs="?",
        metavar="SCENE",
        help="scene file (.toml or .json) written by Scene.to_file, or with a "
        "[drum_scene] table of Scene.drum arguments",
    )
    src.add_argument(
        "--from-run",
        metavar="RUN.h5",
        type=pathlib.Path,
        help="start from a frame of an earlier run (Scene.from_run)",
    )
    src.add_argument(
        "--frame",
        type=_number("int"),
        default=-1,
        metavar="K",
        help="frame of --from-run to start from (default -1: the last)",
    )
    src.add_argument(
        "--resume",
        metavar="RUN.h5",
        type=pathlib.Path,
        help="continue a finished or killed run in place, from its checkpoint",
    )
    src.add_argument(
        "--previous-checkpoint",
        action="store_true",
        help="with --resume: drop a damaged newest checkpoint and continue from "
        "the previous one (the error of a damaged checkpoint says when)",
    )

    drum = p.add_argument_group("drum scene (Scene.drum; defaults: the scaled reference drum)")
    for flag, dest, kind, text in _DRUM_FLAGS + _SPEED_FLAGS:
        metavar = {"length": "M", "fraction": "F", "int": "N", "nonneg": "V"}.get(kind, "RPM")
        drum.add_argument(
            flag, dest=dest, type=_number(kind), default=None, help=text, metavar=metavar
        )
    drum.add_argument(
        "--no-tension",
        action="store_true",
        default=None,
        help="normal force never pulls (damping recalibrated to keep en)",
    )

    run_ = p.add_argument_group("run")
    run_.add_argument(
        "-o",
        "--output",
        type=pathlib.Path,
        metavar="OUT.h5",
        help="trajectory file to write (H5MD)",
    )
    run_.add_argument(
        "--duration",
        metavar="S",
        type=_number("positive"),
        default=None,
        help="simulated time of the whole run [s] (default 1.0; with --resume: "
        "the total to reach, default: the duration the run was started with)",
    )
    run_.add_argument(
        "--dt",
        metavar="S",
        type=_number("positive"),
        default=None,
        help="time step [s] (default: from the contact duration tc)",
    )
    run_.add_argument(
        "--snapshot-every",
        metavar="STEPS",
        type=_number("posint"),
        default=None,
        help="integrator steps between snapshots (default 10000)",
    )
    run_.add_argument(
        "--threads",
        metavar="N",
        type=_number("posint"),
        default=None,
        help="numba threads (default: all cores)",
    )
    run_.add_argument(
        "--skin",
        metavar="M",
        type=_number("length"),
        default=None,
        help="Verlet skin of the neighbour lists [m] (default 0.1 bead diameter)",
    )
    run_.add_argument(
        "--sort-beads",
        choices=("rebuild", "start", "never"),
        default=None,
        help="step the beads in cell order: re-sorted at every neighbour-list rebuild "
        "(default), sorted once at the start, or never; output stays in the scene's order",
    )
    run_.add_argument(
        "--compression",
        choices=("gzip", "lzf", "none"),
        default=None,
        help="filter of the per-frame datasets (default gzip, level 1)",
    )
    run_.add_argument("--overwrite", action="store_true", help="replace an existing OUT.h5")
    run_.add_argument("--no-progress", action="store_true", help="no progress bar")
    run_.add_argument(
        "--write-scene",
        type=pathlib.Path,
        metavar="SCENE.toml",
        help="write the scene (.toml or .json) and stop, without simulating",
    )
    p.set_defaults(func=run)
    return p


# ----------------------------------------------------------------------------- run
def _command_line(args: argparse.Namespace) -> str:
    """The command, rebuilt from the parsed arguments (recorded in /parameters)."""
    import shlex

    words = ["granflow", "simulate"]
    if args.scene is not None:
        words.append(str(args.scene))
    for flag, dest in (("--from-run", "from_run"), ("--frame", "frame")):
        value = getattr(args, dest)
        if value is not None and not (dest == "frame" and value == -1):
            words += [flag, str(value)]
    for flag, dest, _, _ in _DRUM_FLAGS + _SPEED_FLAGS:
        if getattr(args, dest) is not None:
            words += [flag, repr(getattr(args, dest))]
    for flag, dest in (
        ("--duration", "duration"),
        ("--dt", "dt"),
        ("--snapshot-every", "snapshot_every"),
        ("--threads", "threads"),
        ("--skin", "skin"),
        ("--sort-beads", "sort_beads"),
        ("--compression", "compression"),
    ):
        if getattr(args, dest) is not None:
            words += [flag, str(getattr(args, dest))]
    if args.no_tension:
        words.append("--no-tension")
    words += ["-o", str(args.output)]
    return shlex.join(words)


def run_annotations(**attrs):
    from granflow.h5md import run_annotations as annotate

    return annotate(**{k: v for k, v in attrs.items() if v is not None})


def _api():
    """The engine's public API (imported late: parsing never compiles numba kernels)."""
    from granflow.dem import Scene, simulate

    return Scene, simulate


def _given(args, specs) -> dict:
    return {dest: getattr(args, dest) for _, dest, _, _ in specs if getattr(args, dest) is not None}


def _flag_names(args, specs) -> list[str]:
    return [flag for flag, dest, _, _ in specs if getattr(args, dest) is not None]


def build_scene(args):
    """The Scene the arguments describe (not used with --resume)."""
    Scene, _ = _api()
    drum_kw = _given(args, _DRUM_FLAGS)
    speed_kw = _given(args, _SPEED_FLAGS)
    if args.no_tension:
        speed_kw["no_tension"] = True
    if args.scene is not None or args.from_run is not None:
        if drum_kw:
            what = f"scene file {args.scene}" if args.scene else f"--from-run {args.from_run}"
            raise UserError(
                f"{', '.join(_flag_names(args, _DRUM_FLAGS))} cannot change the beads of the "
                f"{what}; only --rpm, --rpm-final, --ramp-steps and --no-tension apply to it"
            )
        if args.scene is not None:
            scene = Scene.from_file(args.scene)
            return scene.replace(**speed_kw) if speed_kw else scene
        return Scene.from_run(args.from_run, frame=args.frame, **speed_kw)
    return Scene.drum(**drum_kw, **speed_kw)


def _check_sources(args) -> None:
    sources = [
        name
        for name, given in (
            (f"scene file {args.scene}", args.scene is not None),
            ("--from-run", args.from_run is not None),
            ("--resume", args.resume is not None),
        )
        if given
    ]
    if len(sources) > 1:
        raise UserError(
            f"give one of a scene file, --from-run or --resume; got {' and '.join(sources)}"
        )
    if args.previous_checkpoint and args.resume is None:
        raise UserError(
            "--previous-checkpoint chooses the checkpoint of --resume; give --resume RUN.h5 too"
        )
    if args.frame != -1 and args.from_run is None:
        raise UserError("--frame selects a frame of --from-run; give --from-run RUN.h5 too")
    if args.resume is not None:
        flags = _flag_names(args, _DRUM_FLAGS + _SPEED_FLAGS)
        flags += [
            f
            for f, v in (
                ("--dt", args.dt),
                ("--no-tension", args.no_tension),
                ("--snapshot-every", args.snapshot_every),
                ("--skin", args.skin),
                ("--sort-beads", args.sort_beads),
                ("--compression", args.compression),
                ("--overwrite", args.overwrite or None),
                ("--write-scene", args.write_scene),
            )
            if v is not None
        ]
        if flags:
            raise UserError(
                f"--resume continues {args.resume} with the scene and settings it was started "
                f"with; {', '.join(flags)} cannot change them (start a new run with --from-run "
                f"{args.resume} instead)"
            )
        if args.output is not None and args.output.resolve() != args.resume.resolve():
            raise UserError(
                f"--resume writes into {args.resume} itself; drop -o {args.output} (or use "
                f"--from-run {args.resume} -o {args.output} to start a new run from it)"
            )
        if not args.resume.is_file():
            raise UserError(f"{args.resume}: no such run to resume")
        if _is_live(args.resume):
            raise UserError(
                f"{args.resume}: is being written by a running simulation; wait "
                "for it to finish (or stop it with Ctrl-C), then --resume "
                f"{args.resume}"
            )
        return
    if args.write_scene is None and args.output is None:
        raise UserError("give the output file: -o OUT.h5")
    if args.scene is not None and not pathlib.Path(args.scene).is_file():
        raise UserError(f"{args.scene}: scene file not found")
    if args.from_run is not None and not args.from_run.is_file():
        raise UserError(f"{args.from_run}: run file not found (--from-run)")
    out = args.output
    if out is not None:
        if out.is_dir():
            raise UserError(f"{out}: is a directory; give a file name, e.g. -o {out / 'run.h5'}")
        if out.exists() and not args.overwrite:
            raise UserError(
                f"{out}: already exists; add --overwrite to replace it, or "
                f"--resume {out} to continue it"
            )
        if out.exists() and not out.is_file():
            raise UserError(
                f"{out}: is not a regular file (a device, a pipe or a socket); "
                "give a file name for the trajectory, e.g. -o run.h5"
            )
        if out.exists() and _is_live(out):
            raise UserError(
                f"{out}: is being written by a running simulation; --overwrite "
                "would destroy it. Wait for it to finish (or stop it and "
                f"--resume {out} later), or choose another -o"
            )
        if not out.parent.exists():
            raise UserError(f"{out.parent}: folder does not exist (for -o {out})")
        for other in (args.from_run, pathlib.Path(args.scene) if args.scene else None):
            if other is not None and other.resolve() == out.resolve():
                raise UserError(f"-o {out} would overwrite its own input; choose another output")


def _simulate_kwargs(args) -> dict:
    kw = {}
    if args.duration is not None:
        kw["duration"] = args.duration
    if args.dt is not None:
        kw["dt"] = args.dt
    if args.snapshot_every is not None:
        kw["snapshot_every"] = args.snapshot_every
    if args.threads is not None:
        kw["threads"] = args.threads
    if args.skin is not None:
        kw["skin"] = args.skin
    if args.sort_beads is not None:
        kw["sort_beads"] = {"rebuild": True, "start": "start", "never": False}[args.sort_beads]
    if args.compression is not None:
        kw["compression"] = args.compression
    kw["progress"] = not args.no_progress
    return kw


def run(args: argparse.Namespace) -> int:
    """Carry out ``granflow simulate`` (the parser's ``func``)."""
    import warnings

    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warning
        return _run(args)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """granflow's warnings as one line on stderr (no source line)."""
    from granflow.errors import GranflowWarning

    if issubclass(category, GranflowWarning):
        print(f"granflow simulate: warning: {message}", file=sys.stderr, flush=True)
    else:
        import warnings

        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def _run(args: argparse.Namespace) -> int:
    try:
        _check_sources(args)
        _, simulate = _api()
        kw = _simulate_kwargs(args)
        if args.resume is not None:
            target = args.resume
            if "duration" not in kw:
                kw["duration"] = _stored_duration(target)
            if args.previous_checkpoint:
                from granflow.h5md.checkpoint import discard_newest

                step = discard_newest(target)
                print(
                    f"{target}: newest checkpoint dropped; continuing from step {step}", flush=True
                )
            print(f"resuming {target} up to t = {kw['duration']:g} s", flush=True)
            with run_annotations(duration=kw["duration"]):
                result = simulate(None, target, resume=True, **kw)
        else:
            scene = build_scene(args)
            if args.write_scene is not None:
                path = scene.to_file(args.write_scene)
                print(f"wrote scene ({scene!r}) to {path}")
                if args.output is None:
                    return 0
            target = args.output
            if args.overwrite and target.exists():
                if _accepts(simulate, "overwrite"):
                    kw["overwrite"] = True
                else:
                    target.unlink()
            duration = kw.get("duration", _default(simulate, "duration"))
            print(f"simulating {scene!r} for {duration} s into {target}", flush=True)
            command = _command_line(args)
            with run_annotations(duration=duration if duration != "?" else None, command=command):
                result = simulate(scene, target, **kw)
    except KeyboardInterrupt:
        where = args.resume or args.output
        print(
            f"\ninterrupted; the snapshots written so far are in {where}; continue with: "
            f"granflow simulate --resume {where}",
            file=sys.stderr,
        )
        return 130
    except UserError as exc:
        return _fail(exc)
    except (
        ValueError,
        FileNotFoundError,
        FileExistsError,
        IsADirectoryError,
        PermissionError,
        FloatingPointError,
    ) as exc:
        # SceneError, TrajectoryFormatError, DiskFullError, LiveRunError, a refused dt ...
        # are ValueErrors with messages written for users; FloatingPointError is an
        # integration that blew up, whose message says to lower dt
        return _fail(exc)
    except OSError as exc:  # the file system refused (read-only, quota, a device node)
        name = getattr(exc, "filename", None) or args.resume or args.output
        return _fail(f"{name}: {exc.strerror or exc}")
    _report(target, result)
    return 0


def _is_live(path: pathlib.Path) -> bool:
    from granflow.h5md import is_live

    return is_live(path)


def _accepts(func, name: str) -> bool:
    import inspect

    try:
        params = inspect.signature(func).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _default(func, name: str):
    import inspect

    try:
        return inspect.signature(func).parameters[name].default
    except (TypeError, ValueError, KeyError):
        return "?"


def _stored_duration(path: pathlib.Path) -> float:
    """The duration a run was started with (``/parameters`` attribute ``duration``)."""
    from granflow.h5md import read_parameters

    value = read_parameters(path, granflow_only=True).get("duration")
    if value is None:
        raise UserError(
            f"{path} does not record the duration it was started with; say how long the "
            "whole run should be: --resume {path} --duration SECONDS".replace("{path}", str(path))
        )
    return float(value)


def _fail(exc: BaseException) -> int:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    print(f"granflow simulate: error: {msg}", file=sys.stderr)
    return 2


def _report(path: pathlib.Path, result) -> None:
    """Print where the trajectory went, with its size in frames."""
    from granflow.errors import TrajectoryFormatError
    from granflow.h5md import n_frames

    try:
        frames = n_frames(path)
    except (TrajectoryFormatError, FileNotFoundError, OSError):
        frames = None
    if getattr(result, "steps_run", None) == 0:
        t = getattr(result, "steps", 0) * getattr(result, "dt", float("nan"))
        print(
            f"nothing to run: {path} is already at t = {t:g} s (step {result.steps}); give a "
            "longer --duration (the total simulated time) to continue it"
        )
        return
    size = path.stat().st_size / 1e6 if path.is_file() else float("nan")
    extra = f"{frames} snapshots, " if frames is not None else ""
    print(f"wrote {path.resolve()} ({extra}{size:.1f} MB)")
