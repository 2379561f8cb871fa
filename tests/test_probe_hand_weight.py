"""`env probe --hand-weight W`: the steps TPR counts as positives weigh W times the others in the loss (issue 10)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mdarqn_cli.evaluation.probe import (  # noqa: E402
    ProbeData,
    acceptable_mask,
    acceptable_nll,
    hand_weights,
    train_stream,
)


def test_weighted_acceptable_nll_by_hand():
    logits = torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, math.log(3.0)]])
    mask = torch.from_numpy(acceptable_mask([[3], [3]]))
    # row 1: P(handshake) = 1/4; row 2: 3 / (3 + 3) = 1/2; weights 3 and 1: (3 ln 4 + ln 2) / 4
    expected = (3 * math.log(4) + math.log(2)) / 4
    w = torch.tensor([3.0, 1.0])
    assert acceptable_nll(logits, mask, w).item() == pytest.approx(expected, rel=1e-6)
    # equal weights, whatever their size, are the unweighted mean
    assert acceptable_nll(logits, mask, torch.tensor([5.0, 5.0])).item() == pytest.approx(
        (math.log(4) + math.log(2)) / 2, rel=1e-6)


def test_hand_weights_mark_tprs_positives():
    data = ProbeData(frames={}, best=np.array([3, 0, 1, 3]), acceptable=[[3], [0, 3], [1], [0]])
    # acceptable: a positive wherever a handshake is acceptable (Table I's TPR), whatever the best action
    assert hand_weights(data, "acceptable", 2.5).tolist() == [2.5, 2.5, 1.0, 1.0]
    # best: where the handshake is the best action
    assert hand_weights(data, "best", 4.0).tolist() == [4.0, 1.0, 1.0, 4.0]


def _steps(n: int, seed: int) -> np.ndarray:
    """n pooled depth steps as the probe's prepared frames are: float32 [n, 8, 66, 66] in [0, 1]."""
    return np.random.default_rng(seed).random((n, 8, 66, 66), dtype=np.float32)


@pytest.mark.parametrize("target", ["acceptable", "best"])
def test_a_weight_of_two_is_the_step_counted_twice(target):
    """One Adam update on 4 steps, the hand-out one weighted 2, equals (to rounding) the update on the same 4
    steps with that step given twice, unweighted: the weighted mean is (2 l_1 + l_2 + l_3 + l_4) / 5 either way.
    Adam's first step is about lr * g / |g| per weight, so where a gradient is near 0 rounding moves it: within 1 %
    of lr, against the 2 lr by which the unweighted update differs (measured: 4e-6 and 2e-3 at lr 1e-3)."""
    frames = _steps(4, 0)
    best, acc = np.array([3, 0, 1, 2]), [[3], [0], [1, 2], [2]]
    weighted = ProbeData(frames={"depth": frames}, best=best, acceptable=acc, prepared={"depth": (False, 3)})
    twice = ProbeData(frames={"depth": np.concatenate([frames[:1], frames])}, best=np.concatenate([best[:1], best]),
                      acceptable=[acc[0], *acc], prepared={"depth": (False, 3)})
    kw = {"epochs": 1, "lr": 1e-3, "seed": 3, "precision": "fp32", "target": target, "downsample": 3}
    init = train_stream(weighted, "depth", **{**kw, "epochs": 0}, batch=4).state_dict()
    a = train_stream(weighted, "depth", batch=4, hand_weight=2.0, **kw).state_dict()
    b = train_stream(twice, "depth", batch=5, **kw).state_dict()
    plain = train_stream(weighted, "depth", batch=4, **kw).state_dict()
    moved = [k for k in init if not torch.equal(init[k], a[k])]
    assert moved, "the update moved nothing"
    for k in init:
        assert torch.allclose(a[k], b[k], atol=1e-5, rtol=0), k
    # and unweighted, the same 4 steps move the weights elsewhere, by a whole step of some weights
    assert max((a[k] - plain[k]).abs().max().item() for k in moved) > 1e-3
    # a weight of 1 is the unweighted mean exactly
    one = train_stream(weighted, "depth", batch=4, hand_weight=1.0, **kw).state_dict()
    assert all(torch.equal(one[k], plain[k]) for k in plain)
    with pytest.raises(ValueError, match="hand_weight"):
        train_stream(weighted, "depth", batch=4, hand_weight=0.0, **kw)


def test_cli_refuses_a_bad_hand_weight_in_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--hand-weight", "0"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == ["error: --hand-weight must be in (0, 100] (got 0.0)"]

