"""`agent.weight_average` (issue 11's named deviation): the robot acts with an average of the online weights over
the updates, alpha_k = max(1/H, 1/k) after update k (Polyak & Juditsky 1992; Nikishin et al. 2018), while learning
and the target network stay the paper's. Checked against averages computed by hand from each update's weights."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.learner import StreamLearner
from mdarqn_cli.agent.networks import make_stream
from mdarqn_cli.config import ConfigError, resolve
from mdarqn_cli.protocol.stages.common import agent_slice, build_agent


def _learner(h: int) -> StreamLearner:
    torch.manual_seed(5)
    return StreamLearner(make_stream("mdarqn", downsample=3), lr=1e-3, gamma=0.0, average_updates=h)


def _batches(n: int) -> list[dict[str, torch.Tensor]]:
    g = torch.Generator().manual_seed(9)
    return [{"s": torch.rand(2, 8, 198, 198, generator=g), "a": torch.tensor([0, 3]),
             "r": torch.tensor([1.0, -1.0])} for _ in range(n)]


def _weights(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


@pytest.mark.parametrize("h", [2, 3])
def test_the_average_is_the_mean_then_an_exponential_average_by_hand(h):
    learner = _learner(h)
    seen = []
    for batch in _batches(4):
        learner.update(batch)
        seen.append(_weights(learner.online))
    avg = _weights(learner.average)
    for k in avg:
        t = [w[k].double() for w in seen]
        if h == 2:  # alpha 1, 1/2, 1/2, 1/2
            want = ((t[0] + t[1]) / 2 + t[2]) / 2 / 2 + t[3] / 2
        else:  # alpha 1, 1/2, 1/3 (the mean of three), then 1/3
            want = (t[0] + t[1] + t[2]) / 3 * (2 / 3) + t[3] / 3
        assert torch.allclose(avg[k].double(), want, atol=1e-6), k
    assert not torch.equal(avg["q_head.weight"], seen[-1]["q_head.weight"])


def test_learning_and_the_target_are_the_papers_and_h0_is_the_papers_learner():
    plain, averaged = _learner(0), _learner(3)
    assert plain.average is None and plain.acting is plain.online
    assert averaged.acting is averaged.average
    for batch in _batches(3):
        assert plain.update(batch)["td_loss"] == averaged.update(batch)["td_loss"]
    for k, v in plain.online.state_dict().items():
        assert torch.equal(v, averaged.online.state_dict()[k])
        assert torch.equal(plain.target.state_dict()[k], averaged.target.state_dict()[k])
    assert not any(k.startswith("average.") for k in plain.state())
    assert {k for k in averaged.state() if not k.startswith("average.")} == set(plain.state())


def test_a_resumed_learner_continues_the_same_average():
    batches = _batches(4)
    whole = _learner(3)
    for b in batches:
        whole.update(b)
    first = _learner(3)
    for b in batches[:2]:
        first.update(b)
    resumed = _learner(3)
    resumed.load_state(first.state())
    for b in batches[2:]:
        resumed.update(b)
    for k, v in whole.average.state_dict().items():
        assert torch.equal(v, resumed.average.state_dict()[k]), k


def test_a_state_without_an_average_starts_it_at_the_online_weights():
    plain = _learner(0)
    plain.update(_batches(1)[0])
    averaged = _learner(800)
    averaged.load_state(plain.state())
    for k, v in plain.online.state_dict().items():
        assert torch.equal(averaged.average.state_dict()[k], v)
    with pytest.raises(ValueError, match="unexpected keys"):
        plain.load_state(averaged.state())  # an averaged state does not fit a paper learner


def test_the_agent_acts_and_is_scored_with_the_averaged_weights():
    agent = DualStreamAgent(streams=["depth"], downsample=3, lr=1e-3, gamma=0.0, weight_average=2)
    rng = np.random.default_rng(0)
    obs = {"depth": rng.integers(0, 4000, (3, 8, 240, 320), dtype=np.uint16)}
    before, _, _ = agent.q_values(obs)
    for batch in _batches(2):
        agent.update({"depth": batch})
    fused, per, _ = agent.q_values(obs)
    learner = agent.learners["depth"]
    x = agent._inputs(obs["depth"], "depth", 4000)
    with torch.no_grad():
        q_avg = learner.average(x).q[:, -1].numpy()
        q_online = learner.online(x).q[:, -1].numpy()
    assert np.allclose(per["depth"], q_avg, atol=1e-6)
    assert not np.allclose(per["depth"], q_online, atol=1e-4)
    assert not np.allclose(before, fused)
    assert agent.config["weight_average"] == 2
    with pytest.raises(ValueError, match="average"):
        DualStreamAgent(streams=["depth"], downsample=3).save_weights("/nonexistent/x", which="average")


def test_config_validates_it_and_the_papers_fingerprint_is_unchanged():
    cfg = resolve("paper-sim")
    assert cfg.agent.weight_average == 0
    assert "weight_average" not in agent_slice(cfg)["agent"]
    on = resolve("paper-sim", ["agent.weight_average=1600"])
    assert agent_slice(on)["agent"]["weight_average"] == 1600
    assert build_agent(on).learners["depth"].average_updates == 1600
    for bad in ("-1", "true", "0.5"):
        with pytest.raises(ConfigError, match="weight_average"):
            resolve("paper-sim", [f"agent.weight_average={bad}"])


def test_the_report_names_the_deviation():
    from pathlib import Path

    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", ["agent.weight_average=800"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["acting with the online weights averaged over 800 updates"]


@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="runs a smoke campaign end to end (about 25-35 s on 2 cores; in the slow tier since "
                           "2026-12-25, when the default tier reached 568 s of its 10 minutes); set MDARQN_SLOW=1 "
                           "(CI runs it)")
def test_a_campaign_collects_and_is_evaluated_with_the_averaged_weights(tmp_path):
    """A real (smoke-sized) two-day depth campaign: the learn stage keeps the average in its state and writes it
    beside the online weights; day 2's collection logs the Q of the averaged network, and the evaluate stage
    scores it."""
    import json

    from safetensors.torch import load_file

    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.evaluation.metrics import table1_metrics
    from mdarqn_cli.protocol.stages.common import load_agent
    from tests.cli import SMOKE, mdarqn

    run = tmp_path / "avg"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "days=2", "--set", "agent.weight_average=3",
           "--streams", "depth")
    mdarqn("campaign", "run", "--run", str(run), "--quiet")
    learn = run / "day_01" / "learn"
    state = load_file(str(learn / "state.safetensors"))
    avg = load_file(str(learn / "average_depth.safetensors"))
    online = load_file(str(learn / "online_depth.safetensors"))
    assert avg.keys() == online.keys()
    assert all(torch.equal(v, state[f"depth.average.{k}"]) for k, v in avg.items())
    assert any(not torch.equal(v, online[k]) for k, v in avg.items())  # 4 updates: the average lags the online net
    cfg = resolve(SMOKE, ["days=2", "agent.weight_average=3", "agent.streams=[depth]"])
    agent = load_agent(cfg, learn / "state.safetensors")
    reader = InteractionLogReader(run / "testset" / "testset.mcap")
    obs = {"depth": np.stack([reader.frames(i, "depth") for i in range(len(reader))])}
    _, per, _ = agent.q_values(obs, depth_max_mm=cfg.depth_max_mm)
    acceptable = [list(r["oracle"]["acceptable"]) for r in reader.records()]
    m = json.loads((run / "day_01" / "evaluate" / "metrics.json").read_text())["test"]["depth"]
    assert m["accuracy"] == table1_metrics([int(a) for a in per["depth"].argmax(1)], acceptable)["accuracy"]
    learner = agent.learners["depth"]
    with torch.no_grad():
        x = agent._inputs(obs["depth"], "depth", cfg.depth_max_mm)
        by_hand = {"average": learner.average(x).q[:, -1].numpy(), "online": learner.online(x).q[:, -1].numpy()}
    assert np.allclose(per["depth"], by_hand["average"], atol=1e-6)
    assert np.abs(by_hand["average"] - by_hand["online"]).max() > 1e-4
    day2 = InteractionLogReader(run / "day_02" / "collect" / "interactions.mcap")
    with torch.no_grad():
        x = agent._inputs(day2.frames(0, "depth")[None], "depth", cfg.depth_max_mm)
        want = learner.average(x).q[0, -1].numpy()
    assert np.allclose(day2.records()[0]["q"]["depth"], want, atol=1e-6)


# --- agent.average_days: the mean of the last k day-end online networks ---------------------------------------


def _days_learner(k: int) -> StreamLearner:
    torch.manual_seed(5)
    return StreamLearner(make_stream("mdarqn", downsample=3), lr=1e-3, gamma=0.0, average_days=k)


def test_the_acting_weights_are_the_mean_of_the_last_k_day_ends_by_hand():
    learner = _days_learner(3)
    init = _weights(learner.online)
    assert all(torch.equal(v, init[k]) for k, v in learner.acting.state_dict().items())  # day 1 acts with init
    ends = []
    for day_batches in (_batches(2), _batches(1), _batches(2), _batches(1)):
        before = _weights(learner.acting)
        for b in day_batches:
            learner.update(b)
        assert all(torch.equal(v, before[k]) for k, v in learner.acting.state_dict().items())  # not within a day
        learner.close_day()
        ends.append(_weights(learner.online))
        want = {k: sum(e[k].double() for e in ends[-3:]) / len(ends[-3:]) for k in init}
        for k, v in learner.acting.state_dict().items():
            assert torch.allclose(v.double(), want[k], atol=1e-6), k
    assert len(learner.day_ends) == 3


def test_day_ends_survive_a_resume_and_learning_is_the_papers():
    whole, resumed, plain = _days_learner(2), _days_learner(2), _learner(0)
    for b in _batches(2):
        whole.update(b)
        plain.update(b)
    whole.close_day()
    resumed.load_state(whole.state())
    assert len(resumed.day_ends) == 1
    for b in _batches(1):
        for learner in (whole, resumed, plain):
            learner.update(b)
    whole.close_day()
    resumed.close_day()
    for k, v in whole.acting.state_dict().items():
        assert torch.equal(v, resumed.acting.state_dict()[k]), k
    for k, v in plain.online.state_dict().items():
        assert torch.equal(v, whole.online.state_dict()[k]), k
    with pytest.raises(ValueError, match="unexpected keys"):
        plain.load_state(whole.state())
    with pytest.raises(ValueError, match="choose one"):
        StreamLearner(make_stream("mdarqn", downsample=3), average_updates=800, average_days=3)


def test_config_and_report_for_average_days():
    from pathlib import Path

    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    assert "average_days" not in agent_slice(resolve("paper-sim"))["agent"]
    on = resolve("paper", ["agent.average_days=3"])
    assert agent_slice(on)["agent"]["average_days"] == 3
    assert build_agent(on).learners["depth"].average_days == 3
    for bad in (["agent.average_days=-1"], ["agent.average_days=true"],
                ["agent.average_days=3", "agent.weight_average=800"]):
        with pytest.raises(ConfigError, match="average_days"):
            resolve("paper", bad)
    run = RunData(root=Path("x"), config=on.to_dict(), days=[])
    assert paper_setting_differences(run) == ["acting with the mean of the last 3 day-end online networks"]


@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="runs a smoke campaign end to end (about 25-35 s on 2 cores; in the slow tier since "
                           "2026-12-25, when the default tier reached 568 s of its 10 minutes); set MDARQN_SLOW=1 "
                           "(CI runs it)")
def test_a_campaign_acts_with_the_mean_of_its_day_end_networks(tmp_path):
    """A real three-day smoke campaign with k = 2: day 3's acting weights are the mean of the online weights
    files that days 2 and 3 wrote, and day 3's evaluation scores them."""
    import json

    from safetensors.torch import load_file

    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.evaluation.metrics import table1_metrics
    from mdarqn_cli.protocol.stages.common import load_agent
    from tests.cli import SMOKE, mdarqn

    run = tmp_path / "days"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "agent.average_days=2", "--streams", "depth")
    mdarqn("campaign", "run", "--run", str(run), "--quiet")
    online = {d: load_file(str(run / f"day_{d:02d}" / "learn" / "online_depth.safetensors")) for d in (1, 2, 3)}
    avg = load_file(str(run / "day_03" / "learn" / "average_depth.safetensors"))
    for k, v in avg.items():
        assert torch.allclose(v.double(), (online[2][k].double() + online[3][k].double()) / 2, atol=1e-7), k
    assert any(not torch.equal(v, online[3][k]) for k, v in avg.items())
    day1 = load_file(str(run / "day_01" / "learn" / "average_depth.safetensors"))
    assert all(torch.equal(v, online[1][k]) for k, v in day1.items())  # one day end: the day's own network
    cfg = resolve(SMOKE, ["agent.average_days=2", "agent.streams=[depth]"])
    agent = load_agent(cfg, run / "day_03" / "learn" / "state.safetensors")
    reader = InteractionLogReader(run / "testset" / "testset.mcap")
    x = agent._inputs(np.stack([reader.frames(i, "depth") for i in range(len(reader))]), "depth", cfg.depth_max_mm)
    net = make_stream("mdarqn")
    net.load_state_dict(avg)
    with torch.no_grad():
        chosen = [int(a) for a in net(x).q[:, -1].argmax(1)]
    acceptable = [list(r["oracle"]["acceptable"]) for r in reader.records()]
    m = json.loads((run / "day_03" / "evaluate" / "metrics.json").read_text())["test"]["depth"]
    assert m["accuracy"] == table1_metrics(chosen, acceptable)["accuracy"]
