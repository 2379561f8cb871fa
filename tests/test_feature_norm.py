"""`agent.feature_norm` (issue 11's named deviation): the trunk's feature vectors a_l are layer-normalised
before eq. 6's attention and the LSTM see them; the paper's network, fingerprints and weights are untouched."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.networks import FEATURES, GRID, MDARQNStream
from mdarqn_cli.config import ConfigError, resolve
from mdarqn_cli.protocol.stages.common import agent_slice


def _features_seen_by_attention(net: MDARQNStream, x: torch.Tensor) -> torch.Tensor:
    seen = []
    handle = net.attention.register_forward_pre_hook(lambda _m, args: seen.append(args[0]))
    with torch.no_grad():
        net(x)
    handle.remove()
    return torch.stack(seen, 1)  # [B, 8, 49, D]: the a_l of each step


def test_attention_sees_each_feature_vector_with_zero_mean_and_unit_variance():
    torch.manual_seed(0)
    x = torch.rand(2, 8, 198, 198)
    net = MDARQNStream(feature_norm=True)
    a = _features_seen_by_attention(net, x)
    assert a.shape == (2, 8, GRID * GRID, FEATURES)
    # LayerNorm at initialisation (gain 1, bias 0): per location, mean 0 and (biased) variance v / (v + 1e-5)
    raw = net.trunk(x.reshape(16, 1, 198, 198)).flatten(2).transpose(1, 2).reshape(2, 8, 49, FEATURES)
    v = raw.var(-1, unbiased=False)
    assert torch.allclose(a.mean(-1), torch.zeros(()), atol=1e-5)
    assert torch.allclose(a.var(-1, unbiased=False), v / (v + 1e-5), rtol=1e-3, atol=1e-4)
    # the paper's network feeds the raw features, about 1e-2 in size at PyTorch's default initialisation
    plain = MDARQNStream()
    plain.load_state_dict({k: v for k, v in net.state_dict().items() if not k.startswith("feature_norm.")})
    b = _features_seen_by_attention(plain, x)
    assert torch.equal(b, raw.detach())
    assert b.abs().mean() < 0.1 < a.abs().mean()


def test_the_paper_network_has_no_new_parameters_and_its_fingerprint_is_unchanged():
    assert not any(k.startswith("feature_norm") for k in MDARQNStream().state_dict())
    assert "feature_norm" not in agent_slice(resolve(None))["agent"]  # campaigns from before the key still match
    assert agent_slice(resolve(None, overrides=["agent.feature_norm=true"]))["agent"]["feature_norm"] is True
    with pytest.raises(ConfigError, match="agent.feature_norm"):
        resolve(None, overrides=["agent.model=mdqn", "agent.feature_norm=true"])


def test_weights_of_a_normalised_network_are_refused_by_the_papers(tmp_path: Path):
    normed = DualStreamAgent(streams=["depth"], feature_norm=True)
    normed.save_weights(tmp_path / "w")
    with pytest.raises(ValueError, match="feature_norm"):
        DualStreamAgent(streams=["depth"]).load_weights(tmp_path / "w")
    DualStreamAgent(streams=["depth"], feature_norm=True).load_weights(tmp_path / "w")


def test_the_summary_names_it():
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=["agent.feature_norm=true"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["trunk features layer-normalised"]
