"""``granflow report``: the command line of :func:`granflow.report.report`.

Errors the user can fix (a missing file, a bad option, a folder that refuses writes) are
one line on stderr and exit status 2; the traceback is kept for granflow's own bugs.
"""

from __future__ import annotations

import argparse
import sys

from ._report import report

__all__ = ["add_parser"]

DESCRIPTION = (
    "``granflow report``: the reference study's figure set for one run or a sweep, as HTML."
)


def _command(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    source = args.runs[0] if len(args.runs) == 1 else args.runs
    first = args.first_frame
    if first != "auto":
        try:
            first = int(first)
        except ValueError:
            print(
                f"granflow report: error: --first-frame {first!r}: expected 'auto' or a "
                "frame index (an integer)",
                file=sys.stderr,
            )
            return 2
    try:
        rep = report(
            source,
            args.output,
            bin_size=args.bin_size,
            window=args.window,
            first_frame=first,
            progress=not args.quiet,
        )
    except (FileNotFoundError, ValueError, KeyError, OSError) as exc:
        text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
        print(
            f"granflow report: error: {text.strip().splitlines()[0] if text.strip() else type(exc).__name__}",
            file=sys.stderr,
        )
        return 2
    print(f"{len(rep.written)} figures, {len(rep.notes)} notes")
    print(rep.index)
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow report RUN.h5 [RUN.h5 ... | FOLDER] [-o DIR]``."""
    parser = subparsers.add_parser(
        "report",
        help="write the reference's figure set of a run or sweep as PNG + index.html",
        description=DESCRIPTION,
    )
    parser.add_argument("runs", nargs="+", help="run file(s) (.h5) or a sweep folder")
    parser.add_argument(
        "-o", "--output", default=None, help="output folder (default: <run>_report beside the run)"
    )
    parser.add_argument(
        "--bin-size", type=float, default=2.5, help="bin edge in bead diameters (default 2.5)"
    )
    parser.add_argument(
        "--window", type=int, default=10, help="snapshots pooled per window (default 10)"
    )
    parser.add_argument(
        "--first-frame",
        default="auto",
        help="first snapshot to analyse: 'auto' (default, the steady state "
        "granflow.features.steady_state detects) or a frame index",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no per-figure lines")
    parser.set_defaults(func=_command)
