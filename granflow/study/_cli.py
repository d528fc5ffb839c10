"""``granflow study accuracy``: the speed-accuracy matrix from the command line."""

from __future__ import annotations

import argparse

__all__ = ["add_parser"]


def _floats(text: str) -> list[float]:
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers") from None


def _ints(text: str) -> list[int]:
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers") from None


def _accuracy_command(args: argparse.Namespace) -> int:
    from ._accuracy import StudyError, accuracy
    from ._table import format_table

    try:
        ds = accuracy(
            args.output,
            tc=args.tc,
            dt_ratio=args.dt_ratio,
            seeds=args.seeds,
            diameter_ratio=args.diameter_ratio,
            rpm=args.rpm,
            fill=args.fill,
            settle=args.settle,
            duration=args.duration,
            frame_interval=args.frame_interval,
            bin_size=args.bin_size,
            scheduler=args.scheduler,
            workers=args.workers,
            threads=args.threads,
        )
    except StudyError as exc:
        print(f"granflow study accuracy: error: {exc}")
        return 1
    print(format_table(ds))
    if args.plot:
        from ._plot import plot_pareto

        fig = plot_pareto(ds)
        fig.savefig(args.plot, dpi=120)
        print(f"Pareto plot: {args.plot}")
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow study accuracy [options]``."""
    parser = subparsers.add_parser(
        "study",
        help="studies of the engine: accuracy vs cost",
        description="Studies of granflow's own engine.",
    )
    sub = parser.add_subparsers(dest="study", metavar="STUDY")
    acc = sub.add_parser(
        "accuracy",
        help="what tc, dt and D/d do to the published answers",
        description="Run the tc x dt x seed (x D/d) matrix on the drum, "
        "measure outcomes and cost, compare with the reference "
        "cell in units of the seed noise. Resumes in -o DIR.",
    )
    acc.add_argument("-o", "--output", default="accuracy", help="study folder (default accuracy/)")
    acc.add_argument(
        "--tc",
        type=_floats,
        default=[1e-4, 2e-4, 4e-4, 8e-4],
        help="contact durations in s (default 1e-4,2e-4,4e-4,8e-4)",
    )
    acc.add_argument(
        "--dt-ratio", type=_floats, default=[20, 50], help="time steps as tc/dt (default 20,50)"
    )
    acc.add_argument("--seeds", type=_ints, default=[0, 1], help="seeds, at least 2 (default 0,1)")
    acc.add_argument(
        "--diameter-ratio",
        type=_floats,
        default=[50],
        help="drum diameter / bead diameter, D/d (default 50: the 150 mm drum)",
    )
    acc.add_argument("--rpm", type=float, default=35.0, help="drum speed (default 35)")
    acc.add_argument("--fill", type=float, default=0.4, help="fill fraction (default 0.4)")
    acc.add_argument(
        "--settle",
        type=float,
        default=1.0,
        help="simulated s from the grid before averaging (default 1.0)",
    )
    acc.add_argument(
        "--duration", type=float, default=2.0, help="simulated s averaged over (default 2.0)"
    )
    acc.add_argument(
        "--frame-interval",
        type=float,
        default=0.02,
        help="s between frames, for every dt (default 0.02)",
    )
    acc.add_argument(
        "--bin-size",
        type=float,
        default=None,
        help="bin edge in bead diameters (default 2.5 (D/d)/50)",
    )
    acc.add_argument(
        "--scheduler",
        default=None,
        help="address of an existing dask scheduler (default: a LocalCluster)",
    )
    acc.add_argument(
        "--workers", type=int, default=None, help="LocalCluster workers (default: CPUs)"
    )
    acc.add_argument("--threads", type=int, default=None, help="numba threads per run (default 1)")
    acc.add_argument("--plot", default=None, help="write the Pareto plot to this file (png, pdf)")
    acc.set_defaults(func=_accuracy_command)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
