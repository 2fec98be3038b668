"""The executor's local backend: order, faults, retries, the results file, resume, cleanup.

Real worker processes throughout (spawned, as in production); the task functions are in
``executor_tasks`` so that the workers import them by name.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from executor_tasks import CountingTask, calls, task
from reorient.errors import ReorientError
from reorient.studies.executor import (
    ExecutorOptions,
    TaskFailedError,
    TaskStatus,
    execute,
    run_tasks,
    task_key,
)

TESTS_DIR = Path(__file__).parents[1]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by a dead parent) counts as gone.
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _wait_gone(pids: list[int], limit_s: float = 20.0) -> list[int]:
    """The pids still alive after waiting up to ``limit_s`` (a liveness bound, not a timing)."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        alive = [p for p in pids if _alive(p)]
        if not alive:
            return []
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def test_results_in_item_order_same_for_any_number_of_processes() -> None:
    items = [(v, "ok", "") for v in range(7)]
    one = run_tasks(task, items, 1)
    two = run_tasks(task, items, 2)
    assert [r["value"] for r in one] == list(range(7))
    assert [r["square"] for r in two] == [r["square"] for r in one]
    # jobs = 1 runs in this process; jobs = 2 in two other ones
    assert {r["pid"] for r in one} == {os.getpid()}
    assert os.getpid() not in {r["pid"] for r in two}
    assert len({r["pid"] for r in two}) <= 2


def test_the_task_function_reaches_each_worker_once() -> None:
    """Sent once per worker (not per task), so a model built at its first task is reused."""
    rows = run_tasks(CountingTask(), list(range(8)), 2)
    assert [r["value"] for r in rows] == list(range(8))
    assert {r["unpickled"] for r in rows} == {1}
    assert {r["builds"] for r in rows} == {1}
    one = run_tasks(CountingTask(), list(range(3)), 1)  # in this process: not pickled at all
    assert {r["builds"] for r in one} == {1}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_raising_task_is_recorded_and_the_rest_complete(jobs: int, tmp_path: Path) -> None:
    items = [(v, "raise" if v == 2 else "ok", str(tmp_path)) for v in range(5)]
    report = execute(task, items, jobs)
    assert [o.status for o in report.outcomes] == [TaskStatus.DONE] * 2 + [
        TaskStatus.FAILED
    ] + [TaskStatus.DONE] * 2
    failed = report.outcomes[2]
    assert failed.error == "ValueError: value 2 is bad"
    assert failed.result is None
    assert failed.attempts == 1  # an exception is not retried: the task carries its seed
    assert calls(tmp_path, 2) == 1
    assert [o.result["square"] for o in report.outcomes if o.ok] == [0, 1, 9, 16]
    assert "4/5 tasks done" in report.summary() and "1 failed" in report.summary()
    # The message names the task by its item, not by an internal position.
    with pytest.raises(TaskFailedError, match=r"task \(2, 'raise', .*\) failed after 1 attempt"
                       r".*ValueError: value 2 is bad"):  # fmt: skip
        run_tasks(task, items, jobs)


def test_a_result_that_cannot_be_sent_back_is_recorded() -> None:
    items = [(0, "unpicklable", ""), (1, "ok", "")]
    report = execute(task, items, 2)
    assert report.outcomes[0].status is TaskStatus.FAILED
    assert "cannot pickle" in (report.outcomes[0].error or "")
    assert report.outcomes[1].ok


def test_a_task_over_its_timeout_is_retried_then_recorded(tmp_path: Path) -> None:
    items = [(v, "hang" if v == 1 else "ok", str(tmp_path)) for v in range(4)]
    options = ExecutorOptions(task_timeout=1.0, retries=2)
    report = execute(task, items, 2, options=options)
    hung = report.outcomes[1]
    assert hung.status is TaskStatus.FAILED
    assert hung.error == "timed out after 1 s"
    assert hung.attempts == 3
    assert calls(tmp_path, 1) == 3  # really started three times, each on a fresh worker
    assert [o.ok for o in report.outcomes] == [True, False, True, True]
    assert report.retried == 1
    assert report.workers == 2 + 3  # each timeout replaced its worker


def test_a_task_with_a_timeout_runs_in_a_worker_even_with_one_job(tmp_path: Path) -> None:
    items = [(0, "hang", str(tmp_path)), (1, "ok", str(tmp_path))]
    report = execute(task, items, 1, options=ExecutorOptions(task_timeout=0.5, retries=0))
    assert report.outcomes[0].error == "timed out after 0.5 s"
    assert report.outcomes[1].ok and report.outcomes[1].result["pid"] != os.getpid()


def test_a_dead_worker_is_replaced_and_its_task_retried(tmp_path: Path) -> None:
    items = [(v, "die" if v == 3 else "ok", str(tmp_path)) for v in range(6)]
    report = execute(task, items, 2, options=ExecutorOptions(retries=1))
    dead = report.outcomes[3]
    assert dead.status is TaskStatus.FAILED
    assert dead.error == "worker died (exit code 7)"
    assert dead.attempts == 2 and calls(tmp_path, 3) == 2
    assert all(o.ok for i, o in enumerate(report.outcomes) if i != 3)


