"""Where and how the executor runs its tasks: :class:`ExecutorOptions`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from reorient.errors import ReorientError

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class ExecutorOptions:
    """Where and how :func:`execute` runs its tasks.

    Attributes:
        backend: ``"local"`` (processes of this machine) or ``"ray"``.
        address: Ray only: None starts a local Ray instance with ``jobs`` CPUs; ``"auto"``
            joins the cluster started on this machine by ``ray start --head``;
            ``"HOST:PORT"`` a cluster's head (GCS address); ``"ray://HOST:PORT"`` Ray Client.
        task_timeout: seconds one attempt of a task may take (None: no limit); counted from
            the moment a ready worker (its ``prepare`` done: the model built) receives the
            task.
        retries: further attempts after a timeout or a dead worker (0: none); also the
            fresh workers a worker slot gets when its worker dies or fails while starting.
        results_path: the JSON-lines file every finished task is appended to (None: none).
        resume: reuse the finished tasks of ``results_path`` instead of starting a new file.
        run_name: what the run is (``"reach"``, ``"sweep NAME"``), written into the results
            file; a file or a row of another run is refused (default: the task function's
            qualified name, without its module).
    """

    backend: str = "local"
    address: str | None = None
    task_timeout: float | None = None
    retries: int = 2
    results_path: Path | None = None
    resume: bool = False
    run_name: str = ""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ReorientError(
                f"unknown backend {self.backend!r}; choose one of {', '.join(BACKENDS)}"
            )
        if self.address is not None and self.backend != "ray":
            raise ReorientError(f"an address ({self.address!r}) needs the ray backend")
        if self.address is not None:
            check_ray_address(self.address)
        if self.task_timeout is not None and not (
            math.isfinite(self.task_timeout) and self.task_timeout > 0
        ):
            raise ReorientError(f"task timeout must be > 0 s, got {self.task_timeout!r}")
        if self.retries < 0:
            raise ReorientError(f"retries must be >= 0, got {self.retries}")
        if self.resume and self.results_path is None:
            raise ReorientError("resume needs a results file (--results FILE.jsonl)")


def check_ray_address(address: str) -> str:
    """Accept ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``; else a one-line ReorientError."""
    if address == "auto":
        return address
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ReorientError(
            f"Ray address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT"
        )
    return address


