"""The ``reorient`` command line: a thin dispatcher over :mod:`reorient.commands`.

Each subcommand lives in its own module ``reorient.commands.<name>`` that defines
``register(subparsers)``; the parser it adds sets ``func(args) -> int``.
A :class:`~reorient.errors.ReorientError` (bad input) becomes one line on stderr
and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from reorient import __version__
from reorient.errors import ReorientError

#: Subcommand modules, in the order ``reorient --help`` lists them.
COMMANDS = (
    "run",
    "sample",
    "grasp",
    "plan",
    "validate",
    "bench",
    "reach",
    "robustness",
    "sweep",
    "report",
    "simulate",
    "video",
    "export",
    "view",
)

EXIT_BAD_INPUT = 2


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every available subcommand registered."""
    parser = OneLineParser(prog="reorient", description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--version", action="version", version=f"reorient {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"reorient.commands.{name}")
        except ModuleNotFoundError as exc:  # a subcommand not written yet
            if exc.name == f"reorient.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.func(args))
    except ReorientError as exc:
        print(f"reorient {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"reorient {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
