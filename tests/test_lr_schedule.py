"""`learn.lr_schedule: cosine` (issue 11's named deviation): within each day the learning rate falls as half a
cosine from `learn.lr` to nearly 0; the paper's fixed rate, its fingerprints and its updates are untouched. And a
campaign frozen before a schema key existed opens with that key's default."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
import yaml

from mdarqn_cli.agent.day import lr_scale
from mdarqn_cli.agent.learner import StreamLearner
from mdarqn_cli.agent.networks import MDARQNStream
from mdarqn_cli.config import ConfigError, resolve
from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.campaign import Campaign, config_fingerprint
from mdarqn_cli.protocol.stages.learn import config_slice


def test_the_scale_is_half_a_cosine_over_the_day_by_hand():
    assert [lr_scale(k, 800) for k in (0, 100, 799)] == [1.0, 1.0, 1.0]  # constant: the paper's rate
    assert lr_scale(0, 800, "cosine") == 1.0
    assert lr_scale(400, 800, "cosine") == pytest.approx(0.5, abs=1e-12)  # cos(pi / 2) = 0
    assert lr_scale(200, 800, "cosine") == pytest.approx((1 + math.sqrt(0.5)) / 2, abs=1e-12)
    last = lr_scale(799, 800, "cosine")
    assert 0 < last < 1e-5  # (1 - cos(pi / 800)) / 2 = 3.9e-6: the day's last update barely moves
    scales = [lr_scale(k, 800, "cosine") for k in range(800)]
    assert all(a > b for a, b in zip(scales[:-1], scales[1:], strict=True))
    with pytest.raises(ValueError, match="lr_schedule"):
        lr_scale(0, 800, "linear")
    with pytest.raises(ValueError, match="outside"):
        lr_scale(800, 800, "cosine")


def _moved(scale: float) -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    net = MDARQNStream(downsample=3)
    learner = StreamLearner(net, lr=1e-3, gamma=0.0, optimizer="adam")
    before = {k: v.detach().clone() for k, v in learner.online.named_parameters()}
    learner.lr_scale = scale
    torch.manual_seed(1)
    learner.update({"s": torch.rand(3, 8, 198, 198), "a": torch.tensor([0, 2, 3]), "r": torch.tensor([1.0, 0, -1])})
    return {k: v.detach() - before[k] for k, v in learner.online.named_parameters()}


def test_an_update_moves_the_weights_in_proportion_to_the_scale():
    """Adam's first step is lr * scale * g / (|g| + eps) per weight: half the scale, half the move."""
    full, half = _moved(1.0), _moved(0.5)
    for k in full:
        assert torch.allclose(half[k], 0.5 * full[k], rtol=1e-4, atol=2e-8), k  # fp32 weights near 0.1: ulp 7e-9
    assert max(float(v.abs().max()) for v in full.values()) > 1e-4


def test_config_and_fingerprint():
    assert "lr_schedule" not in config_slice(resolve(None), 1)["learn"]  # the paper's: fingerprints still hold
    assert config_slice(resolve(None, overrides=["learn.lr_schedule=cosine"]), 1)["learn"]["lr_schedule"] == "cosine"
    with pytest.raises(ConfigError, match="learn.lr_schedule"):
        resolve(None, overrides=["learn.lr_schedule=step"])
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=["learn.lr_schedule=cosine"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["the learning rate annealed to 0 over each day"]


def _freeze_without(run: Path, section: str, key: str, value=None) -> None:
    """Rewrite campaign.yaml as older code would have frozen it: without `section.key` (or, given a value, with an
    extra key no schema has), its fingerprint recomputed so that it reads as frozen, not as edited."""
    frozen = yaml.safe_load((run / "campaign.yaml").read_text())
    if value is None:
        del frozen["config"][section][key]
    else:
        frozen["config"][section][key] = value
    frozen["config_fingerprint"] = config_fingerprint(frozen["config"])
    (run / "campaign.yaml").write_text(yaml.safe_dump(frozen, sort_keys=False))


def test_a_campaign_frozen_before_a_key_existed_opens_with_its_default(tmp_path: Path):
    Campaign.new(tmp_path / "old", resolve("smoke"))
    _freeze_without(tmp_path / "old", "learn", "lr_schedule")
    _freeze_without(tmp_path / "old", "agent", "dueling")
    c = Campaign.open(tmp_path / "old")
    assert c.cfg.learn.lr_schedule == "constant" and c.cfg.agent.dueling is False
    # a key the schema no longer has is still refused, in one line
    Campaign.new(tmp_path / "newer", resolve("smoke"))
    _freeze_without(tmp_path / "newer", "learn", "warp_drive", value=True)
    with pytest.raises(UserError, match="warp_drive"):
        Campaign.open(tmp_path / "newer")


def test_a_learning_day_runs_update_k_at_lr_times_the_cosine(tmp_path: Path):
    """Each update of a real day over a logged memory runs at lr (1 + cos(pi k / K)) / 2, K = passes x
    mini_buffer / minibatch; the paper's day runs every update at lr."""
    import numpy as np

    from mdarqn_cli.agent.agent import DualStreamAgent
    from mdarqn_cli.agent.day import LearningDay
    from mdarqn_cli.data.augment import make_plan
    from mdarqn_cli.data.replay import ReplayMemory
    from tests.test_replay import write_log

    write_log(tmp_path / "day1.mcap", 1, [0] * 12)
    memory = ReplayMemory(capacity=100)
    memory.add_day(tmp_path / "day1.mcap", make_plan(np.arange(12), augment=False, rng=np.random.default_rng(0)))
    try:
        for schedule, want in (("constant", [1e-3] * 6),
                               ("cosine", [1e-3 * (1 + math.cos(math.pi * k / 6)) / 2 for k in range(6)])):
            agent = DualStreamAgent(model="mdqn", seed=4, precision="fp32", streams=("depth",), lr=1e-3,
                                    optimizer="adam")
            day = LearningDay(agent, memory, passes=3, mini_buffer=4, minibatch=2, rng=np.random.default_rng(2),
                              depth_max_mm=4000, lr_schedule=schedule)
            seen = [agent.learners["depth"].optimizer.param_groups[0]["lr"] for _ in day.run()]
            assert seen == pytest.approx(want, rel=1e-12, abs=0), schedule
        with pytest.raises(ValueError, match="lr_schedule"):
            LearningDay(agent, memory, passes=1, mini_buffer=2, minibatch=1, rng=np.random.default_rng(0),
                        depth_max_mm=4000, lr_schedule="warm")
    finally:
        memory.close()
