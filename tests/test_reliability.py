"""`agent.fusion_weights: handshake_auc` (a named deviation, `agent.reliability`): each stream is weighted in the
fusion by how well its Q(s, handshake) told the memory's taken handshakes from the refused ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mdarqn_cli.agent.agent import STREAM_WEIGHTS_KEY, DualStreamAgent
from mdarqn_cli.agent.fusion import fuse
from mdarqn_cli.agent.reliability import stream_reliability, weight_from_auc
from mdarqn_cli.config import resolve
from mdarqn_cli.data.augment import make_plan
from mdarqn_cli.data.logs import InteractionLogWriter
from mdarqn_cli.data.replay import ReplayMemory
from mdarqn_cli.evaluation.metrics import rank_auc
from mdarqn_cli.protocol.stages.common import agent_slice


def t(*rows: list[float]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float32)


def test_weighted_fusion_by_hand():
    # sum: [1,1,1,1] -> .25 each; [1,2,3,4] -> .1 .2 .3 .4. Weights 1:3 -> .25/4 + 3 x (.1 .2 .3 .4)/4.
    got = fuse(t([1, 1, 1, 1]), t([1, 2, 3, 4]), weights=(1.0, 3.0))
    torch.testing.assert_close(got, t([0.1375, 0.2125, 0.2875, 0.3625]), rtol=0, atol=1e-6)
    # a weight of 0 leaves the other stream's normalised values alone
    torch.testing.assert_close(fuse(t([9, 1, 1, 1]), t([1, 2, 3, 4]), weights=(0.0, 0.5)), t([0.1, 0.2, 0.3, 0.4]))
    # equal weights, and two zeros, are the paper's 1/2 each, bit for bit
    paper = fuse(t([1, 5, 2, 4]), t([-1, 2, 0.5, 3]))
    assert torch.equal(fuse(t([1, 5, 2, 4]), t([-1, 2, 0.5, 3]), weights=(0.3, 0.3)), paper)
    assert torch.equal(fuse(t([1, 5, 2, 4]), t([-1, 2, 0.5, 3]), weights=(0.0, 0.0)), paper)
    with pytest.raises(ValueError, match=">= 0"):
        fuse(t([1, 1, 1, 1]), t([1, 2, 3, 4]), weights=(-1.0, 1.0))
    with pytest.raises(ValueError, match=">= 0"):
        fuse(t([1, 1, 1, 1]), t([1, 2, 3, 4]), weights=(float("nan"), 1.0))


def test_rank_auc_and_the_weight_by_hand():
    # positives 0.9, 0.5; negatives 0.5, 0.1: pairs (0.9 > 0.5), (0.9 > 0.1), (0.5 = 0.5: 1/2), (0.5 > 0.1) -> 3.5/4
    assert rank_auc([0.9, 0.5, 0.5, 0.1], [True, True, False, False]) == pytest.approx(0.875)
    assert rank_auc([0.2, 0.2, 0.2], [True, False, False]) == pytest.approx(0.5)  # blind: all ties
    assert rank_auc([0.2, 0.3], [True, True]) is None
    assert weight_from_auc(0.875) == pytest.approx(0.75) and weight_from_auc(0.5) == 0.0
    assert weight_from_auc(0.3) == 0.0 and weight_from_auc(None) == 0.0  # worse than chance: no say


def _handshake_log(path: Path, rewards: list[float]) -> None:
    """A day whose every step offers a hand, with the given outcomes; step i's frames all equal 20 i + 10
    (grey) and 500 + 300 i mm (depth), so that the states differ."""
    with InteractionLogWriter(path, {"day": "1"}) as w:
        for i, r in enumerate(rewards):
            gray = np.full((8, 240, 320), 20 * i + 10, np.uint8)
            depth = np.full((8, 240, 320), 500 + 300 * i, np.uint16)
            w.write_step({"day": 1, "step": i, "episode": 0, "action": 3, "greedy": False, "reward": r,
                          "logged_only": False}, gray, depth)


def test_a_blind_stream_gets_no_weight_and_a_ranking_one_its_auc(tmp_path: Path):
    """The grey stream's Q head is made blind (zero weights: the same Q in every state): AUC 0.5, weight 0. The
    depth stream's AUC is counted pair by pair from its own step-8 Q(s, handshake) on the memory's 7 handshakes
    (the day's last step has no successor, so it is not one)."""
    rewards = [1.0, -1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 0.0]  # the last step ends the day: not an experience
    path = tmp_path / "day.mcap"
    _handshake_log(path, rewards)
    memory = ReplayMemory(capacity=100)
    memory.add_day(path, make_plan(np.arange(len(rewards)), augment=False, rng=np.random.default_rng(0)))
    assert [ok for _, _, ok in memory.handshakes()] == [True, False, False, True, False, True, False]
    agent = DualStreamAgent(fusion_weights="handshake_auc", seed=3)
    with torch.no_grad():
        head = agent.learners["gray"].online.q_head
        head.weight.zero_()
        head.bias.copy_(torch.tensor([0.1, 0.2, 0.3, 0.4]))
    got = stream_reliability(agent, memory, depth_max_mm=4000, batch_size=3)
    assert got["gray"]["auc"] == pytest.approx(0.5) and got["gray"]["weight"] == 0.0
    assert got["gray"]["handshakes"] == 7 and got["gray"]["successes"] == 3
    # depth: its own Q(s, handshake) on the 7 states, ranked by hand (pairwise, not by rank_auc)
    obs = {m: np.stack([memory.frames(0, i, m) for i in range(7)]) for m in ("gray", "depth")}
    _, q, _ = agent.q_values(obs, depth_max_mm=4000)
    qs = q["depth"][:, 3]
    ok = np.array([True, False, False, True, False, True, False])
    pairs = [(1.0 if a > b else 0.5 if a == b else 0.0) for a in qs[ok] for b in qs[~ok]]
    assert got["depth"]["auc"] == pytest.approx(sum(pairs) / len(pairs))
    assert got["depth"]["weight"] == pytest.approx(max(0.0, 2 * sum(pairs) / len(pairs) - 1))


def test_the_agent_fuses_by_its_stream_weights_and_keeps_them_in_its_state():
    agent = DualStreamAgent(fusion_weights="handshake_auc", seed=1)
    rng = np.random.default_rng(0)
    obs = {"gray": rng.integers(0, 256, (4, 8, 240, 320), dtype=np.uint8),
           "depth": rng.integers(500, 4000, (4, 8, 240, 320), dtype=np.uint16)}
    equal, q, _ = agent.q_values(obs)
    assert STREAM_WEIGHTS_KEY not in agent.state()  # a day-1 agent: the paper's 1/2 each until it has learnt
    torch.testing.assert_close(torch.from_numpy(equal), fuse(torch.from_numpy(q["gray"]), torch.from_numpy(q["depth"])))
    agent.set_stream_weights({"gray": 0.0, "depth": 0.6})
    weighted, q, _ = agent.q_values(obs)
    np.testing.assert_array_equal(weighted.argmax(1), q["depth"].argmax(1))  # the grey stream has no say
    state = agent.state()
    assert state[STREAM_WEIGHTS_KEY].tolist() == [0.0, 0.6]
    again = DualStreamAgent(fusion_weights="handshake_auc", seed=1)
    again.load_state(state)
    assert again.stream_weights == {"gray": 0.0, "depth": 0.6}
    np.testing.assert_array_equal(again.q_values(obs)[0], weighted)
    del state[STREAM_WEIGHTS_KEY]
    again.load_state(state)  # a state from before the key: 1/2 each
    assert again.stream_weights is None
    with pytest.raises(ValueError, match="one weight >= 0 per stream"):
        agent.set_stream_weights({"depth": 1.0})
    # an agent of the paper's fusion ignores weights in a state (a campaign forked back to it) and refuses new ones
    paper = DualStreamAgent(seed=1)
    paper.load_state({**state, STREAM_WEIGHTS_KEY: torch.tensor([0.0, 0.6], dtype=torch.float64)})
    assert paper.stream_weights is None and STREAM_WEIGHTS_KEY not in paper.state()
    np.testing.assert_array_equal(paper.q_values(obs)[0], equal)
    with pytest.raises(ValueError, match="1/2 each"):
        paper.set_stream_weights({"gray": 0.0, "depth": 1.0})
    with pytest.raises(ValueError, match="fusion weights"):
        DualStreamAgent(fusion_weights="auc")


def test_the_papers_fingerprint_is_unchanged_and_the_summary_names_it():
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    assert "fusion_weights" not in agent_slice(resolve(None))["agent"]
    cfg = resolve("paper", overrides=["agent.fusion_weights=handshake_auc"])
    assert agent_slice(cfg)["agent"]["fusion_weights"] == "handshake_auc"
    run = RunData(root=Path("x"), config=cfg.to_dict(), days=[])
    assert paper_setting_differences(run) == ["streams fused by their handshake AUC"]


def test_a_campaign_fuses_day_2_by_day_1s_stream_weights(tmp_path: Path):
    """End to end: the learn stage scores each stream on its memory's handshakes and stores the weights in the
    agent's state; day 2's collection acts on (w_gray sum_norm(q_gray) + w_depth sum_norm(q_depth)) / (w_gray +
    w_depth), recomputed here from the logged per-stream Q-values by the paper's division (DESIGN.md section 4)."""
    import json
    import os
    import subprocess
    import sys

    from safetensors.torch import load_file

    from mdarqn_cli.data.logs import InteractionLogReader

    root = Path(__file__).resolve().parents[1] / "mdarqn_cli"
    run = tmp_path / "rel"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("MDARQN_CRASH_AT", None)
    for args in (["campaign", "new", str(run), "--config", str(root / "experiments" / "smoke.yaml"), "--set",
                  "days=2", "--set", "seed=2", "--set", "collect.steps_per_day=[40]", "--set",
                  "agent.fusion_weights=handshake_auc"],
                 ["campaign", "run", "--run", str(run), "--quiet"]):
        r = subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True, env=env,
                           timeout=600)
        assert r.returncode == 0, r.stderr
    learned = json.loads((run / "day_01" / "learn" / "DONE.json").read_text())["metrics"]
    # seed 2: 1 success and 12 failures, so the AUCs exist
    assert learned["memory_handshakes_ok"] >= 1 and learned["memory_handshakes_failed"] >= 1
    w = {m: learned[f"{m}_fusion_weight"] for m in ("gray", "depth")}
    for m in w:
        assert w[m] == pytest.approx(max(0.0, 2 * learned[f"{m}_fusion_auc"] - 1))
    assert w["gray"] != w["depth"]  # seed 2: 0 and 0.667, so the weighted fusion is not the paper's here
    state = load_file(str(run / "day_01" / "learn" / "state.safetensors"))
    assert state[STREAM_WEIGHTS_KEY].tolist() == [w["gray"], w["depth"]]

    def sum_norm(q: np.ndarray) -> np.ndarray:
        q = q.astype(np.float64)
        return q / q.sum() if q.min() > 0 else (q - q.min() + 1e-6) / (q - q.min() + 1e-6).sum()

    recs = InteractionLogReader(run / "day_02" / "collect" / "interactions.mcap").records()
    total = w["gray"] + w["depth"]
    a, b = (w["gray"] / total, w["depth"] / total) if total > 0 else (0.5, 0.5)
    for rec in recs:
        want = a * sum_norm(np.array(rec["q"]["gray"])) + b * sum_norm(np.array(rec["q"]["depth"]))
        np.testing.assert_allclose(rec["q_fused"], want, atol=1e-5)
    # the report's learning table shows each stream's weight and AUC
    from mdarqn_cli.report.rundata import read_run
    from mdarqn_cli.report.tables import learning_table

    table = learning_table(read_run(run))
    col = table.columns.index("depth fusion weight (AUC)")
    assert table.rows[0][col] == f"{w['depth']:.3f} ({learned['depth_fusion_auc']:.3f})"
