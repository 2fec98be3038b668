"""The package's one exception base class.

Every error a user can cause (a bad argument, a malformed file, an invalid
rotation) is raised as a :class:`ReorientError` whose message names the bad
value and what was expected. The CLI turns it into one line on stderr and
exit code 2.
"""

from __future__ import annotations


class ReorientError(ValueError):
    """Invalid input to reorient: the message names the problem."""


class ModelError(ReorientError):
    """A missing, unreadable or malformed model file."""


class PlanFileError(ReorientError):
    """A missing, truncated, malformed or wrong-version plan file."""


class Terminated(BaseException):  # noqa: N818 - named after the signal, like KeyboardInterrupt
    """SIGTERM, raised in the main thread so that context managers unwind (the CLI exits 143).

    A :class:`BaseException`, like :class:`KeyboardInterrupt`: ``except Exception`` does
    not swallow it; temporary files and folders are removed and worker pools stopped.
    """
