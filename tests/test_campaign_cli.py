"""The campaign as a user drives it: ablation flags change what runs; day ordering; status; the lock."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import yaml
from cli import (
    assert_gesture_ranking_agrees_with_labels,
    assert_per_label_agrees_with_table1,
    assert_ranking_agrees_with_greedy,
    assert_reward_ties_agree,
)
from safetensors.torch import load_file

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.yaml"


def mdarqn(*args: str, cwd: Path = ROOT, env: dict | None = None) -> subprocess.CompletedProcess:
    e = {**os.environ, "MUJOCO_GL": "egl", **(env or {})}
    e.pop("MDARQN_CRASH_AT", None)
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=e, timeout=600)


def test_mdqn_depth_campaign_trains_mdqn(tmp_path):
    run = tmp_path / "mdqn"
    r = mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "days=1", "--model", "mdqn",
               "--streams", "depth", "--no-augment", "--penalty", "0.5")
    assert r.returncode == 0, r.stderr
    frozen = yaml.safe_load((run / "campaign.yaml").read_text())["config"]
    assert frozen["agent"]["model"] == "mdqn" and frozen["agent"]["streams"] == ["depth"]
    assert frozen["augment"]["enabled"] is False and frozen["reward"]["failure_penalty"] == 0.5
    r = mdarqn("campaign", "run", "--run", str(run), "--quiet")
    assert r.returncode == 0, r.stderr
    state = load_file(str(run / "day_01" / "learn" / "state.safetensors"))
    # MDQN (DESIGN section 4): 8 frames as 8 input channels, conv 16@9x9, Linear(1600, 256), Linear(256, 4)
    shapes = sorted(tuple(v.shape) for k, v in state.items() if k.startswith("depth.online."))
    assert (16, 8, 9, 9) in shapes and (256, 1600) in shapes and (4, 256) in shapes
    assert not any(k.startswith("gray.") for k in state)
    # no augmentation: one centre crop per experience (x0 = (320-198)/2 = 61, y0 = (240-198)/2 = 21)
    import numpy as np
    with np.load(run / "day_01" / "augment" / "plan.npz") as plan:
        assert len(plan["step"]) == 12 and set(plan["x0"]) == {61} and set(plan["y0"]) == {21}
        assert not plan["mirror"].any()
    m = json.loads((run / "day_01" / "evaluate" / "metrics.json").read_text())
    assert set(m["test"]) == {"fused", "depth"} and m["test"]["fused"]["steps"] == 8
    assert m["overlays"]  # panels without an attention map
    # one stream: the fusion passes its raw Q-values through, so the two rankings are the same numbers
    assert m["test"]["fused"]["handshake_ranking"] == m["test"]["depth"]["handshake_ranking"]
    assert_ranking_agrees_with_greedy(m["test"])
    assert_per_label_agrees_with_table1(m["test"])
    assert_gesture_ranking_agrees_with_labels(m["test"])
    # one stream: the gesture leads pass through the fusion unchanged too
    assert m["test"]["fused"]["gesture_ranking"] == m["test"]["depth"]["gesture_ranking"]
    assert_reward_ties_agree(run)
    # a failed handshake costs the configured penalty
    from mdarqn_cli.data.logs import InteractionLogReader
    recs = InteractionLogReader(run / "day_01" / "collect" / "interactions.mcap").records()
    assert all(r["reward"] == -0.5 for r in recs if r["handshake"] == "failure")
    assert all(r["reward"] == 1.0 for r in recs if r["handshake"] == "success")
    # the learn stage counts the handshakes its memory holds: every step whose successor is in the same episode
    exp = [r for r, nxt in zip(recs, recs[1:], strict=False) if nxt["episode"] == r["episode"]]
    learned = json.loads((run / "day_01" / "learn" / "DONE.json").read_text())["metrics"]
    assert learned["memory_experiences"] == len(exp) == learned["experiences"] == 9  # 3 episodes of 4; one row each
    assert learned["memory_handshakes_ok"] == sum(r["handshake"] == "success" for r in exp)
    assert learned["memory_handshakes_failed"] == sum(r["handshake"] == "failure" for r in exp)
    assert learned["draws_per_row"] == round(learned["updates"] * 4 / 9, 3)  # smoke: minibatch 4


def test_day_order_and_campaign_discovery(tmp_path):
    run = tmp_path / "c"
    assert mdarqn("campaign", "new", str(run), "--config", str(SMOKE)).returncode == 0
    r = mdarqn("day", "run", "--day", "2", "--run", str(run))
    assert r.returncode == 2
    assert r.stderr.strip() == (f"error: day 2 needs day 1 done first: run `mdarqn day run --day 1 --run {run}` "
                                f"(or `mdarqn campaign resume --run {run}`)")
    r = mdarqn("day", "run", "--day", "9", "--run", str(run))
    assert r.returncode == 2 and "this campaign has days 1..3" in r.stderr
    # standing inside the campaign directory picks it; $MDARQN_RUN too
    r = mdarqn("campaign", "status", "--json", cwd=run)
    assert r.returncode == 0 and [row["day"] for row in json.loads(r.stdout)] == [1, 2, 3]
    assert mdarqn("campaign", "status", "--json", cwd=tmp_path, env={"MDARQN_RUN": str(run)}).returncode == 0
    r = mdarqn("campaign", "status", cwd=tmp_path)
    assert r.returncode == 2 and "no campaign given" in r.stderr
    r = mdarqn("campaign", "new", str(run), "--config", str(SMOKE))
    assert r.returncode == 2 and "a campaign already exists here" in r.stderr
    r = mdarqn("stage", "run", "learn", "--day", "1", "--run", str(run))
    assert r.returncode == 2 and "needs day 1's collect, which is not done" in r.stderr


def test_second_process_on_a_campaign_is_refused(tmp_path):
    run = tmp_path / "c"
    assert mdarqn("campaign", "new", str(run), "--config", str(SMOKE)).returncode == 0
    holder = subprocess.Popen([sys.executable, "-c", "import sys,time; from mdarqn_cli.protocol.lock import "
                               "CampaignLock; CampaignLock(sys.argv[1]).acquire(); print('held', flush=True); "
                               "time.sleep(60)", str(run)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        r = mdarqn("campaign", "run", "--run", str(run))
        assert r.returncode == 2 and f"in use by pid {holder.pid}" in r.stderr
        assert not (run / "day_01").exists()
    finally:
        holder.kill()
        holder.wait()


def test_recorded_campaign_replays_a_log_and_code_changes_are_refused(tmp_path):
    """A campaign on --env recorded replays a sim log with its counterfactual rewards; a campaign frozen with
    other code is refused with a line naming both fingerprints, and --accept-code-change goes on."""
    sim = tmp_path / "sim"
    assert mdarqn("campaign", "new", str(sim), "--config", str(SMOKE), "--set", "days=1").returncode == 0
    r = mdarqn("stage", "run", "collect", "--day", "1", "--run", str(sim), "--quiet")
    assert r.returncode == 0, r.stderr
    log = sim / "day_01" / "collect" / "interactions.mcap"
    rec = tmp_path / "rec"
    r = mdarqn("campaign", "new", str(rec), "--config", str(SMOKE), "--set", "days=1", "--env", "recorded",
               "--logs", str(log), "--seed", "5")
    assert r.returncode == 0, r.stderr
    r = mdarqn("stage", "run", "collect", "--day", "1", "--run", str(rec), "--quiet")
    assert r.returncode == 0, r.stderr
    from mdarqn_cli.data.logs import InteractionLogReader
    src = InteractionLogReader(log).records()
    got = InteractionLogReader(rec / "day_01" / "collect" / "interactions.mcap").records()
    assert len(got) == len(src) == 12
    for a, b in zip(src, got, strict=True):
        # the recorded world pays what the logged state would have paid for the action taken now
        assert b["reward"] == a["rewards"][b["action"]] and b["oracle"] == a["oracle"]
        assert not b["logged_only"]
    frozen = yaml.safe_load((rec / "campaign.yaml").read_text())
    frozen["code_fingerprint"] = "0" * 64
    (rec / "campaign.yaml").write_text(yaml.safe_dump(frozen))
    r = mdarqn("campaign", "resume", "--run", str(rec))
    assert r.returncode == 2 and "refused" in r.stderr and "000000000000" in r.stderr
    assert "--accept-code-change" in r.stderr
    r = mdarqn("stage", "run", "augment", "--day", "1", "--run", str(rec), "--accept-code-change", "--quiet")
    assert r.returncode == 0, r.stderr
    events = [json.loads(line)["event"] for line in (rec / "events.jsonl").read_text().splitlines()]
    assert "code_change_accepted" in events
