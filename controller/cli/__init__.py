"""The ``fovcam`` command line: one sub-command per module, each registered below.

Each entry names a module with ``add_parser(subparsers)``; the module is imported only when its
sub-command line is built, and heavy imports (torch, proxsuite) stay inside the handlers.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# each module defines add_parser(subparsers), which sets `func` on its parser
SUBCOMMANDS: list[str] = [
    "controller.cli.experiment",
    "controller.cli.study",
    "controller.cli.controller",
    "controller.cli.runs",
    "controller.cli.foxglove",
    "controller.cli.router",
    "controller.cli.health",
    "controller.cli.bus",
    "server.cli",
    "server.up",
    "controller.cli.tracker",
    "controller.cli.rig",
    "controller.cli.twin",
    "controller.cli.calibrate",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fovcam",
        description="fovcam: keep a drill tip inside a robot-held microscope camera's field of view.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS:
        importlib.import_module(module).add_parser(sub)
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
