"""Exact resume (DESIGN.md section 3): a smoke campaign killed by SIGKILL inside a stage and resumed ends
with artifacts byte-identical to an uninterrupted twin. Real processes, real kills, real stages."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from cli import SMOKE, difference, events, hashes, mdarqn

#: smoke with a checkpoint every 2 updates (of 4 per learn day), so that a kill after a checkpoint and a kill
#: between checkpoints leave different things on disk
CKPT2 = ("--set", "learn.checkpoint_every=2")


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("twin") / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), *CKPT2)
    mdarqn("campaign", "run", "--run", str(run), "--quiet")
    return run


def killed(tmp_path: Path, crash_at: str, until_day: int | None = None) -> tuple[Path, list[str]]:
    """A campaign SIGKILLed at `crash_at`; returns it and what its stage's .partial held at the kill."""
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), *CKPT2)
    extra = ["--until-day", str(until_day)] if until_day else []
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet", *extra, crash_at=crash_at, check=False)
    assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr[-2000:])
    stage, day, _ = crash_at.split(":")
    partial = run / f"day_{int(day):02d}" / f"{stage}.partial"
    assert partial.is_dir()  # really killed inside the stage
    return run, sorted(p.name for p in partial.iterdir())


def resumed(run: Path, until_day: int | None = None) -> list[dict]:
    """Resume; return the events the resume appended, after checking it re-entered the killed stage first."""
    n = len(events(run))
    started = [e for e in events(run) if e["event"] == "stage_started"]
    finished = {(e["day"], e["stage"]) for e in events(run) if e["event"] == "stage_finished"}
    interrupted = (started[-1]["day"], started[-1]["stage"])
    assert interrupted not in finished
    mdarqn("campaign", "resume", "--run", str(run), "--quiet", *(["--until-day", str(until_day)] if until_day else []))
    new = events(run)[n:]
    again = [(e["day"], e["stage"]) for e in new if e["event"] == "stage_started"]
    assert again[0] == interrupted and not set(again) & finished, again  # nothing done is redone
    return new


def learn_checkpoint(run: Path, day: int) -> tuple[int, int]:
    """(updates, metrics.jsonl lines on disk) of a killed learn stage's checkpoint."""
    from safetensors.torch import load_file

    partial = run / f"day_{day:02d}" / "learn.partial"
    t = load_file(str(partial / "checkpoint.safetensors"))
    return int(t["progress.updates"][0]), len((partial / "metrics.jsonl").read_text().splitlines())


def resumed_from(new_events: list[dict], stage: str, day: int) -> list[dict]:
    return [e["progress"] for e in new_events
            if e["event"] == "checkpoint_resumed" and e["stage"] == stage and e["day"] == day]


def test_twin_is_complete(twin):
    h = hashes(twin)
    for day in (1, 2, 3):
        for stage in ("collect", "augment", "learn", "update_target", "evaluate"):
            assert f"day_{day:02d}/{stage}/DONE.json" in h
    assert "day_03/collect/interactions.mcap" in h and "testset/testset.mcap" in h
    assert not any(".partial" in k for k in h)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="about 35 s; the kill between checkpoints, the harder path, runs by default: "
                           "set MDARQN_SLOW=1")
def test_kill_in_day3_learn_after_a_checkpoint(twin, tmp_path):
    # day 3 learn: crash points after update 1 (1), update 2 (2), update 2's checkpoint (3), update 3 (4), ...
    run, held = killed(tmp_path, "learn:3:3")
    assert "checkpoint.safetensors" in held and learn_checkpoint(run, 3) == (2, 2)
    new = resumed(run)
    assert [p["updates"] for p in resumed_from(new, "learn", 3)] == [2]
    assert hashes(run) == hashes(twin), difference(run, twin)


def test_kill_in_day3_learn_between_checkpoints(twin, tmp_path):
    run, held = killed(tmp_path, "learn:3:4")  # update 3 done, not checkpointed: it is lost and redone
    updates, lines = learn_checkpoint(run, 3)
    assert updates == 2 and lines >= 2  # metrics lines on disk, possibly past the checkpoint: cut back to it
    new = resumed(run)
    assert [p["updates"] for p in resumed_from(new, "learn", 3)] == [2]
    metrics = [json.loads(x) for x in (run / "day_03" / "learn" / "metrics.jsonl").read_text().splitlines()]
    assert [m["update"] for m in metrics] == [1, 2, 3, 4]
    assert hashes(run) == hashes(twin), difference(run, twin)


