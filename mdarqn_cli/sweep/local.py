"""The local backend: one `spawn`ed worker process per member attempt, at most `workers` at a time.

Spawn, not fork: worker processes forked after the parent made a GL context hang (FACTS.md). One fresh
process per attempt means a killed or crashed member takes nothing else with it, and its retry starts
clean and resumes its campaign from the last checkpoint.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

from mdarqn_cli.sweep.member import run_member


def default_workers() -> int:
    """What the machine can carry: half its cores (a member renders on one core and learns on another)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return max(1, cores // 2)


def _child(job: dict[str, Any], conn: Any) -> None:
    log = Path(job["out"]) / "logs" / f"{job['name']}.log"
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    try:
        result = run_member(job)
    except BaseException as e:  # the traceback is in the member's log; the parent decides on a retry
        result = {"name": job["name"], "status": "failed", "final": False,
                  "error": f"{type(e).__name__}: {e}".splitlines()[0][:300]}
    conn.send(result)
    conn.close()


def run_local(jobs: list[dict[str, Any]], *, workers: int, retries: int,
              on_result: Callable[[dict[str, Any], int], None] | None = None) -> dict[str, dict[str, Any]]:
    """Run every job, retrying a failed one (that can be retried) up to `retries` more times.

    Returns the last result per member name, with `attempts` added. `on_result(result, attempt)` is
    called after every attempt (for progress lines).
    """
    ctx = mp.get_context("spawn")
    pending: deque[tuple[dict[str, Any], int]] = deque((j, 1) for j in jobs)
    running: dict[Any, tuple[dict[str, Any], int, Any, Any]] = {}
    final: dict[str, dict[str, Any]] = {}
    try:
        while pending or running:
            while pending and len(running) < max(1, workers):
                job, attempt = pending.popleft()
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(job, send), name=f"mdarqn-sweep-{job['name']}")
                proc.start()
                send.close()
                running[proc.sentinel] = (job, attempt, proc, recv)
            for sentinel in wait(list(running)):
                job, attempt, proc, recv = running.pop(sentinel)
                result = None
                try:
                    if recv.poll():
                        result = recv.recv()
                except (EOFError, OSError):
                    result = None
                proc.join()
                recv.close()
                if result is None:
                    code = proc.exitcode
                    how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                    result = {"name": job["name"], "status": "failed", "final": False,
                              "error": f"worker process died ({how})"}
                result["attempts"] = attempt
                if on_result:
                    on_result(result, attempt)
                if result["status"] != "done" and not result.get("final") and attempt <= retries:
                    pending.append((job, attempt + 1))
                else:
                    final[job["name"]] = result
    finally:
        for _job, _attempt, proc, _recv in running.values():
            proc.terminate()
        for _job, _attempt, proc, _recv in running.values():
            proc.join(timeout=30)
    return final
