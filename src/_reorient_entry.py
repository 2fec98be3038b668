"""The ``reorient`` console script's entry point, kept outside the package on purpose.

Importing the package (``reorient/__init__.py``) and the CLI takes a few tens of
milliseconds during which Python's default SIGINT handler would turn a Ctrl-C into a
``KeyboardInterrupt`` traceback. This module is imported before the package: its first
statements install handlers that end the process with one line and the conventional exit
code (130 for SIGINT, 143 for SIGTERM). Nothing has been written yet at that point, so
there is nothing to clean up. :func:`reorient.cli.main` then installs its own handlers,
which remove temporary files and stop worker processes. A signal ignored by the caller
(``SIG_IGN``, e.g. SIGINT of a background job) stays ignored.

Library users never import this module, so ``import reorient`` changes no signal handler.
"""

import os  # already imported by Python's start-up: costs nothing
import sys

# ``signal`` imports ``enum`` and ``functools`` (milliseconds, interruptible); CPython's
# built-in ``_signal`` under it has the same functions and imports nothing.
try:
    import _signal as signals
except ImportError:  # pragma: no cover - another Python implementation
    import signal as signals  # type: ignore[no-redef]


def _leave(signum: int, frame: object) -> None:
    word, code = (b"interrupted", 130) if signum == signals.SIGINT else (b"terminated", 143)
    try:
        os.write(2, b"reorient: " + word + b"\n")
    finally:
        os._exit(code)



def _in_spawned_worker() -> bool:
    """A worker process multiprocessing spawned imports the console script (and so this
    module) as ``__mp_main__``; its parent stops it with SIGTERM, which must stay silent."""
    process = sys.modules.get("multiprocessing.process")  # only there in such a worker
    current = getattr(process, "_current_process", None)
    return bool(getattr(current, "_inheriting", False))  # set while it imports the main module


if not _in_spawned_worker():
    for _number in (signals.SIGINT, signals.SIGTERM):
        if signals.getsignal(_number) is not signals.SIG_IGN:
            signals.signal(_number, _leave)


def main() -> int:
    """Run the command line (:func:`reorient.cli.main`); returns the exit code."""
    from reorient.cli import main as cli_main

    return cli_main()
