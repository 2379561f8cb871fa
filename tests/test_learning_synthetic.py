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
from synthetic import PAYS, minibatch, scenes

from mdarqn_cli.agent.agent import DualStreamAgent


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
