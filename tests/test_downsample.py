"""`agent.downsample` (a named deviation): the 198x198 crop mean-pooled k x k before a trunk sized for it, the
7x7 grid of attention locations kept; the paper's network, its initialisation, fingerprints and weights untouched."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.networks import FEATURES, GRID, MDARQNStream, conv_trunk
from mdarqn_cli.config import ConfigError, resolve
from mdarqn_cli.protocol.stages.common import agent_slice


@pytest.mark.parametrize("k", [1, 2, 3])
def test_every_trunk_gives_the_papers_seven_by_seven_grid(k: int):
    out = conv_trunk(k)(torch.zeros(1, 1, 198 // k, 198 // k))
    assert out.shape == (1, FEATURES, GRID, GRID)
    q = MDARQNStream(downsample=k)(torch.rand(2, 8, 198, 198))
    assert q.q.shape == (2, 8, 4) and q.attention.shape == (2, 8, GRID, GRID)


def test_the_papers_trunk_is_its_four_convolutions():
    # paper Fig. 2 / the authors' code: 16@9x9 s3, 32@8x8 s2, 64@7x7 s2, 256@6x6 s1
    convs = [m for m in conv_trunk() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size[0], c.stride[0], c.padding[0]) for c in convs] == [
        (16, 9, 3, 0), (32, 8, 2, 0), (64, 7, 2, 0), (256, 6, 1, 0)]
    torch.manual_seed(5)
    a = MDARQNStream().state_dict()
    torch.manual_seed(5)
    b = MDARQNStream(downsample=1).state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[n], b[n]) for n in a)  # the same initial weights


def test_a_pooled_stream_sees_only_each_blocks_mean():
    """Mean pooling: moving pixels within a k x k block leaves the Q-values as they were; the paper's network,
    which sees every pixel, tells the two inputs apart."""
    torch.manual_seed(0)
    x = torch.rand(1, 8, 198, 198)
    blocks = x.reshape(1, 8, 66, 3, 66, 3)
    shuffled = blocks.flip(3).flip(5).reshape(1, 8, 198, 198)  # each 3x3 block's pixels mirrored in place
    assert not torch.equal(x, shuffled)
    with torch.no_grad():
        pooled = MDARQNStream(downsample=3)
        assert torch.allclose(pooled(x).q, pooled(shuffled).q, atol=1e-6)
        paper = MDARQNStream()
        assert not torch.allclose(paper(x).q, paper(shuffled).q, atol=1e-6)


def test_config_fingerprint_and_validation():
    assert "downsample" not in agent_slice(resolve(None))["agent"]  # campaigns from before the key still match
    assert agent_slice(resolve(None, overrides=["agent.downsample=3"]))["agent"]["downsample"] == 3
    for bad in ("4", "0", "true", "1.5"):
        with pytest.raises(ConfigError, match="agent.downsample"):
            resolve(None, overrides=[f"agent.downsample={bad}"])
    with pytest.raises(ConfigError, match="agent.downsample"):
        resolve(None, overrides=["agent.model=mdqn", "agent.downsample=2"])


def test_weights_of_a_pooled_network_are_refused_by_the_papers(tmp_path: Path):
    pooled = DualStreamAgent(streams=["depth"], downsample=3)
    pooled.save_weights(tmp_path / "w")
    with pytest.raises(ValueError, match="downsample"):
        DualStreamAgent(streams=["depth"]).load_weights(tmp_path / "w")
    with pytest.raises(ValueError, match="downsample"):
        DualStreamAgent(streams=["depth"], downsample=2).load_weights(tmp_path / "w")
    DualStreamAgent(streams=["depth"], downsample=3).load_weights(tmp_path / "w")


def test_the_summary_names_it():
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=["agent.downsample=3"]).to_dict(), days=[])
    assert paper_setting_differences(run) == ["the crop pooled 3x3 before a smaller trunk"]


@pytest.mark.parametrize("k, macs", [
    # by hand, output positions x kernel area x in x out channels per convolution, one frame:
    # 64^2*81*1*16 + 29^2*64*16*32 + 12^2*49*32*64 + 7^2*36*64*256 (the paper's)
    (1, 64**2 * 81 * 16 + 29**2 * 64 * 16 * 32 + 12**2 * 49 * 32 * 64 + 7**2 * 36 * 64 * 256),
    # 48^2*25*16 + 23^2*16*16*32 + 10^2*25*32*64 + 7^2*16*64*256
    (2, 48**2 * 25 * 16 + 23**2 * 16 * 16 * 32 + 10**2 * 25 * 32 * 64 + 7**2 * 16 * 64 * 256),
    # 32^2*16*16 + 15^2*16*16*32 + 7^2*9*32*64 + 7^2*9*64*256
    (3, 32**2 * 16 * 16 + 15**2 * 16 * 16 * 32 + 7**2 * 9 * 32 * 64 + 7**2 * 9 * 64 * 256),
])
def test_trunk_cost_by_hand(k: int, macs: int):
    """What makes the deviation worth having: 76.2 M multiply-adds a frame for the paper's trunk, 10.2 M at k 3."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc:
        conv_trunk(k)(torch.zeros(1, 1, 198 // k, 198 // k))
    assert fc.get_total_flops() == 2 * macs
