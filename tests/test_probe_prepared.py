"""A pooled stream's frames kept as its trunk's input (`gather(prepare=...)`, `networks.prepare_frames`): the same
network outputs and the same training as from the crops, in a fraction of the memory."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mdarqn_cli.agent.networks import FRAME_STD_FLOOR, MDARQNStream, prepare_frames  # noqa: E402
from mdarqn_cli.evaluation.probe import ProbeData, gather, inputs, predict, train_stream  # noqa: E402


def test_prepare_frames_standardises_each_frame_then_pools_it_by_hand():
    x = torch.rand(1, 8, 198, 198)
    p = prepare_frames(x, True, 3)
    assert p.shape == (1, 8, 66, 66)
    f = x[0, 5]
    z = (f - f.mean()) / (f.std() + FRAME_STD_FLOOR)  # the frame standardised by its own mean and spread
    assert torch.allclose(p[0, 5, 2, 7], z[6:9, 21:24].mean(), atol=1e-5)  # pooled cell (2, 7): rows 6-8, cols 21-23
    assert torch.allclose(prepare_frames(x, False, 3)[0, 1, 0, 0], x[0, 1, :3, :3].mean(), atol=1e-6)
    assert torch.equal(prepare_frames(x, False, 1), x)


@pytest.mark.parametrize("input_norm", [False, True])
def test_a_stream_on_prepared_frames_outputs_what_it_outputs_on_the_crops(input_norm):
    torch.manual_seed(0)
    net = MDARQNStream(input_norm=input_norm, downsample=3).eval()
    x = torch.rand(3, 8, 198, 198)
    with torch.no_grad():
        a, b = net(x), net(prepare_frames(x, input_norm, 3), prepared=True)
    assert torch.equal(a.q, b.q) and torch.equal(a.attention, b.attention)
    with pytest.raises(ValueError, match="prepared"):
        net(x, prepared=True)


def test_prepared_gather_holds_the_crops_trunk_input_and_trains_the_same_stream():
    """One world of 25 steps gathered twice, as crops and prepared: frames equal to prepare_frames of the crops,
    four times less memory for depth, and one epoch of training gives the same weights and predictions."""
    seeds = [712_345]
    crops = gather(seeds, 25, workers=1)
    spec = {"gray": (True, 3), "depth": (False, 3)}
    prepared = gather(seeds, 25, workers=1, prepare=spec)
    assert prepared.prepared == spec and crops.prepared == {}
    assert np.array_equal(crops.best, prepared.best) and crops.acceptable == prepared.acceptable
    for m, (norm, k) in spec.items():
        want = prepare_frames(inputs(crops.frames[m], m, np.arange(25)), norm, k).numpy()
        assert prepared.frames[m].dtype == np.float32 and prepared.frames[m].shape == (25, 8, 66, 66)
        np.testing.assert_array_equal(prepared.frames[m], want)
    assert crops.frames["depth"].nbytes / prepared.frames["depth"].nbytes == pytest.approx(4.5)

    def trained(data: ProbeData, m: str):
        return train_stream(data, m, epochs=1, batch=8, lr=1e-3, seed=3, precision="fp32", target="acceptable",
                            input_norm=True, downsample=3)

    for m in ("gray", "depth"):
        a, b = trained(crops, m), trained(prepared, m)
        for (name, pa), pb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
            assert torch.equal(pa, pb), name
        np.testing.assert_array_equal(predict(a, crops, m, "fp32"), predict(b, prepared, m, "fp32"))


def test_prepared_frames_refuse_another_network_and_a_shift():
    rng = np.random.default_rng(0)
    data = ProbeData(frames={"depth": rng.random((8, 8, 66, 66), dtype=np.float32)}, best=np.zeros(8, np.int64),
                     acceptable=[[0]] * 8, prepared={"depth": (False, 3)})
    with pytest.raises(ValueError, match="prepared"):
        train_stream(data, "depth", epochs=1, batch=8, lr=1e-3, seed=0, precision="fp32", downsample=2)
    with pytest.raises(ValueError, match="shift"):
        train_stream(data, "depth", epochs=1, batch=8, lr=1e-3, seed=0, precision="fp32", downsample=3, shift=2)
