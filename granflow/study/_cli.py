"""``granflow study accuracy`` and ``granflow study physics`` from the command line."""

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


def _physics_command(args: argparse.Namespace) -> int:
    from ._accuracy import StudyError
    from ._physics import physics
    from ._table import format_physics_table

    try:
        ds = physics(
            args.output,
            models=args.models,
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
        print(f"granflow study physics: error: {exc}")
        return 1
    print(format_physics_table(ds))
    return 0


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _common(p, *, settle: float, duration: float) -> None:
    """The options the two studies share."""
    p.add_argument("--rpm", type=float, default=35.0, help="drum speed (default 35)")
    p.add_argument("--fill", type=float, default=0.4, help="fill fraction (default 0.4)")
    p.add_argument(
        "--settle",
        type=float,
        default=settle,
        help=f"simulated s from the grid before averaging (default {settle})",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=duration,
        help=f"simulated s averaged over (default {duration})",
    )
    p.add_argument(
        "--frame-interval",
        type=float,
        default=0.02,
        help="s between frames, for every dt (default 0.02)",
    )
    p.add_argument(
        "--bin-size",
        type=float,
        default=None,
        help="bin edge in bead diameters (default 2.5 (D/d)/50)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of an existing dask scheduler (default: a LocalCluster)",
    )
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: CPUs)")
    p.add_argument("--threads", type=int, default=None, help="numba threads per run (default 1)")


def add_parser(subparsers) -> None:
    """Register ``granflow study accuracy|physics [options]``."""
    parser = subparsers.add_parser(
        "study",
        help="studies of the engine: accuracy and physics options vs cost",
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
    _common(acc, settle=1.0, duration=2.0)
    acc.add_argument("--plot", default=None, help="write the Pareto plot to this file (png, pdf)")
    acc.set_defaults(func=_accuracy_command)
    from ._models import MODELS

    phy = sub.add_parser(
        "physics",
        help="what each physics option (no-tension, friction) costs and changes",
        description="Run one cell of the accuracy atlas with each physics option "
        f"({', '.join(MODELS)}) on the same seeds, measure the atlas's outcomes, the "
        "bed's rotation and the cost, compare each with the reference model in units "
        "of the seed noise. Resumes in -o DIR.",
    )
    phy.add_argument("-o", "--output", default="physics", help="study folder (default physics/)")
    phy.add_argument(
        "--models",
        type=_names,
        default=list(MODELS),
        help=f"comma-separated, 'reference' among them (default {','.join(MODELS)})",
    )
    phy.add_argument("--tc", type=float, default=2e-4, help="contact duration in s (default 2e-4)")
    phy.add_argument("--dt-ratio", type=float, default=20.0, help="tc/dt (default 20)")
    phy.add_argument(
        "--seeds", type=_ints, default=[0, 1, 2], help="seeds, at least 2 (default 0,1,2)"
    )
    phy.add_argument(
        "--diameter-ratio",
        type=float,
        default=25.0,
        help="drum diameter / bead diameter, D/d (default 25: the 75 mm drum)",
    )
    _common(phy, settle=0.6, duration=2.4)
    phy.set_defaults(func=_physics_command)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