def test_results_file_and_resume_skip_finished_tasks(tmp_path: Path) -> None:
    marks = tmp_path / "marks"
    marks.mkdir()
    results = tmp_path / "results.jsonl"
    items = [(v, "raise" if v == 4 else "ok", str(marks)) for v in range(6)]
    first = execute(task, items[:4] + items[4:5], 2, options=ExecutorOptions(results_path=results))
    lines = [json.loads(x) for x in results.read_text().splitlines()]
    assert lines[0]["function"] == "executor_tasks:task"
    assert sorted(r["key"] for r in lines[1:]) == sorted(task_key(i) for i in items[:5])
    assert {r["status"] for r in lines[1:]} == {"done", "failed"}
    assert calls(marks) == 5
    # Without --resume an existing file is never overwritten.
    with pytest.raises(ReorientError, match="exists: pass --resume"):
        execute(task, items, 2, options=ExecutorOptions(results_path=results))
    # A run killed while writing leaves a partial last line: resume ignores it.
    with results.open("a") as handle:
        handle.write('{"index": 5, "key": "')
    resumed = execute(
        task, list(reversed(items)), 2, options=ExecutorOptions(results_path=results, resume=True)
    )
    # The four finished tasks were not run again; the failed one and the new one were.
    assert calls(marks) == 5 + 2
    assert calls(marks, 4) == 2 and calls(marks, 5) == 1
    by_value = {o.result["value"]: o for o in resumed.outcomes if o.ok}
    assert sorted(by_value) == [0, 1, 2, 3, 5]
    assert all(by_value[v].resumed for v in (0, 1, 2, 3)) and not by_value[5].resumed
    assert resumed.resumed == 4
    first_results = {o.result["value"]: o.result for o in first.outcomes if o.ok}
    assert all(by_value[v].result == first_results[v] for v in (0, 1, 2, 3))
    # The file now holds every finished task once and parses line by line.
    rows = [json.loads(x) for x in results.read_text().splitlines()[1:]]
    assert sorted(r["result"]["value"] for r in rows if r["status"] == "done") == [0, 1, 2, 3, 5]


def test_resume_refuses_a_file_of_another_task_function(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    options = ExecutorOptions(results_path=results, resume=True)
    for header in (
        {"reorient_results": 2, "run": "task", "function": "other:thing"},
        {"reorient_results": 1, "function": "other:thing"},  # the older format, too
    ):
        results.write_text(json.dumps(header) + "\n")
        with pytest.raises(ReorientError, match="holds the tasks of .*other:thing"):
            execute(task, [(0, "ok", "")], 1, options=options)
    results.write_text("not json\n")
    with pytest.raises(ReorientError, match="is not a reorient results file"):
        execute(task, [(0, "ok", "")], 1, options=options)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"backend": "dask"}, "unknown backend 'dask'; choose one of local, ray"),
        ({"address": "auto"}, "needs the ray backend"),
        ({"backend": "ray", "address": "nowhere"}, "expected auto, HOST:PORT or ray://HOST:PORT"),
        ({"task_timeout": 0.0}, "task timeout must be > 0 s"),
        ({"retries": -1}, "retries must be >= 0"),
        ({"resume": True}, "resume needs a results file"),
    ],
)
def test_bad_options_are_one_line_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ReorientError, match=message):
        ExecutorOptions(**kwargs)  # type: ignore[arg-type]


class Terminated(BaseException):
    """What a SIGTERM handler raises in the parent (as another command does)."""


@pytest.mark.parametrize("exc_type", [KeyboardInterrupt, Terminated])
def test_an_exception_in_the_parent_terminates_the_workers(exc_type: type) -> None:
    workers: list[int] = []

    def progress(done: int, total: int) -> None:
        if done == 2:
            workers.extend(_children())
            raise exc_type()

    with pytest.raises(exc_type):
        execute(task, [(v, "sleep", "") for v in range(8)], 2, progress)
    assert len(workers) >= 2  # the run had its workers when it was interrupted ...
    assert _wait_gone(workers) == []  # ... and none is left after it
    assert _children() == []


def _children() -> list[int]:
    """Live, non-zombie worker processes (spawned by multiprocessing) of this process.

    multiprocessing's resource tracker, one per parent for its whole life, is not a worker.
    """
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.split(")")[-1].split()
        if int(fields[1]) == os.getpid() and fields[0] != "Z":
            with contextlib.suppress(OSError):
                if b"spawn_main" in (entry / "cmdline").read_bytes():
                    out.append(int(entry.name))
    return out


def test_workers_exit_when_their_parent_is_killed(tmp_path: Path) -> None:
    """A parent killed with SIGKILL (no cleanup at all) leaves no worker holding its stdout."""
    pids_file = tmp_path / "pids"
    script = textwrap.dedent(
        f"""
        import os, sys, time
        sys.path.insert(0, {str(TESTS_DIR)!r})
        from executor_tasks import task
        from reorient.studies.executor import execute

        def is_worker(p):
            try:  # a process of the machine may end between listdir and open
                parent = open(f"/proc/{{p}}/stat").read().split(")")[-1].split()[1]
                return (parent == str(os.getpid())
                        and b"spawn_main" in open(f"/proc/{{p}}/cmdline", "rb").read())
            except OSError:
                return False

        def progress(done, total):
            if done == 1:
                kids = [p for p in os.listdir("/proc") if p.isdigit() and is_worker(p)]
                open({str(pids_file)!r}, "w").write(" ".join(kids))
                os.kill(os.getpid(), 9)

        if __name__ == "__main__":
            # the second worker hangs in its task: only its watch on the parent ends it
            execute(task, [(0, "sleep", "")] + [(v, "hang", "") for v in range(1, 4)], 2,
                    progress)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()
    pids = [int(p) for p in pids_file.read_text().split()]
    assert len(pids) >= 2
    assert _wait_gone(pids) == []
