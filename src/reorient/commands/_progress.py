"""Progress lines for long work: shown on a terminal (stderr), silent otherwise."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO


class ProgressLine:
    """A single self-overwriting status line on ``stream`` when it is a terminal."""

    def __init__(self, stream: TextIO | None = None, min_interval: float = 0.1) -> None:
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = min_interval
        self.started = time.perf_counter()
        self._last = 0.0
        self._width = 0

    def update(self, text: str, force: bool = False) -> None:
        """Show ``text`` (at most every ``min_interval`` seconds unless ``force``)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval:
            return
        self._last = now
        line = f"{text}  [{now - self.started:6.1f} s]"
        self.stream.write("\r" + line.ljust(self._width))
        self.stream.flush()
        self._width = len(line)

    def close(self) -> None:
        """End the line so that later output starts on a fresh line."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()


def bar(done: int, total: int, width: int = 24) -> str:
    """A text progress bar ``[#####-----] done/total``."""
    filled = int(width * done / total) if total else width
    return f"[{'#' * filled}{'-' * (width - filled)}] {done}/{total}"


def with_compile_notice(work: Callable[[], object], stream: TextIO | None = None) -> None:
    """Run ``work`` (compiling CONNECT's kernels); say so if it takes more than a second.

    On the first run after installing, numba compiles the kernels (about 30 s); later runs
    load them from its cache. An exception in ``work`` is raised here.
    """
    out = stream or sys.stderr
    errors: list[BaseException] = []

    def target() -> None:
        try:
            work()
        except BaseException as exc:  # re-raised in the calling thread
            errors.append(exc)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(1.0)
    if thread.is_alive():
        out.write("compiling CONNECT's kernels (once after installing, about 30 s) ...\n")
        out.flush()
        thread.join()
    if errors:
        raise errors[0]
