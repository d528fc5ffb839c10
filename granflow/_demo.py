"""``granflow demo`` (``make demo``): simulate the default drum end to end and report it.

The demo runs the built-in scaled drum of :meth:`granflow.Scene.drum` (150 mm diameter,
24 mm periodic length, 3 mm glass beads, 40 % fill, ~7300 beads, 35 rpm) from a grid of
beads with random velocities, writes ``DIR/run.h5``, then the report of its flowing part
(``DIR/report/index.html``), and prints both paths.

It simulates, reuses and resumes its run with the machinery of the gallery's example runs,
:func:`granflow.data.simulate_cached`, and leaves out the frames before ``settle`` with
:func:`granflow.data.steady_frame`.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import time as _time

__all__ = ["DEMO", "demo", "add_parser"]

#: the demo: the default scene (~7300 beads); 0.8 s simulated (2.9e9 particle-steps at the
#: default dt of 2 us), frames every 8 ms, the report from 0.4 s (5 windows of 10 frames)
DEMO = {"scene": {}, "duration": 0.8, "snapshot_every": 4000, "settle": 0.4}


def demo(
    out_dir: str | os.PathLike = "demo",
    *,
    duration: float | None = None,
    settle: float | None = None,
    threads: int | None = None,
    progress: bool = True,
    scene: dict | None = None,
    snapshot_every: int | None = None,
    overwrite: bool = False,
):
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
    from granflow.data import simulate_cached, steady_frame
    from granflow.report import report

    out = pathlib.Path(out_dir)
    duration = DEMO["duration"] if duration is None else float(duration)
    settle = DEMO["settle"] if settle is None else float(settle)
    if not 0 <= settle < duration:
        raise ValueError(
            f"settle ({settle} s) must be in [0, duration = {duration} s): the "
            "report needs frames after the settling transient"
        )
    t0 = _time.perf_counter()
    if overwrite and (out / "run.h5").exists():
        (out / "run.h5").unlink()
    run = simulate_cached(
        dict(DEMO["scene"] if scene is None else scene),
        out / "run.h5",
        duration,
        snapshot_every or DEMO["snapshot_every"],
        threads=threads,
        progress=progress,
    )
    t1 = _time.perf_counter()
    rep = report(run, out / "report", first_frame=steady_frame(run, settle), progress=progress)
    t2 = _time.perf_counter()
    if progress:
        print(
            f"simulation {t1 - t0:.1f} s, report {t2 - t1:.1f} s "
            f"({len(rep.written)} figures, {len(rep.notes)} notes)"
        )
    return run, rep.index


def _command(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    run, index = demo(
        args.output,
        duration=args.duration,
        settle=args.settle,
        threads=args.threads,
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    print(run.resolve())
    print(index.resolve())
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow demo [-o DIR] [--duration S] [--settle S] [--threads N]``."""
    parser = subparsers.add_parser(
        "demo",
        help="simulate the default drum, write run.h5 and its report",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("-o", "--output", default="demo", help="output folder (default demo/)")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help=f"simulated seconds (default {DEMO['duration']})",
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=None,
        help=f"settling seconds left out of the report (default {DEMO['settle']})",
    )
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default all)")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="simulate anew (default: reuse DIR/run.h5, resume it if partial)",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    parser.set_defaults(func=_command)
