"""Running many independent tasks (one plan, one simulation) on one or more processes.

The one interface that ``bench``, ``reach`` and ``robustness`` send their work through:
:func:`run_tasks` calls a module-level function on each item and returns the results in the
order of the items, whatever order they finish in. With ``jobs == 1`` everything runs in this
process; with ``jobs > 1`` in that many spawned worker processes. Results never depend on the
number of processes: every task carries its own seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: ``progress(done, total)``, called after every finished task.
Progress = Callable[[int, int], None]


def run_tasks(
    func: Callable[[T], R],
    items: Sequence[T],
    jobs: int = 1,
    progress: Progress | None = None,
) -> list[R]:
    """``[func(item) for item in items]``, on ``jobs`` processes.

    Args:
        func: a module-level (picklable) function of one argument.
        items: the tasks' arguments (picklable).
        jobs: number of processes; 1 runs in this process.
        progress: called as ``progress(done, total)`` after each finished task.

    Returns:
        The results, in the order of ``items``.
    """
    total = len(items)
    results: list[R | None] = [None] * total
    if jobs <= 1 or total <= 1:
        for i, item in enumerate(items):
            results[i] = func(item)
            if progress:
                progress(i + 1, total)
        return results  # type: ignore[return-value]
    with ProcessPoolExecutor(max_workers=min(jobs, total), mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(func, item): i for i, item in enumerate(items)}
        for done, future in enumerate(as_completed(futures), start=1):
            results[futures[future]] = future.result()
            if progress:
                progress(done, total)
    return results  # type: ignore[return-value]
