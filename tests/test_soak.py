"""The randomised kill soak (issue 12): smoke campaigns SIGKILLed (the whole process group, collect workers
included, as a power cut would) at random instants in every stage, each kill followed by a plain resume,
until the campaign completes. The final artifacts must be byte-identical to an uninterrupted twin and the
journal must show every resume re-entering only the interrupted stage.

Two campaigns: fp32 and bf16, both collecting with 2 worker processes and checkpointing learn every 2
updates; each twin runs uninterrupted with ONE collect process, so the soak also holds parallel collect to
the serial bytes. Kill instants: a target stage is chosen in campaign order; once events.jsonl shows it
started, the process group is killed after a random delay drawn uniformly over the twin's duration of that
stage (twice that for parallel collect, whose workers start first; days 2 and 3's collect from the instant
its first episode is checkpointed); a target that a kill missed (the stage finished first) is tried again.
After a collect kill that left whole episodes, the resume's collect is killed while it rewrites the log
prefix (as soon as `interactions.mcap.resume` exists, after a random 0-3 ms).
Seeds are printed: MDARQN_SOAK_SEED=N replays a run's choices.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli import ROOT, SMOKE, events, hashes, mdarqn

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                                 reason="kills two smoke campaigns 20+ times (about 10 minutes on 2 cores): "
                                        "set MDARQN_SLOW=1")]

COMMON = ("--set", "learn.checkpoint_every=2")
CAMPAIGNS = {"fp32": ("--set", "precision=fp32"), "bf16": ("--set", "precision=bf16")}
#: (day, stage) in campaign order; 0 is the test set (made before day 1's evaluate)
ORDER = [(1, "collect"), (1, "augment"), (1, "learn"), (1, "update_target"), (0, "testset"), (1, "evaluate"),
         *[(d, s) for d in (2, 3) for s in ("collect", "augment", "learn", "update_target", "evaluate")]]
TARGETS = [(1, "collect"), (1, "learn"), (1, "update_target"), (0, "testset"), (1, "evaluate"), (2, "collect"),
           (2, "augment"), (2, "learn"), (2, "update_target"), (2, "evaluate"), (3, "collect"), (3, "learn")]
TRIES = 3  # kills aimed at one target before moving on
#: collect with 2 spawned workers takes longer than the serial twin's (the workers start first): delays span more
SPAN = {"collect": 2.0}
#: collect targets killed at a random instant after their first whole episode (so the resume has a log prefix to
#: rewrite, and is killed while it does)
AFTER_AN_EPISODE = {(2, "collect"), (3, "collect")}


class Journal:
    """events.jsonl read incrementally (a torn last line waits for its end)."""

    def __init__(self, run: Path) -> None:
        self.path, self.pos, self.events = run / "events.jsonl", 0, []

    def poll(self) -> list[dict]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self.pos)
            data = f.read()
        end = data.rfind(b"\n") + 1
        self.pos += end
        new = [json.loads(line) for line in data[:end].splitlines() if line.strip()]
        self.events += new
        return new


def interrupted(evs: list[dict]) -> tuple[int, str] | None:
    """The stage that was running at the kill (started, not finished), or None (killed between stages)."""
    finished = {(e["day"], e["stage"]) for e in evs if e["event"] == "stage_finished"}
    started = [(e["day"], e["stage"]) for e in evs if e["event"] == "stage_started"]
    return started[-1] if started and started[-1] not in finished else None


def durations(run: Path) -> dict[tuple[int, str], float]:
    return {(e["day"], e["stage"]): e["seconds"] for e in events(run) if e["event"] == "stage_finished"}


def start(run: Path, err) -> subprocess.Popen:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("MDARQN_CRASH_AT", None)
    return subprocess.Popen([sys.executable, "-m", "mdarqn_cli", "campaign", "run", "--run", str(run), "--quiet"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)


def kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the whole group: collect's workers die with their parent
    except ProcessLookupError:
        pass
    proc.wait()


def stage_dir(run: Path, day: int, stage: str) -> Path:
    return run / "testset" if stage == "testset" else run / f"day_{day:02d}" / stage


def soak(run: Path, twin_seconds: dict, rng: random.Random, log: list[dict], label: str) -> None:
    """Kill `run` at random instants, aimed at TARGETS in turn, resuming after each kill, until it completes."""
    journal = Journal(run)
    targets = list(TARGETS)
    rewrites = 0  # log-rewrite kills tried in this campaign (at most 3)
    rewrite_next = False
    err_path = run.parent / "stderr.txt"
    while True:
        targets = [t for t in targets if not (stage_dir(run, *t) / "DONE.json").exists()]
        target = targets[0] if targets else None
        with open(err_path, "wb") as err:
            proc = start(run, err)
        t_start = time.monotonic()
        rewrite = rewrite_next and target is not None and target[1] == "collect"
        kind = "log-rewrite" if rewrite else "random"
        seen_at, started_at, delay = None, None, 0.0
        watch = stage_dir(run, *target).with_name(f"{target[1]}.partial") if target else run
        while proc.poll() is None:
            for e in journal.poll():
                if e["event"] == "stage_started" and (e["day"], e["stage"]) == target and seen_at is None:
                    started_at = time.monotonic()
                    if target not in AFTER_AN_EPISODE or rewrite:
                        seen_at = started_at
                        delay = rng.uniform(0.0, twin_seconds[target] * SPAN.get(target[1], 1.0))
            if target in AFTER_AN_EPISODE and not rewrite and seen_at is None and started_at is not None and \
                    (watch / "checkpoint.json").exists():
                seen_at = time.monotonic()  # a whole episode is in the log: kill within the rest of the day
                delay = rng.uniform(0.0, twin_seconds[target] * SPAN["collect"] / 2)
            if seen_at is not None:
                waited = time.monotonic() - seen_at
                if rewrite and (watch / "interactions.mcap.resume").exists():
                    time.sleep(rng.uniform(0.0, 0.003))
                    break
                if rewrite and waited >= 3 * twin_seconds[target]:  # the rewrite came and went unseen: kill
                    break
                if not rewrite and waited >= delay:
                    break
            time.sleep(0.001 if rewrite else 0.005)
        if proc.poll() is not None:  # the campaign completed before the kill
            assert proc.returncode == 0, err_path.read_text()[-3000:]
            journal.poll()
            return
        kill(proc)
        journal.poll()
        hit = interrupted(journal.events)
        was_done = hit is not None and (stage_dir(run, *hit) / "DONE.json").exists()
        rec = {"campaign": label, "target": list(target) if target else None, "kind": kind,
               "interrupted": list(hit) if hit else None, "done_at_kill": was_done,
               "after_start_s": round(time.monotonic() - t_start, 3),
               "into_stage_s": round(time.monotonic() - started_at, 3) if started_at else None,
               "events_at_kill": len(journal.events),
               "rewriting": rewrite and (watch / "interactions.mcap.resume").exists()}
        log.append(rec)
        print(f"kill {len(log)}: {json.dumps(rec)}", flush=True)
        if rewrite:
            rewrites += 1
            rewrite_next = not rec["rewriting"] and rewrites < 3
            continue
        if hit is not None and hit[1] == "collect" and (watch / "checkpoint.json").exists() and rewrites < 3 and \
                not any(r["rewriting"] for r in log if r["campaign"] == label):
            rewrite_next = True  # the next resume's collect: killed while it rewrites the log prefix
            continue
        tries = sum(1 for r in log if r["campaign"] == label and r["target"] == rec["target"])
        if (hit is not None and list(hit) == rec["target"]) or tries >= TRIES:
            targets.pop(0)


def check_journal(run: Path, kills: list[dict]) -> None:
    """Each resume re-enters the interrupted stage first (or, where the kill came after its DONE.json, the
    next one) and never starts a stage that had finished."""
    evs = events(run)
    cuts = [k["events_at_kill"] for k in kills] + [len(evs)]
    for k, (lo, hi) in zip(kills, zip(cuts, cuts[1:], strict=False), strict=False):
        finished = {(e["day"], e["stage"]) for e in evs[:lo] if e["event"] == "stage_finished"}
        again = [(e["day"], e["stage"]) for e in evs[lo:hi] if e["event"] == "stage_started"]
        assert not set(again) & finished, (k, again)
        if k["interrupted"] and not k["done_at_kill"] and again:
            assert again[0] == tuple(k["interrupted"]), (k, again)
    finished = [(e["day"], e["stage"]) for e in evs if e["event"] == "stage_finished"]
    assert len(finished) == len(set(finished))  # no stage finished twice (a kill after DONE.json: not once)


def test_randomised_kill_soak(tmp_path):
    seed = int(os.environ.get("MDARQN_SOAK_SEED", "0")) or random.SystemRandom().randrange(1, 2**31)
    print(f"soak seed {seed} (replay with MDARQN_SOAK_SEED={seed})", flush=True)
    rng = random.Random(seed)
    t0 = time.monotonic()
    kills: list[dict] = []
    resumed: dict[str, int] = {}
    discarded = 0
    for label, extra in CAMPAIGNS.items():
        twin = tmp_path / f"twin_{label}" / "smoke"
        mdarqn("campaign", "new", str(twin), "--config", str(SMOKE), *COMMON, *extra, "--set", "collect.workers=1")
        mdarqn("campaign", "run", "--run", str(twin), "--quiet")
        run = tmp_path / f"soak_{label}" / "smoke"
        mdarqn("campaign", "new", str(run), "--config", str(SMOKE), *COMMON, *extra, "--set", "collect.workers=2")
        mine: list[dict] = []
        soak(run, durations(twin), rng, mine, label)
        kills += mine
        assert hashes(run) == hashes(twin), label
        check_journal(run, mine)
        for e in events(run):
            if e["event"] == "checkpoint_resumed":
                resumed[e["stage"]] = resumed.get(e["stage"], 0) + 1
            discarded += e["event"] == "checkpoint_discarded"
    per_stage: dict[str, int] = {}
    for k in kills:
        name = k["interrupted"][1] if k["interrupted"] else "between stages"
        per_stage[name] = per_stage.get(name, 0) + 1
    summary = {"seed": seed, "kills": len(kills), "per_stage": per_stage,
               "log_rewrite_kills": sum(k["rewriting"] for k in kills),
               "checkpoints_resumed": resumed, "checkpoints_discarded": discarded,
               "wall_s": round(time.monotonic() - t0, 1)}
    print(f"soak summary {json.dumps(summary)}", flush=True)
    if os.environ.get("MDARQN_SOAK_REPORT"):
        Path(os.environ["MDARQN_SOAK_REPORT"]).write_text(json.dumps({"summary": summary, "kills": kills}, indent=1))
    assert len(kills) >= 20
    assert {"collect", "learn", "update_target", "evaluate", "testset"} <= set(per_stage), per_stage
    assert summary["log_rewrite_kills"] >= 1, kills
