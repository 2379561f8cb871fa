"""`agent.dueling` (issue 11's named deviation): MDARQN's Q head split into a value V(s) and four advantages,
Q = V + A - mean(A) (Wang et al. 2016); the paper's network, fingerprints and weights are untouched."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.learner import StreamLearner
from mdarqn_cli.agent.networks import HIDDEN, MDARQNStream, dueling_q, make_stream
from mdarqn_cli.bench.reference import reference_q
from mdarqn_cli.config import ConfigError, resolve
from mdarqn_cli.protocol.stages.common import agent_slice


def test_the_head_adds_the_value_to_the_centred_advantages_by_hand():
    net = MDARQNStream(dueling=True, downsample=3)
    with torch.no_grad():
        net.q_head.weight.zero_()
        net.q_head.bias.copy_(torch.tensor([1.0, 2.0, 3.0, 6.0]))  # mean 3: advantages -2, -1, 0, 3
        net.value_head.weight.zero_()
        net.value_head.weight[0, 0] = 0.5
        net.value_head.bias.fill_(-1.0)
    h = torch.zeros(2, HIDDEN)
    h[1, 0] = 4.0  # V = -1 + 0.5 * 4 = 1 for the second row, -1 for the first
    q = dueling_q(net, h)
    assert torch.allclose(q, torch.tensor([[-3.0, -2.0, -1.0, 2.0], [-1.0, 0.0, 1.0, 4.0]]))


def test_the_mean_over_actions_is_the_value_in_every_state_and_step():
    torch.manual_seed(1)
    net = MDARQNStream(dueling=True, downsample=3)
    x = torch.rand(3, 8, 198, 198)
    out = net(x)
    seen = []
    handle = net.value_head.register_forward_hook(lambda _m, _a, v: seen.append(v))
    with torch.no_grad():
        net(x)
    handle.remove()
    v = torch.stack(seen, 1).squeeze(-1)  # [B, 8]: V at each of the 8 steps
    assert out.q.shape == (3, 8, 4)
    assert torch.allclose(out.q.mean(-1), v, atol=1e-6)


def test_the_papers_head_is_unchanged_and_shares_every_initial_weight():
    torch.manual_seed(7)
    plain = make_stream("mdarqn", downsample=3)
    torch.manual_seed(7)
    duel = make_stream("mdarqn", downsample=3, dueling=True)
    assert not any(k.startswith("value_head") for k in plain.state_dict())
    shared = {k: v for k, v in duel.state_dict().items() if not k.startswith("value_head.")}
    assert shared.keys() == plain.state_dict().keys()
    assert all(torch.equal(v, plain.state_dict()[k]) for k, v in shared.items())  # value_head built last
    with pytest.raises(ValueError, match="dueling"):
        make_stream("mdqn", dueling=True)


def test_the_bench_reference_follows_the_dueling_head():
    torch.manual_seed(2)
    net = MDARQNStream(dueling=True)
    x = torch.rand(2, 8, 198, 198)
    with torch.no_grad():
        assert torch.allclose(net(x).q, reference_q(net, x), atol=1e-5)


def test_a_td_error_on_one_action_moves_the_value_that_all_four_share():
    """With the paper's head a TD error on action 0 reaches only row 0 of the Q head; with the dueling head it
    also moves V, so every action's Q follows (here: the trunk, attention and LSTM frozen to isolate the head)."""
    torch.manual_seed(3)
    x = torch.rand(4, 8, 198, 198)
    batch = {"s": x, "a": torch.zeros(4, dtype=torch.int64), "r": torch.full((4,), 1.0)}
    moved = {}
    for dueling in (False, True):
        torch.manual_seed(4)
        net = MDARQNStream(dueling=dueling, downsample=3)
        for name, p in net.named_parameters():
            p.requires_grad_(name.startswith(("q_head", "value_head")))
        learner = StreamLearner(net, lr=1e-2, gamma=0.0, optimizer="adam")
        with torch.no_grad():
            before = learner.online(x).q[:, -1]
        learner.update(batch)
        with torch.no_grad():
            moved[dueling] = learner.online(x).q[:, -1] - before
    assert (moved[False][:, 0] > 0).all() and torch.allclose(moved[False][:, 1:], torch.zeros(()), atol=1e-6)
    assert (moved[True][:, 0] > 0).all()  # the taken action rises most
    assert (moved[True][:, 1:].abs() > 1e-4).all()  # and the others move with the shared value


def test_config_fingerprint_weights_and_report():
    assert "dueling" not in agent_slice(resolve(None))["agent"]  # campaigns from before the key still match
    assert agent_slice(resolve(None, overrides=["agent.dueling=true"]))["agent"]["dueling"] is True
    with pytest.raises(ConfigError, match="agent.dueling"):
        resolve(None, overrides=["agent.model=mdqn", "agent.dueling=true"])
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=["agent.dueling=true"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["a dueling Q head"]


def test_weights_of_a_dueling_network_are_refused_by_the_papers(tmp_path: Path):
    duel = DualStreamAgent(streams=["depth"], dueling=True, downsample=3)
    duel.save_weights(tmp_path / "w")
    with pytest.raises(ValueError, match="dueling"):
        DualStreamAgent(streams=["depth"], downsample=3).load_weights(tmp_path / "w")
    again = DualStreamAgent(streams=["depth"], dueling=True, downsample=3, seed=5)
    again.load_weights(tmp_path / "w")
    w = again.learners["depth"].online.value_head.weight
    assert torch.equal(w, duel.learners["depth"].online.value_head.weight)
