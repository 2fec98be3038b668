"""The ``reorient`` command line: a thin dispatcher over :mod:`reorient.commands`.

Each subcommand lives in its own module ``reorient.commands.<name>`` that defines
``register(subparsers)``; the parser it adds sets ``func(args) -> int``.
A :class:`~reorient.errors.ReorientError` (bad input) becomes one line on stderr
and exit code 2, never a traceback. Interrupts, from the first instruction on:

* SIGINT (Ctrl-C): one line ``reorient ...: interrupted``, exit 130;
* SIGTERM: raised as :class:`~reorient.errors.Terminated` so that temporary files and
  folders are removed and worker processes stopped; one line, exit 143;
* a closed stdout (``reorient ... | head``): exit 141 quietly.

This module imports nothing heavy at its top: :func:`main` installs the signal handlers
before the subcommands (numpy, MuJoCo, matplotlib) are imported. MuJoCo's warnings are
caught (:mod:`reorient.mujoco_log`): nothing is written to ``MUJOCO_LOG.TXT``, and they
are summed up in one line on stderr.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    import argparse
    from types import FrameType

#: Subcommand modules, in the order ``reorient --help`` lists them.
COMMANDS = (
    "run",
    "sample",
    "hands",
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
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141
EXIT_TERMINATED = 143


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    from reorient.errors import Terminated

    raise Terminated(signum)


def _one_line_parser_class() -> type[argparse.ArgumentParser]:
    import argparse

    class OneLineParser(argparse.ArgumentParser):
        """An argument parser whose errors are one line on stderr and exit code 2."""

        def error(self, message: str) -> NoReturn:
            self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")

    return OneLineParser


def __getattr__(name: str) -> Any:
    if name == "OneLineParser":
        return _one_line_parser_class()
    raise AttributeError(name)


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every available subcommand registered."""
    import importlib

    from reorient import __version__

    parser_class = _one_line_parser_class()
    parser = parser_class(prog="reorient", description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--version", action="version", version=f"reorient {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=parser_class)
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


def _say(line: str) -> None:
    try:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    in_main_thread = _in_main_thread()
    previous = None
    if in_main_thread:  # first thing: no traceback for an interrupt during the imports
        previous = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
        if previous[0] is not signal.SIG_IGN:  # e.g. a background job keeps ignoring Ctrl-C
            signal.signal(signal.SIGINT, signal.default_int_handler)
        if previous[1] is not signal.SIG_IGN:
            signal.signal(signal.SIGTERM, _raise_terminated)
    name = "reorient"
    try:
        from reorient.errors import ReorientError, Terminated

        try:
            # Compiled modules (MuJoCo's bindings) turn an interrupt during their import into
            # an ImportError: hold SIGINT and SIGTERM back until the imports are done.
            held = _hold_signals(in_main_thread)
            try:
                parser = build_parser()
                from reorient import mujoco_log

                mujoco_log.install()
                mujoco_log.take()
            finally:
                _release_signals(held)
            args = parser.parse_args(argv)
            name = f"reorient {args.command}"
            try:
                code = int(args.func(args))
            finally:
                note = mujoco_log.summary()
            if note is not None:
                _say(f"{name}: note: {note}")
            return code
        except ReorientError as exc:
            _say(f"{name}: error: {exc}")
            return EXIT_BAD_INPUT
        except Terminated:
            _say(f"{name}: terminated")
            return EXIT_TERMINATED
    except KeyboardInterrupt:
        _say(f"{name}: interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous[0])
            signal.signal(signal.SIGTERM, previous[1])


def _hold_signals(active: bool) -> Any:
    if not active or not hasattr(signal, "pthread_sigmask"):
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def _release_signals(previous: Any) -> None:
    if previous is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _quiet_stdout() -> None:
    """After a closed pipe, point stdout at /dev/null so that Python's exit flush is silent."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
