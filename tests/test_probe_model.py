"""`env probe --model mdqn` and `--no-attention`: which of the paper's streams learns the labels, and how far a
trained attention moved from uniform (`predict_with_attention`'s entropy; issue 10)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mdarqn_cli.agent.networks import MDARQNStream, MDQNStream, StreamOutput  # noqa: E402
from mdarqn_cli.evaluation.probe import ProbeData, predict_with_attention, probe, train_stream  # noqa: E402


def steps(n: int = 4) -> ProbeData:
    rng = np.random.default_rng(1)
    return ProbeData(frames={"depth": rng.integers(500, 4000, size=(n, 8, 198, 198), dtype=np.uint16)},
                     best=np.arange(n) % 4, acceptable=[[a] for a in np.arange(n) % 4])


class FixedAttention(torch.nn.Module):
    """A stand-in stream with hand-picked attention weights: state 0 looks at one location at every step, state 1
    spreads evenly over 7 locations at steps 1-4 and over all 49 at steps 5-8."""

    def __init__(self) -> None:
        super().__init__()
        self.attention = torch.nn.Identity()  # it has attention weights, as MDARQN with attention does

    def forward(self, x: torch.Tensor) -> StreamOutput:
        beta = torch.zeros(x.shape[0], 8, 49)
        beta[0, :, 3] = 1.0
        beta[1, :4, :7] = 1 / 7
        beta[1, 4:, :] = 1 / 49
        return StreamOutput(q=torch.zeros(x.shape[0], 8, 4), attention=beta.reshape(-1, 8, 7, 7))


def test_attention_entropy_by_hand():
    data = steps(2)
    probs, ent = predict_with_attention(FixedAttention(), data, "depth", "fp32")
    assert probs.shape == (2, 4) and np.allclose(probs, 0.25)
    # one location: 0 nats; half the steps ln 7, half ln 49: their mean
    assert ent[0] == pytest.approx(0.0, abs=1e-6)
    assert ent[1] == pytest.approx((math.log(7) + math.log(49)) / 2, rel=1e-5)


def test_untrained_attention_is_near_uniform_and_streams_without_it_report_none():
    data = steps(2)
    torch.manual_seed(0)
    _, ent = predict_with_attention(MDARQNStream(), data, "depth", "fp32")
    assert ent == pytest.approx(np.full(2, math.log(49)), abs=1e-3)  # issue 11: 0.0203-0.0205 at initialisation
    assert predict_with_attention(MDARQNStream(attention=False), data, "depth", "fp32")[1] is None
    assert predict_with_attention(MDQNStream(), data, "depth", "fp32")[1] is None


def test_train_stream_builds_the_model_it_is_asked_for():
    data = steps()
    kw = dict(epochs=1, batch=4, lr=1e-3, seed=3, precision="fp32")
    mdqn = train_stream(data, "depth", model="mdqn", **kw)
    plain = train_stream(data, "depth", attention=False, **kw)
    full = train_stream(data, "depth", **kw)
    normed = train_stream(data, "depth", feature_norm=True, **kw)
    assert normed.feature_norm is not None and full.feature_norm is None
    pooled = train_stream(data, "depth", downsample=3, **kw)
    assert pooled.downsample == 3 and full.downsample == 1
    assert pooled.trunk[0].kernel_size == (4, 4) and full.trunk[0].kernel_size == (9, 9)
    assert isinstance(mdqn, MDQNStream)
    assert isinstance(plain, MDARQNStream) and plain.attention is None and full.attention is not None
    # the same seed and steps: without attention the rest of the network starts and moves as with it
    names = {n for n, _ in full.named_parameters()} - {n for n, _ in plain.named_parameters()}
    assert names and all(n.startswith("attention.") for n in names)


def test_probe_refuses_mdqn_without_attention():
    with pytest.raises(ValueError, match="only for mdarqn"):
        probe(32, 1, model="mdqn", attention=False)
    with pytest.raises(ValueError, match="model"):
        probe(32, 1, model="darqn")
    with pytest.raises(ValueError, match="feature_norm only for mdarqn"):
        probe(32, 1, model="mdqn", feature_norm=True)
    with pytest.raises(ValueError, match="downsample and feature_norm only for mdarqn"):
        probe(32, 1, model="mdqn", downsample=2)


@pytest.mark.parametrize("args, message", [
    (["--model", "dqn"], "error: --model must be one of mdarqn, mdqn (got 'dqn')"),
    (["--model", "mdqn", "--no-attention"], "error: --no-attention is for --model mdarqn: MDQN has no attention"),
    (["--model", "mdqn", "--feature-norm"],
     "error: --feature-norm is for --model mdarqn: MDQN has no feature vectors to normalise"),
    (["--downsample", "4"], "error: --downsample must be 1, 2 or 3 (got 4)"),
    (["--model", "mdqn", "--downsample", "3"],
     "error: --downsample is for --model mdarqn: MDQN keeps the authors' full-resolution layers"),
])
def test_cli_refuses_a_bad_model_in_one_line(tmp_path, args, message):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", *args], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [message]


def test_probe_trains_mdqn_as_a_user_runs_it(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--model", "mdqn", "--steps", "32",
                        "--test-steps", "2", "--epochs", "1", "--quiet"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr[-2000:]

    (report,) = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    assert report["model"] == "mdqn" and report["attention"] is False
    assert [x["attention_entropy"] for x in report["per_stream"].values()] == [None, None]
    assert report["downsample"] == 1


def test_probe_trains_a_pooled_stream_as_a_user_runs_it(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--downsample", "3", "--steps", "32",
                        "--test-steps", "2", "--epochs", "1", "--hand-weight", "2.5"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "per MDARQN stream" in r.stdout and "the crop pooled 3x3, hand-out steps weighted 2.5)" in r.stdout
