"""Faults around exact resume (issue 12): damaged in-stage checkpoints are discarded with an event and the
stage redone to the twin's bytes; a damaged published artifact stops the stage that needs it in one line
naming the command that recomputes it; `campaign verify`; a full disk (a real tmpfs) and a refused write
(a real EACCES: root without CAP_DAC_OVERRIDE) fail in one line and resume to the twin's bytes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from cli import SMOKE, difference, events, hashes, mdarqn

ONE_DAY = ("--set", "days=1", "--set", "learn.checkpoint_every=2")
NO_DAC = ("setpriv", "--bounding-set=-dac_override,-dac_read_search", "--")


def slow(f):
    """A check of 15-60 s on 2 cores (a kill, a damage and a resume each): CI runs them with MDARQN_SLOW=1."""
    f = pytest.mark.slow(f)
    return pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                              reason="kills, damages and resumes a real campaign (15-60 s): set MDARQN_SLOW=1")(f)


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> Path:
    """An uninterrupted one-day smoke campaign (4 updates, a checkpoint after update 2)."""
    run = tmp_path_factory.mktemp("twin") / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), *ONE_DAY)
    mdarqn("campaign", "run", "--run", str(run), "--quiet")
    return run


def new(root: Path) -> Path:
    run = root / "smoke"  # the twin's leaf name: logs carry the campaign's name
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), *ONE_DAY)
    return run


def killed(run: Path, crash_at: str) -> None:
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet", crash_at=crash_at, check=False)
    assert r.returncode == -signal.SIGKILL, (r.returncode, r.stderr[-2000:])


def of(evs: list[dict], kind: str, stage: str) -> list[dict]:
    return [e for e in evs if e["event"] == kind and e.get("stage") == stage]


@slow
def test_a_truncated_learn_checkpoint_is_discarded_and_the_day_relearned(twin, tmp_path):
    run = new(tmp_path)
    killed(run, "learn:1:3")  # crash point 3 = just after the checkpoint of update 2
    ckpt = run / "day_01" / "learn.partial" / "checkpoint.safetensors"
    size = ckpt.stat().st_size
    with open(ckpt, "r+b") as f:
        f.truncate(size // 2)
    mdarqn("campaign", "resume", "--run", str(run), "--quiet")
    evs = events(run)
    (gone,) = of(evs, "checkpoint_discarded", "learn")
    assert gone["day"] == 1 and gone["file"] == "checkpoint.safetensors" and "unreadable" in gone["reason"]
    assert not of(evs, "checkpoint_resumed", "learn")
    assert hashes(run) == hashes(twin), difference(run, twin)


@slow
def test_a_torn_collect_log_is_cut_back_to_its_last_whole_episode(twin, tmp_path):
    # smoke: 12 steps in episodes of 4; a crash point after every step and after each episode's flush
    # (before its checkpoint): point 12 = 2 steps into episode 3, with 2 episodes checkpointed
    run = new(tmp_path)
    killed(run, "collect:1:12")
    log = run / "day_01" / "collect.partial" / "interactions.mcap"
    with open(log, "r+b") as f:
        f.truncate(log.stat().st_size * 3 // 4)  # into episode 2's chunks: it is no longer whole
    mdarqn("campaign", "resume", "--run", str(run), "--quiet")
    evs = events(run)
    (gone,) = of(evs, "checkpoint_discarded", "collect")
    assert gone["kept_episodes"] < 2 and "whole steps" in gone["reason"]
    assert hashes(run) == hashes(twin), difference(run, twin)


@slow
def test_an_unreadable_collect_checkpoint_leaves_the_log_to_decide(twin, tmp_path):
    run = new(tmp_path)
    killed(run, "collect:1:12")
    (run / "day_01" / "collect.partial" / "checkpoint.json").write_bytes(b'{"episo')
    mdarqn("campaign", "resume", "--run", str(run), "--quiet")
    evs = events(run)
    assert "unreadable" in of(evs, "checkpoint_discarded", "collect")[0]["reason"]
    (used,) = of(evs, "checkpoint_resumed", "collect")
    assert used["progress"] == {"episodes": 2, "steps": 8}  # both flushed episodes were whole in the log
    assert hashes(run) == hashes(twin), difference(run, twin)


@slow
def test_a_damaged_published_input_stops_the_stage_in_one_line_and_verify_names_it(twin, tmp_path):
    run = tmp_path / "smoke"
    shutil.copytree(twin, run, symlinks=True)
    for s in ("learn", "update_target", "evaluate"):  # as if the campaign were killed before day 1 learn
        shutil.rmtree(run / "day_01" / s)
    plan = run / "day_01" / "augment" / "plan.npz"
    data = bytearray(plan.read_bytes())
    data[200] ^= 0xFF
    plan.write_bytes(bytes(data))
    before = sorted(p.relative_to(run).as_posix() for p in run.rglob("*"))
    r = mdarqn("campaign", "resume", "--run", str(run), "--quiet", check=False)
    assert r.returncode == 1
    (line,) = r.stderr.strip().splitlines()
    assert line == (f"error: {plan}: damaged (sha256 differs from DONE.json), day 1 augment is needed by day 1 "
                    f"learn; recompute it with `mdarqn day run --day 1 --run {run} --force`")
    assert sorted(p.relative_to(run).as_posix() for p in run.rglob("*")) == before  # nothing started
    r = mdarqn("campaign", "verify", "--run", str(run), check=False)
    assert r.returncode == 1
    assert "damaged: day_01/augment/plan.npz (day 1 augment): sha256 differs from DONE.json" in r.stdout
    assert f"  redo: mdarqn day run --day 1 --run {run} --force" in r.stdout
    mdarqn("day", "run", "--day", "1", "--run", str(run), "--force", "--yes", "--quiet")
    assert hashes(run) == hashes(twin), difference(run, twin)
    assert mdarqn("campaign", "verify", "--run", str(run)).returncode == 0


def test_verify_of_an_intact_campaign_and_of_every_kind_of_damage(twin, tmp_path):
    r = mdarqn("campaign", "verify", "--run", str(twin))
    lines = r.stdout.splitlines()
    assert all(len(line) <= 80 for line in lines[1:])  # the table (line 0 is the run's path)
    assert lines[-1] == "6 of 6 published stages intact"
    run = tmp_path / "smoke"
    shutil.copytree(twin, run, symlinks=True)
    (run / "day_01" / "learn" / "online_gray.safetensors").unlink()
    with open(run / "testset" / "testset.mcap", "r+b") as f:
        f.truncate(1000)
    (run / "day_01" / "evaluate" / "stray.txt").write_text("x")
    (run / "day_01" / "update_target" / "DONE.json").write_text("{")
    collect_done = run / "day_01" / "collect" / "DONE.json"
    collect_done.write_text(collect_done.read_text().replace('"seed": 0', '"seed": 1', 1))
    augment_done = run / "day_01" / "augment" / "DONE.json"
    fp = json.loads(augment_done.read_text())["fingerprint"]
    augment_done.write_text(augment_done.read_text().replace(fp, "0" * 64))  # what learn chains to changed
    r = mdarqn("campaign", "verify", "--run", str(run), check=False)
    assert r.returncode == 1, r.stdout
    out = r.stdout
    assert "damaged: day_01/learn/online_gray.safetensors (day 1 learn): missing" in out
    assert "damaged: testset/testset.mcap (testset): sha256 differs from DONE.json" in out
    assert f"  redo: rm -r {run / 'testset'} && mdarqn campaign resume --run {run}" in out
    assert "damaged: day_01/evaluate/stray.txt (day 1 evaluate): not an output of the stage" in out
    assert "damaged: day_01/update_target/DONE.json (day 1 update_target): unreadable" in out
    assert ("damaged: day_01/collect/DONE.json (day 1 collect): its fingerprint does not match its own config "
            "and inputs") in out
    assert "damaged: day_01/learn/DONE.json (day 1 learn): fingerprint chain broken: inputs augment_1 changed" in out
    assert out.splitlines()[-1] == "0 of 6 published stages intact, 6 damaged"


def _mount_tmpfs(where: Path, size: str) -> None:
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip() or 'mount failed'}): the full-disk "
                    f"test needs root and mount permission")


@slow
@pytest.mark.parametrize("size", ["40M", "100M"])
def test_a_full_disk_fails_in_one_line_and_resumes_to_the_twin(twin, tmp_path, size):
    mnt = tmp_path / "disk"
    _mount_tmpfs(mnt, size)
    try:
        run = new(mnt)
        r = mdarqn("campaign", "run", "--run", str(run), "--quiet", check=False)
        assert r.returncode == 1, r.stderr[-2000:]
        (line,) = r.stderr.strip().splitlines()
        assert line.startswith(f"error: no space left on tmpfs at {mnt} while writing {run}/"), line
        assert line.endswith(f"; free space and run `mdarqn campaign resume --run {run}`"), line
        v = mdarqn("campaign", "verify", "--run", str(run))  # what was published before is intact
        assert "damaged" not in v.stdout and "intact" in v.stdout
        subprocess.run(["mount", "-o", "remount,size=400M", str(mnt)], check=True)
        mdarqn("campaign", "resume", "--run", str(run), "--quiet")
        assert hashes(run) == hashes(twin), difference(run, twin)
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


@slow
def test_a_refused_write_fails_in_one_line_and_resumes_to_the_twin(twin, tmp_path):
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run mdarqn without CAP_DAC_OVERRIDE (a real EACCES)")
    run = new(tmp_path)
    day = run / "day_01"
    day.mkdir()
    day.chmod(0o555)
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet", check=False, wrap=NO_DAC)
    assert r.returncode == 1, r.stderr[-2000:]
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error: permission denied on ") and f"while writing {day}/collect.partial" in line, line
    assert line.endswith(f"; fix the permissions and run `mdarqn campaign resume --run {run}`"), line
    assert list(day.iterdir()) == []
    day.chmod(0o755)
    mdarqn("campaign", "resume", "--run", str(run), "--quiet")
    assert hashes(run) == hashes(twin), difference(run, twin)
