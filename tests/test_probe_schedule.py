"""`env probe --lr / --schedule / --warmup`: Adam's learning rate over a stream's updates (issue 10)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mdarqn_cli.evaluation.probe import ProbeData, learning_rate, train_stream  # noqa: E402


def test_the_cosine_schedule_by_hand():
    assert learning_rate(0, 450, 1e-3) == pytest.approx(1e-3)
    assert learning_rate(225, 450, 1e-3) == pytest.approx(5e-4)
    assert learning_rate(150, 450, 1e-3) == pytest.approx(1e-3 * (1 + 0.5) / 2)  # cos(pi / 3) = 1/2
    assert learning_rate(449, 450, 1e-3) == pytest.approx(1e-3 * (1 - math.cos(math.pi / 450)) / 2)
    assert learning_rate(449, 450, 1e-3) < 1e-7
    assert all(learning_rate(k, 450, 2e-3, "constant") == 2e-3 for k in (0, 225, 449))
    with pytest.raises(ValueError, match="schedule"):
        learning_rate(0, 10, 1e-3, "linear")


def test_the_warm_up_ramps_linearly_then_leaves_the_schedule_alone():
    assert learning_rate(0, 450, 1e-3, "constant", warmup=50) == pytest.approx(1e-3 / 50)
    assert learning_rate(24, 450, 1e-3, "constant", warmup=50) == pytest.approx(5e-4)
    assert learning_rate(49, 450, 1e-3, "constant", warmup=50) == pytest.approx(1e-3)
    assert learning_rate(300, 450, 1e-3, "constant", warmup=50) == pytest.approx(1e-3)
    # under the cosine: the ramp times the cosine's value at that update
    cosine_at_9 = (1 + math.cos(math.pi * 9 / 450)) / 2
    assert learning_rate(9, 450, 1e-3, warmup=50) == pytest.approx(1e-3 * 10 / 50 * cosine_at_9)
    assert learning_rate(225, 450, 1e-3, warmup=50) == pytest.approx(5e-4)
    assert learning_rate(3, 450, 1e-3, warmup=0) == learning_rate(3, 450, 1e-3)


def test_train_stream_takes_its_second_step_at_half_the_rate_under_a_two_update_cosine():
    """Two updates on one minibatch of 8 rendered-size steps. The first update is the same under either schedule
    (both at lr), so the second starts from the same weights, gradient and Adam moments; with the cosine's
    lr (1 + cos(pi / 2)) / 2 = lr / 2 it must move every weight by exactly half the constant schedule's step."""
    rng = np.random.default_rng(0)
    n = 8
    data = ProbeData(frames={"depth": rng.integers(500, 4000, size=(n, 8, 198, 198), dtype=np.uint16)},
                     best=rng.integers(0, 4, size=n), acceptable=[[0]] * n)
    kw = dict(batch=n, lr=1e-3, seed=3, precision="fp32")
    one = train_stream(data, "depth", epochs=1, schedule="constant", **kw).state_dict()
    const = train_stream(data, "depth", epochs=2, schedule="constant", **kw).state_dict()
    cos = train_stream(data, "depth", epochs=2, schedule="cosine", **kw).state_dict()
    assert torch.equal(one["q_head.bias"], train_stream(data, "depth", epochs=1, schedule="cosine", **kw)
                       .state_dict()["q_head.bias"])
    step_const = const["q_head.bias"] - one["q_head.bias"]
    step_cos = cos["q_head.bias"] - one["q_head.bias"]
    assert step_const.abs().min() > 1e-4  # Adam moves every bias by about lr
    assert torch.allclose(step_cos, 0.5 * step_const, rtol=1e-3, atol=1e-8)
    for k in ("trunk.0.weight", "lstm.gates.weight"):
        assert torch.allclose(cos[k] - one[k], 0.5 * (const[k] - one[k]), rtol=1e-2, atol=1e-7)


@pytest.mark.parametrize("args, message", [
    (["--schedule", "linear"], "error: --schedule must be one of cosine, constant (got 'linear')"),
    (["--lr", "0"], "error: --lr must be in (0, 1] (got 0.0)"),
    (["--warmup", "-1"], "error: --warmup must be >= 0 updates (got -1)"),
])
def test_probe_refuses_a_bad_schedule_or_rate_in_one_line(tmp_path, args, message):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", *args], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [message]


def test_chosen_counts_by_hand():
    from mdarqn_cli.evaluation.probe import chosen_counts

    assert chosen_counts(np.array([1, 1, 3, 0, 1])) == [1, 3, 0, 1]
    assert chosen_counts(np.array([], np.int64)) == [0, 0, 0, 0]
