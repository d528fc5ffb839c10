"""``granflow bench NAME``: run the benchmark scripts of ``benchmarks/``.

Benchmarks measure speed and the speed-vs-accuracy trades; they are never timed tests.
Each script ``benchmarks/bench_<name>.py`` defines ``main(argv)`` and prints a table.
"""

from __future__ import annotations

import argparse
import importlib.util
import pathlib


def benchmarks_dir() -> pathlib.Path:
    """The ``benchmarks/`` folder of the source tree granflow is installed from."""
    here = pathlib.Path(__file__).resolve().parent.parent / "benchmarks"
    if not here.is_dir():
        raise FileNotFoundError(
            f"benchmarks folder not found at {here}: benchmarks run from a source checkout "
            "installed with `pip install -e .` (as `make bench` does)"
        )
    return here


def available() -> list[str]:
    return sorted(p.stem.removeprefix("bench_") for p in benchmarks_dir().glob("bench_*.py"))


def run(name: str, argv: list[str]) -> int:
    path = benchmarks_dir() / f"bench_{name}.py"
    if not path.is_file():
        raise SystemExit(f"no benchmark {name!r}; available: {', '.join(available())}")
    spec = importlib.util.spec_from_file_location(f"granflow_bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return int(module.main(argv) or 0)


def _command(args: argparse.Namespace) -> int:
    names = available() if args.name == "all" else [args.name]
    status = 0
    for name in names:
        print(f"== granflow bench {name}", flush=True)
        status |= run(name, args.rest)
    return status


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench", help="measure speed and speed-vs-accuracy trades (benchmarks/)"
    )
    parser.add_argument("name", help="benchmark name (dem, fields, peers, ...) or 'all'")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the benchmark")
    parser.set_defaults(func=_command)
