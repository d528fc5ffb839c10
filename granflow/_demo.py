"""``granflow demo`` (``make demo``): simulate the default drum end to end and report it.

The demo runs the built-in scaled drum of :meth:`granflow.Scene.drum` (150 mm diameter,
24 mm periodic length, 3 mm glass beads, 40 % fill, ~7300 beads, 35 rpm) from a grid of
beads with random velocities, writes ``DIR/run.h5``, then the report of its flowing part
(``DIR/report/index.html``), and prints both paths.

:func:`example_run` is the same machinery for the documentation's gallery: a small run
simulated once and cached (``GRANFLOW_EXAMPLE_CACHE``, default ``~/.cache/granflow``), so
that every example and every docs build reuses it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pathlib
import time as _time

__all__ = ["DEMO", "EXAMPLES", "demo", "example_run", "add_parser"]

#: the demo: the default scene (~7300 beads); 0.8 s simulated (2.9e9 particle-steps at the
#: default dt of 2 us), frames every 8 ms, the report from 0.4 s (5 windows of 10 frames)
DEMO = {"scene": {}, "duration": 0.8, "snapshot_every": 4000, "settle": 0.4}

#: small runs of the gallery: name -> Scene.drum arguments, duration (s), snapshot_every,
#: settle (s, the transient the examples skip)
EXAMPLES: dict[str, dict] = {
    "drum": {"scene": {"rpm": 35, "drum_diameter": 0.075, "drum_length": 0.012, "fill": 0.4,
                       "seed": 0},
             "duration": 1.2, "snapshot_every": 5000, "settle": 0.6},
}


def _cache_dir() -> pathlib.Path:
    env = os.environ.get("GRANFLOW_EXAMPLE_CACHE")
    return pathlib.Path(env) if env else pathlib.Path.home() / ".cache" / "granflow"


def _run(scene_kwargs: dict, path: pathlib.Path, duration: float, snapshot_every: int,
         threads: int | None, progress: bool):
    import granflow as gf
    from granflow.sweep import run_complete

    path.parent.mkdir(parents=True, exist_ok=True)
    if run_complete(path, duration):
        return path
    if path.exists():
        try:
            gf.simulate(None, path, duration=duration, resume=True, progress=progress,
                        threads=threads)
            return path
        except Exception:  # noqa: BLE001 - no checkpoint yet: start again below
            pass
    scene = gf.Scene.drum(**scene_kwargs)
    gf.simulate(scene, path, duration=duration, snapshot_every=snapshot_every,
                progress=progress, threads=threads, overwrite=True)
    return path


def example_run(name: str = "drum", *, progress: bool = False) -> pathlib.Path:
    """The path of a small cached run for the examples, simulated on first use.

    Parameters
    ----------
    name : str
        A key of :data:`EXAMPLES` (``"drum"``: a 75 mm drum, 12 mm long, of ~900 beads of
        3 mm at 35 rpm; 1.2 s simulated, frames every 10 ms, steady after ~0.6 s).
    progress : bool
        Show the simulation's progress bar.

    Returns
    -------
    pathlib.Path
        The run file in the cache folder (``GRANFLOW_EXAMPLE_CACHE``); its name holds a
        hash of the parameters, so a changed preset is simulated anew. A killed
        simulation is resumed on the next call.
    """
    if name not in EXAMPLES:
        raise KeyError(f"unknown example run {name!r}; expected one of {sorted(EXAMPLES)}")
    spec = EXAMPLES[name]
    key = hashlib.sha1(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:10]
    path = _cache_dir() / f"{name}-{key}.h5"
    return _run(spec["scene"], path, spec["duration"], spec["snapshot_every"], None, progress)


def settle_frame(path: str | os.PathLike, settle: float) -> int:
    """Index of the first frame at or after ``settle`` seconds of a run."""
    import h5py
    import numpy as np

    with h5py.File(path, "r") as f:
        n = f["particles/beads/position/step"].shape[0]
        t = f["particles/beads/position/time"][:n]
    return int(min(np.searchsorted(t, settle - 1e-12), max(n - 1, 0)))


def demo(out_dir: str | os.PathLike = "demo", *, duration: float | None = None,
         settle: float | None = None, threads: int | None = None, progress: bool = True,
         scene: dict | None = None, snapshot_every: int | None = None,
         overwrite: bool = False):
    """Simulate the default drum, write its report, return (run path, index.html path).

    Parameters
    ----------
    out_dir : path
        Folder for ``run.h5`` and ``report/``.
    duration : float, optional
        Simulated seconds (default :data:`DEMO` ``duration``, 0.8 s).
    settle : float, optional
        Seconds of the settling transient left out of the report (default 0.4 s).
    threads : int, optional
        numba threads (default: all).
    progress : bool
        Progress bar and per-figure lines.
    scene : dict, optional
        :meth:`granflow.Scene.drum` arguments (default: its defaults, the scaled drum).
    snapshot_every : int, optional
        Steps between frames (default 4000, 8 ms at the default time step).
    overwrite : bool
        Simulate anew even when ``DIR/run.h5`` exists. By default a finished run there is
        reused and a partial one (an interrupted demo) is resumed.
    """
    from granflow.report import report

    out = pathlib.Path(out_dir)
    duration = DEMO["duration"] if duration is None else float(duration)
    settle = DEMO["settle"] if settle is None else float(settle)
    if not 0 <= settle < duration:
        raise ValueError(f"settle ({settle} s) must be in [0, duration = {duration} s): the "
                         "report needs frames after the settling transient")
    t0 = _time.perf_counter()
    if overwrite and (out / "run.h5").exists():
        (out / "run.h5").unlink()
    run = _run(dict(DEMO["scene"] if scene is None else scene), out / "run.h5", duration,
               snapshot_every or DEMO["snapshot_every"], threads, progress)
    t1 = _time.perf_counter()
    rep = report(run, out / "report", first_frame=settle_frame(run, settle), progress=progress)
    t2 = _time.perf_counter()
    if progress:
        print(f"simulation {t1 - t0:.1f} s, report {t2 - t1:.1f} s "
              f"({len(rep.written)} figures, {len(rep.notes)} notes)")
    return run, rep.index


def _command(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    run, index = demo(args.output, duration=args.duration, settle=args.settle,
                      threads=args.threads, progress=not args.quiet, overwrite=args.overwrite)
    print(run.resolve())
    print(index.resolve())
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow demo [-o DIR] [--duration S] [--settle S] [--threads N]``."""
    parser = subparsers.add_parser(
        "demo", help="simulate the default drum, write run.h5 and its report",
        description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default="demo", help="output folder (default demo/)")
    parser.add_argument("--duration", type=float, default=None,
                        help=f"simulated seconds (default {DEMO['duration']})")
    parser.add_argument("--settle", type=float, default=None,
                        help=f"settling seconds left out of the report (default {DEMO['settle']})")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default all)")
    parser.add_argument("--overwrite", action="store_true",
                        help="simulate anew (default: reuse DIR/run.h5, resume it if partial)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    parser.set_defaults(func=_command)
