"""Running a sweep and reading its progress (DESIGN.md section 7).

A sweep directory holds `sweep.yaml` (the resolved spec), `sweep_events.jsonl` (attempts and outcomes),
`logs/<member>.log` and one ordinary campaign per member. A sweep resumes by resuming its members; a
member that fails is retried (it resumes itself) and, after its retries, reported, while the others go on.
"""

from __future__ import annotations

import os
import socket
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mdarqn_cli import __version__
from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.atomic import write_text
from mdarqn_cli.protocol.events import read_events
from mdarqn_cli.protocol.lock import CampaignLock, CampaignLocked
from mdarqn_cli.protocol.rundir import STAGES, RunDir
from mdarqn_cli.sweep.local import default_workers, run_local
from mdarqn_cli.sweep.member import EVENTS, KILL_ENV, append_sweep_event
from mdarqn_cli.sweep.spec import SweepSpec

SWEEP_FILE = "sweep.yaml"
BACKENDS = ("local", "ray")


@dataclass
class SweepResult:
    """The outcome of one `run_sweep`: a row per member, and whether every member finished."""

    spec: SweepSpec
    rows: list[dict[str, Any]]

    @property
    def failed(self) -> list[str]:
        return [r["name"] for r in self.rows if r["status"] != "done"]

    @property
    def ok(self) -> bool:
        return not self.failed


def write_resolved(spec: SweepSpec) -> Path:
    """`<out>/sweep.yaml`: the spec as expanded (members, their overrides and groups), plus provenance."""
    path = spec.out / SWEEP_FILE
    created = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    if path.is_file():
        try:
            created = (yaml.safe_load(path.read_text()) or {}).get("created", created)
        except yaml.YAMLError:
            pass
    doc = {**spec.to_dict(), "mdarqn_version": __version__, "created": created}
    write_text(path, yaml.safe_dump(doc, sort_keys=False))
    return path


def _kill_hook() -> tuple[str, int] | None:
    raw = os.environ.get(KILL_ENV)
    if not raw:
        return None
    name, _, n = raw.rpartition(":")
    return (name, int(n)) if name and n.isdigit() else None


