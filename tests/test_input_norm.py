"""`agent.input_norm` (a named deviation): each grey frame is standardised by its own mean and spread before the
trunk sees it; the paper's network, its fingerprints and its weights files are untouched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.networks import FRAME_STD_FLOOR, MDARQNStream, make_stream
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
def test_the_first_layer_sees_each_frame_standardised_by_its_own_statistics(model: str):
    torch.manual_seed(0)
    x = torch.rand(2, 8, 198, 198) * torch.rand(2, 8, 1, 1)  # frames of different contrast
    normed = make_stream(model, input_norm=True)
    plain = make_stream(model)
    plain.load_state_dict(normed.state_dict())  # no new parameter or buffer: the same keys
    got = _first_layer_input(normed, x).reshape(2, 8, 198, 198).double()
    # computed by hand, frame by frame, in float64 with numpy
    xs = x.double().numpy()
    for b in range(2):
        for t in range(8):
            f = xs[b, t]
            want = (f - f.mean()) / (f.std(ddof=1) + FRAME_STD_FLOOR)
            assert np.allclose(got[b, t].numpy(), want, atol=1e-4)
    assert torch.equal(_first_layer_input(plain, x).reshape_as(x), x)  # the paper's input is untouched


def test_a_brighter_scene_gives_the_same_q_values_only_with_it():
    torch.manual_seed(1)
    x = torch.rand(2, 8, 198, 198) * 0.6
    normed, plain = make_stream("mdarqn", input_norm=True), make_stream("mdarqn")
    plain.load_state_dict(normed.state_dict())
    with torch.no_grad():
        assert torch.allclose(normed(x + 0.3).q, normed(x).q, atol=1e-5)  # the lighting's level cancels
        assert not torch.allclose(plain(x + 0.3).q, plain(x).q, atol=1e-4)


def test_the_agent_standardises_the_grey_stream_only():
    agent = DualStreamAgent(input_norm=True)
    assert agent.learners["gray"].online.input_norm and agent.learners["gray"].target.input_norm
    assert not agent.learners["depth"].online.input_norm  # depth's absolute values are the distance cue
    assert not DualStreamAgent().learners["gray"].online.input_norm


def test_the_paper_network_fingerprint_is_unchanged_and_the_variant_has_its_own():
    assert "input_norm" not in agent_slice(resolve(None))["agent"]  # campaigns from before the key still match
    assert agent_slice(resolve(None, overrides=["agent.input_norm=true"]))["agent"]["input_norm"] is True


def test_weights_of_a_standardised_network_are_refused_by_the_papers(tmp_path: Path):
    normed = DualStreamAgent(streams=["gray"], input_norm=True)
    normed.save_weights(tmp_path / "w")
    with pytest.raises(ValueError, match="input_norm"):
        DualStreamAgent(streams=["gray"]).load_weights(tmp_path / "w")
    DualStreamAgent(streams=["gray"], input_norm=True).load_weights(tmp_path / "w")


def test_the_summary_names_it():
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=["agent.input_norm=true"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["inputs standardised"]
