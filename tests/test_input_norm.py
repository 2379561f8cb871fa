"""`agent.input_norm` (a named deviation): each stream's input is standardised by fixed per-modality constants
before the trunk sees it; the paper's network, its fingerprints and its weights files are untouched."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.networks import INPUT_STATS, MDARQNStream, MDQNStream, make_stream
from mdarqn_cli.config import resolve
from mdarqn_cli.protocol.stages.common import agent_slice


def _first_layer_input(net: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    seen = []
    first = net.trunk[0] if isinstance(net, MDARQNStream) else net.features[0]
    handle = first.register_forward_pre_hook(lambda _m, args: seen.append(args[0]))
    with torch.no_grad():
        net(x)
    handle.remove()
    return seen[0]


@pytest.mark.parametrize("model", ["mdarqn", "mdqn"])
@pytest.mark.parametrize("modality", ["gray", "depth"])
def test_the_first_layer_sees_the_input_standardised_by_the_modality_constants(model: str, modality: str):
    torch.manual_seed(0)
    x = torch.rand(2, 8, 198, 198)
    normed = make_stream(model, input_norm=modality)
    plain = make_stream(model)
    plain.load_state_dict(normed.state_dict())  # no new parameter or buffer: the same keys
    mean, std = INPUT_STATS[modality]
    got = _first_layer_input(normed, x)
    # computed by hand: (x - mean) / std, laid out as the first layer takes it
    want = ((x - mean) / std).reshape(16, 1, 198, 198) if model == "mdarqn" else (x - mean) / std
    assert torch.allclose(got, want, atol=1e-5)
    assert torch.equal(_first_layer_input(plain, x), x.reshape_as(got))  # the paper's input is untouched
    with torch.no_grad():
        assert torch.allclose(normed(x).q, plain((x - mean) / std).q, atol=1e-5)
        assert not torch.allclose(normed(x).q, plain(x).q, atol=1e-4)


def test_grey_is_spread_far_less_than_depth_which_is_why_it_is_standardised():
    # the constants' documented reading (networks.INPUT_STATS): grey's spread is a fraction of depth's
    assert INPUT_STATS["gray"][1] < 0.5 * INPUT_STATS["depth"][1]
    assert all(0 < m < 1 and 0 < s < 1 for m, s in INPUT_STATS.values())


def test_an_unknown_modality_is_refused():
    with pytest.raises(ValueError, match="input_norm"):
        MDARQNStream(input_norm="rgb")
    with pytest.raises(ValueError, match="input_norm"):
        MDQNStream(input_norm="colour")


def test_the_paper_network_fingerprint_is_unchanged_and_the_variant_has_its_own():
    assert "input_norm" not in agent_slice(resolve(None))["agent"]  # campaigns from before the key still match
    assert agent_slice(resolve(None, overrides=["agent.input_norm=true"]))["agent"]["input_norm"] is True


def test_the_agent_standardises_each_stream_by_its_own_modality():
    agent = DualStreamAgent(input_norm=True)
    assert agent.learners["gray"].online.input_stats == INPUT_STATS["gray"]
    assert agent.learners["depth"].online.input_stats == INPUT_STATS["depth"]
    assert agent.learners["depth"].target.input_stats == INPUT_STATS["depth"]
    assert DualStreamAgent().learners["gray"].online.input_stats is None


def test_weights_of_a_standardised_network_are_refused_by_the_papers(tmp_path: Path):
    normed = DualStreamAgent(streams=["depth"], input_norm=True)
    normed.save_weights(tmp_path / "w")
    with pytest.raises(ValueError, match="input_norm"):
        DualStreamAgent(streams=["depth"]).load_weights(tmp_path / "w")
    DualStreamAgent(streams=["depth"], input_norm=True).load_weights(tmp_path / "w")


def test_the_summary_names_it():
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=["agent.input_norm=true"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["inputs standardised"]
