"""`env probe --target acceptable`: the streams learn any acceptable action, -log P(acceptable) (issue 10)."""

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
    train_stream,
)


def test_acceptable_nll_by_hand():
    logits = torch.tensor([[1.0, 2.0, 0.0, -1.0], [0.0, 0.0, 0.0, 0.0]])
    mask = torch.from_numpy(acceptable_mask([[1, 2], [0, 1, 2, 3]]))
    z = math.e + math.e ** 2 + 1 + math.e ** -1
    # row 1: P(look or wave) = (e^2 + e^0) / z; row 2: every action acceptable, so P = 1 and the loss 0
    expected = (-math.log((math.e ** 2 + 1) / z) + 0.0) / 2
    assert acceptable_nll(logits, mask).item() == pytest.approx(expected, rel=1e-6)
    # two of four acceptable under uniform logits: -log(1/2)
    assert acceptable_nll(torch.zeros(1, 4), torch.from_numpy(acceptable_mask([[0, 3]]))).item() == pytest.approx(
        math.log(2), rel=1e-6)
    # one acceptable action: cross-entropy on it
    one = torch.from_numpy(acceptable_mask([[2], [0]]))
    ce = torch.nn.functional.cross_entropy(logits, torch.tensor([2, 0]))
    assert acceptable_nll(logits, one).item() == pytest.approx(ce.item(), rel=1e-6)


def test_acceptable_target_ignores_what_every_action_satisfies_and_best_does_not():
    """Eight rendered-size steps whose every action is acceptable: with target "acceptable" the loss and its
    gradient are zero, so Adam leaves the stream's weights exactly as initialised; on the best action (here
    look) the same update moves them."""
    rng = np.random.default_rng(0)
    n = 8
    data = ProbeData(frames={"depth": rng.integers(500, 4000, size=(n, 8, 198, 198), dtype=np.uint16)},
                     best=np.full(n, 1), acceptable=[[0, 1, 2, 3]] * n)
    init = train_stream(data, "depth", epochs=0, batch=n, lr=1e-3, seed=5, precision="fp32").state_dict()
    kept = train_stream(data, "depth", epochs=1, batch=n, lr=1e-3, seed=5, precision="fp32",
                        target="acceptable").state_dict()
    moved = train_stream(data, "depth", epochs=1, batch=n, lr=1e-3, seed=5, precision="fp32").state_dict()
    assert all(torch.equal(init[k], kept[k]) for k in init)
    assert not all(torch.equal(init[k], moved[k]) for k in init)
    with pytest.raises(ValueError, match="target"):
        train_stream(data, "depth", epochs=1, batch=n, lr=1e-3, seed=5, precision="fp32", target="any")


def test_probe_refuses_an_unknown_target_in_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--target", "any"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == ["error: --target must be one of best, acceptable (got 'any')"]