def run_sweep(spec: SweepSpec, *, backend: str = "local", workers: int | None = None, address: str | None = None,
              retries: int | None = None, members: list[str] | None = None,
              echo: Callable[[str], None] | None = None,
              notify: Callable[[dict[str, Any]], None] | None = None) -> SweepResult:
    """Create or resume every member (or the named `members`) with `backend`; never stops at a failure.

    After every member attempt, `echo` gets a readable line and `notify` the event as a dict (for JSON lines).
    """
    if backend not in BACKENDS:
        raise UserError(f"--backend {backend}: expected one of {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise UserError(f"--workers {workers}: expected >= 1")
    chosen = [spec.member(n) for n in members] if members else spec.members
    retries = spec.retries if retries is None else retries
    if retries < 0:
        raise UserError(f"--retries {retries}: expected >= 0")
    ray_started = False
    if backend == "ray":
        from mdarqn_cli.sweep.ray_backend import preflight

        preflight(address)
    created = not spec.out.exists()
    spec.out.mkdir(parents=True, exist_ok=True)
    try:
        if backend == "ray":
            ray_started = _connect_and_check(spec.out, address, created)
        (spec.out / "logs").mkdir(exist_ok=True)
        lock = CampaignLock(spec.out)
        try:
            lock.acquire()
        except CampaignLocked as e:
            raise UserError(f"another `mdarqn sweep` is running this sweep: {e}") from None
    except BaseException:
        if ray_started:
            import ray

            ray.shutdown()
        raise
    try:
        write_resolved(spec)
        sweep_run = uuid.uuid4().hex[:12]
        n_workers = min(workers or default_workers(), len(chosen))
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:
            cores = os.cpu_count() or 1
        threads = max(1, cores // n_workers) if backend == "local" else max(1, int(spec.cpus))
        hook = _kill_hook()
        jobs = [{"name": m.name, "run": str(spec.out / m.name), "config": m.config.to_dict(), "out": str(spec.out),
                 "sweep_run": sweep_run, "threads": threads,
                 "kill_after": hook[1] if hook and hook[0] == m.name else None} for m in chosen]
        append_sweep_event(spec.out, "sweep_started", sweep_run=sweep_run, backend=backend, workers=n_workers,
                           members=[m.name for m in chosen], retries=retries, host=socket.gethostname())

        def on_result(result: dict[str, Any], attempt: int) -> None:
            attempt = attempt or _attempts(spec.out, sweep_run).get(result["name"], 0)
            kind = "member_finished" if result["status"] == "done" else "member_failed"
            append_sweep_event(spec.out, kind, member=result["name"], sweep_run=sweep_run, attempt=attempt,
                               error=result.get("error"), final=result.get("final"), seconds=result.get("seconds"),
                               peak_rss_mb=result.get("peak_rss_mb"), node=result.get("node"))
            if notify:
                notify({"event": kind, "member": result["name"], "attempt": attempt, "status": result["status"],
                        "error": result.get("error"), "seconds": result.get("seconds")})
            if echo:
                tail = "" if result["status"] == "done" else f": {result.get('error')}"
                echo(f"{result['name']}: {result['status']} (attempt {attempt})" + tail)

        t0 = time.monotonic()
        if backend == "local":
            results = run_local(jobs, workers=n_workers, retries=retries, on_result=on_result)
        else:
            from mdarqn_cli.sweep.ray_backend import run_ray

            by_name = {m.name: m for m in chosen}
            results = run_ray(jobs, retries=retries, address=address, on_result=on_result,
                              resources=lambda j: (spec.cpus, spec.gpus_for(by_name[j["name"]])))
        attempts = _attempts(spec.out, sweep_run)
        rows = []
        progress = {r["name"]: r for r in member_rows(spec)}
        for m in chosen:
            res = results.get(m.name, {"status": "failed", "error": "no result"})
            p = progress[m.name]
            rows.append({"name": m.name, "group": m.group, "status": res["status"],
                         "attempts": res.get("attempts") or attempts.get(m.name, 0),
                         "days_done": p["days_done"], "days": p["days_total"], "seconds": res.get("seconds"),
                         "peak_rss_mb": res.get("peak_rss_mb"), "error": res.get("error"),
                         "log": str(spec.out / "logs" / f"{m.name}.log")})
        append_sweep_event(spec.out, "sweep_finished", sweep_run=sweep_run, seconds=round(time.monotonic() - t0, 3),
                           failed=[r["name"] for r in rows if r["status"] != "done"])
        return SweepResult(spec=spec, rows=rows)
    finally:
        lock.release()
        if ray_started:
            import ray

            ray.shutdown()


def _connect_and_check(out: Path, address: str | None, created: bool) -> bool:
    """Connect to Ray and check that every node sees `out`; on refusal remove `out` if this sweep made it
    (and it is still empty). True when this call connected to Ray."""
    from mdarqn_cli.sweep.ray_backend import check_nodes, connect

    started = connect(address)
    try:
        check_nodes(out)
    except BaseException:
        if created:
            try:
                out.rmdir()
            except OSError:
                pass
        if started:
            import ray

            ray.shutdown()
        raise
    return started


def read_sweep_events(out: Path) -> list[dict[str, Any]]:
    return read_events(Path(out), journal=EVENTS)


def _attempts(out: Path, sweep_run: str) -> dict[str, int]:
    counts: dict[str, int] = {}
    for ev in read_sweep_events(out):
        if ev.get("event") == "member_attempt" and ev.get("sweep_run") == sweep_run:
            counts[ev["member"]] = counts.get(ev["member"], 0) + 1
    return counts


def _day_cell(row: dict[str, Any]) -> str:
    states = [row["stages"][s]["state"] for s in STAGES]
    if all(s == "done" for s in states):
        return "done"
    for s, st in zip(STAGES, states, strict=True):
        if st == "failed":
            return f"FAILED:{s}"
    if all(s == "pending" for s in states):
        return "-"
    return next(s for s, st in zip(STAGES, states, strict=True) if st != "done")


def member_rows(spec: SweepSpec) -> list[dict[str, Any]]:
    """Members x days: for each member its state and one cell per day (done, the stage it is in,
    FAILED:<stage>, or -), from the members' own run directories and the sweep's events."""
    from mdarqn_cli.protocol.campaign import Campaign

    last: dict[str, dict[str, Any]] = {}
    for ev in read_sweep_events(spec.out):
        if ev.get("event") in ("member_finished", "member_failed"):
            last[ev["member"]] = ev
    rows = []
    for m in spec.members:
        run = RunDir(spec.out / m.name)
        row: dict[str, Any] = {"name": m.name, "group": m.group, "days_total": m.config.days, "days_done": 0,
                               "cells": ["-"] * m.config.days, "state": "absent", "error": None}
        if run.exists():
            try:
                status = Campaign.open(run, check_code=False).status()
            except UserError as e:
                row.update(state="unreadable", error=str(e).splitlines()[0])
                rows.append(row)
                continue
            row["cells"] = [_day_cell(r) for r in status]
            row["days_total"] = len(status)
            row["days_done"] = sum(c == "done" for c in row["cells"])
            ev = last.get(m.name)
            pid = run.lock_holder()
            if row["days_done"] == row["days_total"]:
                row["state"] = "done"
            elif pid is not None:
                row["state"] = f"running (pid {pid})"
            elif ev is not None and ev["event"] == "member_failed":
                row.update(state="failed", error=ev.get("error"))
            else:
                row["state"] = "partial" if any(c != "-" for c in row["cells"]) else "pending"
        rows.append(row)
    return rows
