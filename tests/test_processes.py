"""The process pool that runs each run in a process of its own (ifo_bench.processes)."""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import time

from ifo_bench import processes


def _target(connection, run):
    kind, value = run
    if kind == "ok":
        connection.send(("point", {"step": value}))
        connection.send(("result", {"value": value * 2}))
    elif kind == "crash":
        os._exit(3)
    elif kind == "hang":
        time.sleep(60)


def _pool(runs, workers=2, limit=20.0):
    results, points, exited = [], [], []
    processes.run_isolated(
        runs, workers, _target, limit_of=lambda run: limit if run[0] != "hang" else 1.0,
        record=results.append, failed=lambda run, why, started: {"failed": run, "why": why},
        on_point=lambda run, point: points.append((run, point)), on_exit=exited.append)
    return results, points, exited


def test_each_run_gets_its_result_and_points_and_the_next_starts_as_one_ends():
    results, points, exited = _pool([("ok", i) for i in range(5)], workers=2)
    assert sorted(r["value"] for r in results) == [0, 2, 4, 6, 8]
    assert sorted(p["step"] for _, p in points) == [0, 1, 2, 3, 4]
    assert len(set(exited)) == 5 and os.getpid() not in exited


def test_a_process_that_dies_or_overruns_becomes_a_failure_and_the_pool_goes_on():
    results, _, exited = _pool([("crash", 0), ("hang", 0), ("ok", 1)], workers=3)
    by_run = {tuple(r["failed"]): r["why"] for r in results if "failed" in r}
    assert "without a result (exit code 3)" in by_run[("crash", 0)]
    assert by_run[("hang", 0)].startswith("timed out after 1 s")
    assert {"value": 2} in results and len(exited) == 3


def test_a_process_that_sends_nothing_is_a_failure():
    results, _, _ = _pool([("silent", 0)], workers=1)
    assert results == [{"failed": ("silent", 0), "why": "the run's process ended without a result (exit code 0)"}]


def _end_all_but_one(connection):
    spared, doomed = (subprocess.Popen(["sleep", "60"]) for _ in range(2))
    below = processes.descendants()
    processes.end_descendants(spare={spared.pid})
    try:
        os.kill(doomed.pid, 0)
        doomed_gone = False
    except ProcessLookupError:  # killed and reaped
        doomed_gone = True
    connection.send(({spared.pid, doomed.pid} <= below, doomed_gone, spared.poll() is None))
    spared.kill()
    spared.wait()


def test_end_descendants_kills_the_processes_below_this_one_but_those_it_spares():
    # in a process of its own: this one's other children (a test server, a browser) are not the test's to end
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_end_all_but_one, args=(send,))
    child.start()
    assert receive.recv() == (True, True, True)  # both seen below it; the doomed one gone; the spared one alive
    child.join()