def test_kill_during_collect(twin, tmp_path):
    # smoke: 12 steps in episodes of 4; a crash point after each step and after each episode's flush:
    # point 6 = the 1st step of episode 2 was just logged, episode 1 is checkpointed
    run, held = killed(tmp_path, "collect:2:6", until_day=2)
    assert json.loads((run / "day_02" / "collect.partial" / "checkpoint.json").read_text()) == {"episodes": 1}
    new = resumed(run, until_day=2)
    assert resumed_from(new, "collect", 2) == [{"episodes": 1, "steps": 4}]
    h, t = hashes(run), hashes(twin)
    assert h == {k: v for k, v in t.items() if k.startswith(("day_01", "day_02", "testset"))}


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="about 20 s; test_engine's published-without-DONE check covers the path in process: "
                           "set MDARQN_SLOW=1")
def test_kill_between_publish_and_done(twin, tmp_path):
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), *CKPT2)
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet", crash_at="augment:1:2", check=False)
    assert r.returncode == -signal.SIGKILL
    assert (run / "day_01" / "augment").is_dir() and not (run / "day_01" / "augment" / "DONE.json").exists()
    new = resumed(run, until_day=1)
    (redo,) = [e for e in new if e["event"] == "published_without_done_discarded"]
    assert redo["stage"] == "augment" and redo["files"] == ["plan.npz"]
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
    learn = json.loads((fork / "day_03" / "learn" / "DONE.json").read_text())
    parent_ut = json.loads((twin / "day_02" / "update_target" / "DONE.json").read_text())
    assert learn["inputs"]["update_target"] == parent_ut["fingerprint"]
    r = mdarqn("day", "run", "--day", "2", "--run", str(fork), "--force", "--yes", check=False)
    assert r.returncode == 2 and "shared with the parent" in r.stderr


def test_a_fork_extends_a_finished_campaign_as_if_it_had_been_planned_longer(twin, tmp_path):
    """A 2-day campaign, finished, then extended to 3 days by a fork from day 3: its day 3 is the same bytes as
    day 3 of the campaign planned with 3 days from the start (the twin)."""
    short = tmp_path / "short" / "smoke"
    mdarqn("campaign", "new", str(short), "--config", str(SMOKE), *CKPT2, "--set", "days=2")
    mdarqn("campaign", "run", "--run", str(short), "--quiet")
    longer = tmp_path / "longer" / "smoke"
    r = mdarqn("campaign", "fork", str(short), str(longer), "--from-day", "3", check=False)
    assert r.returncode == 2 and "--set days=3" in r.stderr  # the fork would have nothing to run
    r = mdarqn("campaign", "fork", str(short), str(longer), "--from-day", "4", "--set", "days=4", check=False)
    assert r.returncode == 2 and "expected 2..3" in r.stderr  # no gap after the parent's last day
    mdarqn("campaign", "fork", str(short), str(longer), "--from-day", "3", "--set", "days=3")
    mdarqn("campaign", "run", "--run", str(longer), "--quiet")
    t, f = hashes(twin), hashes(longer)
    day3 = {k: v for k, v in t.items() if k.startswith("day_03")}
    assert day3 and {k: v for k, v in f.items() if k.startswith("day_03")} == day3


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="three stages in three processes, about 30 s; the fork without overrides runs by "
                           "default: set MDARQN_SLOW=1")
def test_fork_with_an_override_differs_from_its_day(twin, tmp_path):
    fork = tmp_path / "smoke"
    mdarqn("campaign", "fork", str(twin), str(fork), "--from-day", "3", "--set", "learn.lr=0.01")
    mdarqn("stage", "run", "collect", "--day", "3", "--run", str(fork), "--quiet")
    # collect of day 3 acts with the parent's day-2 network: unchanged by a learning-rate override
    assert hashes(fork)["day_03/collect/interactions.mcap"] == hashes(twin)["day_03/collect/interactions.mcap"]
    mdarqn("stage", "run", "augment", "--day", "3", "--run", str(fork), "--quiet")
    mdarqn("stage", "run", "learn", "--day", "3", "--run", str(fork), "--quiet")
    assert hashes(fork)["day_03/learn/state.safetensors"] != hashes(twin)["day_03/learn/state.safetensors"]
