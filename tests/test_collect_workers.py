"""Collect with worker processes (issue 6): episodes are independent, so the day's log is byte-identical
for any worker count, and a kill inside a parallel collect resumes to the same bytes. Real processes."""

from __future__ import annotations

import hashlib
import signal
from pathlib import Path

import pytest
from cli import SMOKE, mdarqn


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
