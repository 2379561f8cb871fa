"""RunDir's read-only questions: what report/, sweep/ and cli/ ask instead of opening run files by name."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.events import append_event
from mdarqn_cli.protocol.lock import read_holder
from mdarqn_cli.protocol.rundir import RunDir

HOLD = """
import sys, time
from mdarqn_cli.protocol.lock import CampaignLock
l = CampaignLock(sys.argv[1]); l.acquire(); print("held", flush=True); time.sleep(60)
"""


def test_stage_history_failures_stand_until_a_restart(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    append_event(run.root, "campaign_created", config={})
    append_event(run.root, "stage_started", day=1, stage="collect")
    append_event(run.root, "stage_finished", day=1, stage="collect", seconds=2.5)
    append_event(run.root, "stage_started", day=1, stage="learn")
    append_event(run.root, "stage_failed", day=1, stage="learn", error="boom")
    append_event(run.root, "stage_started", day=2, stage="collect")
    append_event(run.root, "stage_interrupted", day=2, stage="collect", error="KeyboardInterrupt: ")
    append_event(run.root, "stage_started", day=2, stage="collect")  # restarted: no longer failed
    with open(run.root / "events.jsonl", "a") as f:
        f.write('{"event": "stage_fai')  # a torn last line
    h = run.stage_history()
    assert h.failed == {(1, "learn"): "boom"} and h.seconds == {(1, "collect"): 2.5}
    assert [e["event"] for e in run.events()][:2] == ["campaign_created", "stage_started"]
    assert len(run.events()) == 8


def test_stage_states_done_records_and_result_files(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    assert run.stage_state(1, "collect") == "pending" and run.done(1, "collect") is None
    run.partial_dir(1, "collect").mkdir(parents=True)
    assert run.stage_state(1, "collect") == "partial"
    collect = run.stage_dir(1, "collect")
    collect.mkdir()
    (collect / "summary.json").write_text(json.dumps({"steps": 4}))
    assert run.stage_state(1, "collect") == "partial"  # published, DONE.json not yet written
    (collect / "DONE.json").write_text(json.dumps({"fingerprint": "f", "metrics": {"steps": 4}}))
    assert run.stage_state(1, "collect") == "done" and run.done(1, "collect")["metrics"] == {"steps": 4}
    assert run.collect_summary(1) == {"steps": 4} and run.collect_summary(2) is None
    learn = run.stage_dir(1, "learn")
    learn.mkdir()
    (learn / "metrics.jsonl").write_text('{"update": 1}\n{"update": 2}\n{"upd')
    assert run.learn_metrics(1) == [{"update": 1}, {"update": 2}] and run.learn_metrics(3) == []
    evaluate = run.stage_dir(1, "evaluate")
    evaluate.mkdir()
    (evaluate / "metrics.json").write_text('{"test": {"fused": {"accuracy": 0.5}}}')
    assert run.eval_metrics(1) == {"test": {"fused": {"accuracy": 0.5}}}
    (evaluate / "metrics.json").write_text('{"test": ')
    assert run.eval_metrics(1) is None


def test_frozen_config_and_unreadable_campaign_file(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    run.campaign_file.write_text("config:\n  days: 3\nmdarqn_version: 0.1.0\n")
    assert run.exists() and run.frozen() == {"config": {"days": 3}, "mdarqn_version": "0.1.0"}
    run.campaign_file.write_text("config: [unclosed\n")
    with pytest.raises(UserError, match="campaign.yaml: unreadable"):
        run.frozen()


def test_lock_holder_names_a_live_holder_and_forgets_a_killed_one(tmp_path: Path) -> None:
    run = RunDir(tmp_path)
    assert run.lock_holder() is None and read_holder(run.root) == {}
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(run.root)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        assert run.lock_holder() == p.pid and read_holder(run.root)["host"] == os.uname().nodename
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        p.stdout.close()
    assert read_holder(run.root)["pid"] == p.pid  # the note stays; the holder is gone
    assert run.lock_holder() is None
