"""``granflow bench NAME``: run the benchmark scripts of a source checkout's ``benchmarks/``.

Benchmarks measure speed and the speed-vs-accuracy trades; they are never timed tests.
Each script ``benchmarks/bench_<name>.py`` defines ``main(argv)`` and prints a table.

The scripts stay outside the package: they write reference-size files, compare with peer
codes and import the test suite's naive references, none of which belongs in a wheel. So
``granflow bench`` looks for the folder, in order, at ``--benchmarks-dir``, at
``$GRANFLOW_BENCHMARKS``, and beside the package (a source checkout installed with
``pip install -e .``), and otherwise says in one line how to get a checkout (exit 2).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import pathlib
import sys

#: environment variable naming a benchmarks/ folder
ENV = "GRANFLOW_BENCHMARKS"

# where a source checkout keeps benchmarks/: beside the granflow package folder
_CHECKOUT = pathlib.Path(__file__).resolve().parent.parent


class BenchmarksNotFound(FileNotFoundError):
    """No ``benchmarks/`` folder: granflow is installed from a wheel, not a checkout."""


def benchmarks_dir(path: str | os.PathLike | None = None) -> pathlib.Path:
    """The ``benchmarks/`` folder: ``path``, else ``$GRANFLOW_BENCHMARKS``, else the checkout's.

    Raises
    ------
    BenchmarksNotFound
        With the one-line message of ``granflow bench``: where it looked and how to get a
        source checkout.
    """
    if path is None and os.environ.get(ENV):
        path, origin = os.environ[ENV], f"${ENV}"
    else:
        origin = "--benchmarks-dir"
    if path is not None:
        folder = pathlib.Path(path)
        if not folder.is_dir():
            raise BenchmarksNotFound(
                f"granflow bench: {origin} {os.fspath(path)!r} is not a "
                "folder; point it at the benchmarks/ folder of a granflow "
                "source checkout"
            )
        return folder
    folder = _CHECKOUT / "benchmarks"
    if not folder.is_dir():
        raise BenchmarksNotFound(
            f"granflow bench needs a source checkout (no benchmarks/ beside {_CHECKOUT}, "
            "this granflow is installed without it): git clone the granflow repository, "
            "then `pip install -e .` and `make bench` in it, or pass --benchmarks-dir DIR "
            f"(or set {ENV}) to a checkout's benchmarks/ folder"
        )
    return folder


def available(folder: pathlib.Path) -> list[str]:
    """Names of the benchmarks in ``folder`` (``bench_<name>.py``)."""
    return sorted(p.stem.removeprefix("bench_") for p in folder.glob("bench_*.py"))


def run(name: str, argv: list[str], folder: pathlib.Path | None = None) -> int:
    """Run ``bench_<name>.py``'s ``main(argv)`` from ``folder``; its exit status."""
    folder = benchmarks_dir() if folder is None else folder
    path = folder / f"bench_{name}.py"
    if not path.is_file():
        raise SystemExit(
            f"no benchmark {name!r} in {folder}; available: {', '.join(available(folder))}"
        )
    spec = importlib.util.spec_from_file_location(f"granflow_bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return int(module.main(argv) or 0)


def _command(args: argparse.Namespace) -> int:
    try:
        folder = benchmarks_dir(args.benchmarks_dir)
    except BenchmarksNotFound as exc:
        print(exc, file=sys.stderr)
        return 2
    names = available(folder) if args.name == "all" else [args.name]
    status = 0
    for name in names:
        print(f"== granflow bench {name}", flush=True)
        status |= run(name, args.rest, folder)
    return status


def add_parser(subparsers) -> None:
    """Register ``granflow bench [--benchmarks-dir DIR] NAME [ARGS...]``."""
    parser = subparsers.add_parser(
        "bench",
        help="measure speed and speed-vs-accuracy trades (a source checkout's benchmarks/)",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument(
        "--benchmarks-dir",
        default=None,
        metavar="DIR",
        help=f"the benchmarks/ folder (default ${ENV}, else the one beside "
        "the package in a source checkout)",
    )
    parser.add_argument("name", help="benchmark name (dem, fields, peers, ...) or 'all'")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the benchmark")
    parser.set_defaults(func=_command)
