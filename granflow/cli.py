"""The ``granflow`` command: ``simulate``, ``demo``, ``report``, ``sweep``, ``study``, ``bench``, ``convert``.

Each subcommand lives beside the code it drives, in a module with an
``add_parser(subparsers)`` function that registers it and sets ``func``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> module defining add_parser(subparsers)
_COMMANDS = {
    "simulate": "granflow.dem._cli",
    "demo": "granflow._demo",
    "report": "granflow.report",
    "sweep": "granflow.sweep",
    "bench": "granflow._bench",
    "convert": "granflow.readers._convert_cli",
    "study": "granflow.study",
}


def build_parser() -> argparse.ArgumentParser:
    from granflow import __version__

    parser = argparse.ArgumentParser(
        prog="granflow",
        description="Dense granular flow in a rotating drum: simulate, analyse, report.",
    )
    parser.add_argument("--version", action="version", version=f"granflow {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in _COMMANDS.values():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue  # a command whose module is not in this build
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
