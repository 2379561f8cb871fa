"""Exact resume (DESIGN.md section 3): a smoke campaign killed by SIGKILL inside a stage and resumed ends
with artifacts byte-identical to an uninterrupted twin. Real processes, real kills, real stages."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from cli import SMOKE, hashes, mdarqn


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("twin") / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE))
    mdarqn("campaign", "run", "--run", str(run), "--quiet")
    return run


def killed_then_resumed(tmp_path: Path, crash_at: str, until_day: int | None = None) -> Path:
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE))
    extra = ["--until-day", str(until_day)] if until_day else []
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet", *extra, crash_at=crash_at, check=False)
    assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr[-2000:])
    stage, day, _ = crash_at.split(":")
    assert (run / f"day_{int(day):02d}" / f"{stage}.partial").is_dir()  # really killed inside the stage
    mdarqn("campaign", "resume", "--run", str(run), "--quiet", *extra)
    return run


def test_twin_is_complete(twin):
    h = hashes(twin)
    for day in (1, 2, 3):
        for stage in ("collect", "augment", "learn", "update_target", "evaluate"):
            assert f"day_{day:02d}/{stage}/DONE.json" in h
    assert "day_03/collect/interactions.mcap" in h and "testset/testset.mcap" in h
    assert not any(".partial" in k for k in h)


def test_kill_in_day3_learn_after_a_checkpoint(twin, tmp_path):
    # smoke: 2 passes x 2 minibatches = 4 updates, checkpoint every update; point 3 = just after the
    # 2nd update's checkpoint was written
    run = killed_then_resumed(tmp_path, "learn:3:3")
    assert hashes(run) == hashes(twin)


def test_kill_in_day3_learn_between_checkpoints(twin, tmp_path):
    run = killed_then_resumed(tmp_path, "learn:3:2")  # after update 2, before its checkpoint
    assert hashes(run) == hashes(twin)


def test_kill_during_collect(twin, tmp_path):
    # smoke: 12 steps in episodes of 4; point 6 = the 1st step of episode 2 was just logged
    run = killed_then_resumed(tmp_path, "collect:2:6", until_day=2)
    h, t = hashes(run), hashes(twin)
    assert h == {k: v for k, v in t.items() if k.startswith(("day_01", "day_02", "testset"))}


def test_kill_between_publish_and_done(twin, tmp_path):
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE))
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet", crash_at="augment:1:2", check=False)
    assert r.returncode == -signal.SIGKILL
    assert (run / "day_01" / "augment").is_dir() and not (run / "day_01" / "augment" / "DONE.json").exists()
    mdarqn("campaign", "resume", "--run", str(run), "--quiet", "--until-day", "1")
    assert hashes(run) == {k: v for k, v in hashes(twin).items() if k.startswith(("day_01", "testset"))}


def test_fork_shares_days_and_reproduces_the_parent(twin, tmp_path):
    """A fork without overrides recomputes day 3 from the shared days 1-2: the same bytes as the parent's."""
    fork = tmp_path / "smoke"  # the same name as the parent: the logs' metadata carry the campaign's name
    mdarqn("campaign", "fork", str(twin), str(fork), "--from-day", "3")
    assert (fork / "day_01" / "learn").is_symlink() and (fork / "testset").is_symlink()
    assert not (fork / "day_03").exists()
    mdarqn("campaign", "run", "--run", str(fork), "--quiet")
    t, f = hashes(twin), hashes(fork)
    assert {k: v for k, v in f.items() if k.startswith("day_03")} == \
        {k: v for k, v in t.items() if k.startswith("day_03")}
    # honest chain: the fork's day-3 learn names the parent's day-2 update_target as its input
    import json
    learn = json.loads((fork / "day_03" / "learn" / "DONE.json").read_text())
    parent_ut = json.loads((twin / "day_02" / "update_target" / "DONE.json").read_text())
    assert learn["inputs"]["update_target"] == parent_ut["fingerprint"]
    r = mdarqn("day", "run", "--day", "2", "--run", str(fork), "--force", "--yes", check=False)
    assert r.returncode == 2 and "shared with the parent" in r.stderr


def test_fork_with_an_override_differs_from_its_day(twin, tmp_path):
    fork = tmp_path / "smoke"
    mdarqn("campaign", "fork", str(twin), str(fork), "--from-day", "3", "--set", "learn.lr=0.01")
    mdarqn("stage", "run", "collect", "--day", "3", "--run", str(fork), "--quiet")
    # collect of day 3 acts with the parent's day-2 network: unchanged by a learning-rate override
    assert hashes(fork)["day_03/collect/interactions.mcap"] == hashes(twin)["day_03/collect/interactions.mcap"]
    mdarqn("stage", "run", "augment", "--day", "3", "--run", str(fork), "--quiet")
    mdarqn("stage", "run", "learn", "--day", "3", "--run", str(fork), "--quiet")
    assert hashes(fork)["day_03/learn/state.safetensors"] != hashes(twin)["day_03/learn/state.safetensors"]
