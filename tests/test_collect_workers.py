"""Collect with worker processes (issue 6): episodes are independent, so the day's log is byte-identical
for any worker count, and a kill inside a parallel collect resumes to the same bytes. Real processes."""

from __future__ import annotations

import hashlib
import os
import signal
from pathlib import Path

import pytest
from cli import SMOKE, mdarqn

# Two-day smoke campaigns in real worker processes, 37-53 s a test (or fixture) on 2 cores without bf16 units:
# the slow tier. tests/test_soak.py also holds 2-worker collects, killed at random, to serial twins' bytes.
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                                 reason="2-worker collect campaigns (about 3 minutes): set MDARQN_SLOW=1")]


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def logs_after_two_days(base: Path, workers: int, crash_at: str | None = None) -> tuple[str, str]:
    run = base / "smoke"  # one name for all: the logs' metadata carry the campaign's name
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", f"collect.workers={workers}")
    if crash_at:
        r = mdarqn("campaign", "run", "--run", str(run), "--quiet", "--until-day", "2", crash_at=crash_at,
                   check=False)
        assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr[-2000:])
        assert (run / "day_02" / "collect.partial").is_dir()
    for stage, day in (("collect", 1), ("augment", 1), ("learn", 1), ("update_target", 1), ("collect", 2)):
        mdarqn("stage", "run", stage, "--day", str(day), "--run", str(run), "--quiet",
               "--accept-code-change")  # other engineers edit the package while tests run
    return sha(run / "day_01/collect/interactions.mcap"), sha(run / "day_02/collect/interactions.mcap")


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> tuple[str, str]:
    return logs_after_two_days(tmp_path_factory.mktemp("w1"), 1)


def test_two_workers_write_the_same_log(serial, tmp_path):
    # day 1: fresh weights; day 2: the workers load yesterday's learned state file
    assert logs_after_two_days(tmp_path, 2) == serial


def test_kill_inside_parallel_collect_resumes_to_the_same_log(serial, tmp_path):
    # smoke: 12 steps in episodes of 4; crash point 6 of day 2 = just after the 1st step of episode 2
    assert logs_after_two_days(tmp_path, 2, crash_at="collect:2:6") == serial


def _spawned_children(pid: int) -> list[int]:
    """Pids of multiprocessing workers the process `pid` spawned (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and "spawn_main" in cmd:
            out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc to find the worker processes")
def test_a_killed_worker_fails_the_stage_in_one_line_and_resume_finishes(serial, tmp_path):
    """SIGKILL one real worker process mid-collect: the stage must fail promptly (multiprocessing.Pool
    would wait forever for the lost episode), say so in one line, keep what was logged, and resume to the
    same bytes as the serial run."""
    import os
    import subprocess
    import sys
    import time

    from cli import ROOT

    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "collect.workers=2")
    mdarqn("campaign", "run", "--run", str(run), "--quiet", "--until-day", "1")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("MDARQN_CRASH_AT", None)
    proc = subprocess.Popen([sys.executable, "-m", "mdarqn_cli", "campaign", "run", "--run", str(run), "--quiet",
                             "--until-day", "2"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 300
        workers: list[int] = []
        while not workers and proc.poll() is None and time.monotonic() < deadline:
            if (run / "day_02" / "collect.partial").is_dir():
                workers = _spawned_children(proc.pid)
            time.sleep(0.05)
        assert workers, "no collect worker appeared"
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=120)  # a hang here is the bug this test exists for
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "worker process died" in lines[0] and "Traceback" not in err, err[-2000:]
    assert (run / "day_02" / "collect.partial").is_dir()
    mdarqn("campaign", "resume", "--run", str(run), "--quiet", "--until-day", "2", "--accept-code-change")
    assert (sha(run / "day_01/collect/interactions.mcap"), sha(run / "day_02/collect/interactions.mcap")) == serial
