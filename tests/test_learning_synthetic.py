"""Learning really happens (issue 2): on a synthetic visual task the real DQN update drives the greedy
action to the right one, for both networks.

The task is a one-step bandit (gamma 0, so Q(s, a) -> E[r | s, a]): a bright 40x40 blob lies in the left
or the right part of the centre crop; handshake (3) pays 1 when it is on the left, look (1) when it is on
the right, every other action pays 0. Each minibatch holds 2 states, each with both competing actions
(3 and 1), so every sample carries the left/right contrast. Success: the greedy action is right on all
16 held-out states at one of the periodic checks (a constant policy scores 8/16). The learning rate is
raised from the paper's 2.5e-4 to keep the test short.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.data.augment import centre_box, crop_batch, to_network_input

PAYS = np.array([3, 1])  # left -> handshake, right -> look


def scenes(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n uint8 [8, 240, 320] states, alternating left / right blobs inside the centre crop; and the sides."""
    frames = rng.integers(0, 26, size=(n, 8, 240, 320), dtype=np.uint8)
    side = np.arange(n) % 2
    cx, cy = centre_box()
    for i in range(n):
        y = cy + int(rng.integers(0, 198 - 40))
        x = cx + int(rng.integers(0, 60)) if side[i] == 0 else cx + int(rng.integers(98, 158))
        frames[i, :, y:y + 40, x:x + 40] = 255
    return frames, side


def minibatch(frames: np.ndarray, side: np.ndarray) -> dict[str, torch.Tensor]:
    n = frames.shape[0]
    cx, cy = centre_box()
    s = to_network_input(crop_batch(frames, np.full(n, cx), np.full(n, cy), np.zeros(n, bool)), "gray", 4000)
    s = torch.from_numpy(s).repeat_interleave(len(PAYS), dim=0)
    a = np.tile(PAYS, n)
    r = (a == PAYS[np.repeat(side, len(PAYS))]).astype(np.float32)
    return {"s": s, "a": torch.from_numpy(a), "r": torch.from_numpy(r), "s_next": s}


@pytest.mark.parametrize(("model", "lr", "max_updates", "precision"),
                         [("mdqn", 1e-3, 60, "fp32"), ("mdarqn", 2e-3, 120, "fp32")])
def test_greedy_action_becomes_right(model: str, lr: float, max_updates: int, precision: str):
    rng = np.random.default_rng(7)
    agent = DualStreamAgent(model=model, streams=("gray",), gamma=0.0, lr=lr, seed=7, precision=precision)
    test_frames, test_side = scenes(16, rng)
    fused, _, _ = agent.q_values({"gray": test_frames})
    assert (fused.argmax(1) == PAYS[test_side]).sum() < 16  # not solved before learning
    history = []
    for update in range(1, max_updates + 1):
        frames, side = scenes(2, rng)
        metrics = agent.update({"gray": minibatch(frames, side)})["gray"]
        assert np.isfinite(metrics["td_loss"])
        if update % 5 == 0:
            fused, q, _ = agent.q_values({"gray": test_frames})
            history.append(int((fused.argmax(1) == PAYS[test_side]).sum()))
            if history[-1] == 16:
                break
    assert history[-1] == 16, f"{model}: held-out correct per check {history}"
    # The paying action is valued above the competing one that does not pay here.
    rows = np.arange(16)
    assert np.all(q["gray"][rows, PAYS[test_side]] > q["gray"][rows, PAYS[1 - test_side]])
