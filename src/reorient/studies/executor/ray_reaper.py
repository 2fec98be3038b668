"""Stop the processes of a Ray instance this tool started, however the tool ends.

``ray.shutdown()`` stops a local instance's processes when the driver ends normally (an
error, SIGINT, SIGTERM). A driver killed with SIGKILL runs no code at all: Ray's GCS server
and raylet die with it, but their agents (``ray::DashboardAgent``, ``ray::RuntimeEnvAgent``)
and idle workers live on for a minute or more, until they notice. So the Ray backend starts
this small process beside a local instance (``python -m reorient.studies.executor.ray_reaper
DRIVER_PID [EXCLUDED_PID ...]``, in its own session). It reads nothing from its stdin, a
pipe whose other end only the driver holds: the end of the input means the driver is gone
or done. Until then it notes, once a second, the driver's descendants (by PID and start
time, so that a reused PID is never mistaken for one of them), less the excluded ones
(those that existed before ``ray.init``), and says ``r`` on its stdout after the first
look; then it stops the ones still alive (SIGTERM, and SIGKILL after :data:`GRACE_S`) and
exits. Linux only (it reads ``/proc``); elsewhere it only
waits.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

#: Seconds between two looks at the driver's descendants.
SCAN_S = 1.0
#: Seconds a process gets after SIGTERM before SIGKILL.
GRACE_S = 3.0


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent PID, start time) of a live, non-zombie process, or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[-1].split()
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """Every live descendant of process ``root``: ``{pid: start time}`` (empty without /proc)."""
    children: dict[int, list[tuple[int, int]]] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return {}
    for name in entries:
        if not name.isdigit():
            continue
        info = _stat(int(name))
        if info is not None:
            children.setdefault(info[0], []).append((int(name), info[1]))
    found: dict[int, int] = {}
    todo = [root]
    while todo:
        for pid, started in children.get(todo.pop(), []):
            if pid not in found:
                found[pid] = started
                todo.append(pid)
    return found


def _alive(pid: int, started: int) -> bool:
    info = _stat(pid)
    return info is not None and info[1] == started


def stop(processes: dict[int, int], grace_s: float = GRACE_S) -> None:
    """SIGTERM every process still alive (same PID, same start time), SIGKILL after ``grace_s``."""
    for pid, started in processes.items():
        if _alive(pid, started):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        if not any(_alive(p, s) for p, s in processes.items()):
            return
        time.sleep(0.05)
    for pid, started in processes.items():
        if _alive(pid, started):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def main(argv: Sequence[str]) -> int:
    """Watch the driver ``argv[0]`` until stdin ends, then stop its (new) descendants."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver's to handle
    driver = int(argv[0])
    excluded = {int(p) for p in argv[1:]} | {os.getpid()}
    known: dict[int, int] = {}
    first = True
    while True:
        for pid, started in descendants(driver).items():
            if pid not in excluded:
                known.setdefault(pid, started)
        if first:  # the driver waits for this: what it started so far is known
            with contextlib.suppress(OSError):
                os.write(sys.stdout.fileno(), b"r")
                os.close(sys.stdout.fileno())
            first = False
        try:
            readable, _, _ = select.select([sys.stdin.fileno()], [], [], SCAN_S)
            if readable and not os.read(sys.stdin.fileno(), 4096):
                break
        except OSError:
            break
    stop(known)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
