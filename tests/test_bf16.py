"""bf16 must not change what is learned (issue 6).

Two checks with real parts: (1) on the synthetic learning task of test_learning_synthetic (which of two
blob positions pays which action), an MDARQN learner trained UPDATES updates in bf16 and one trained in fp32
from the same initial weights on the same minibatches make the same greedy decision on all 16 held-out
states, with Q-values within Q_TOL_TRAINED; (2) the smoke campaign's learned day-1 networks, evaluated in
bf16 and in fp32 on the day's observations, give the same greedy fused actions and Q within Q_TOL.

Tolerances: bf16 keeps 8 mantissa bits (relative step 2^-8 = 0.0039) and accumulates in fp32; Q-values
here are O(0.1-1). One forward pass (check 2) then differs by about 1e-3, well within Q_TOL = 0.05. Sixty
updates whose gradients each carry that rounding let the weights drift apart, so trained Q-values are
allowed Q_TOL_TRAINED = 0.05, still below the gap between the paying and the non-paying action (about 0.5
once learnt), which is what the decisions test.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from synthetic import PAYS, minibatch, scenes

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.hardware import cpu_has_bf16

Q_TOL = 0.05
Q_TOL_TRAINED = 0.05
UPDATES = 35
SEED = 8  # test_learning_synthetic: seed 8 solves the task in 30 updates


def trained(precision: str, updates: int = UPDATES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Held-out (fused Q, gray Q, sides) after `updates` updates from SEED's weights and minibatches."""
    rng = np.random.default_rng(SEED)
    agent = DualStreamAgent(model="mdarqn", streams=("gray",), gamma=0.0, lr=2e-3, seed=SEED,
                            precision=precision)
    test_frames, test_side = scenes(16, rng)
    for _ in range(updates):
        agent.update({"gray": minibatch(*scenes(2, rng))})
    fused, q, _ = agent.q_values({"gray": test_frames})
    return fused, q["gray"], test_side


@pytest.mark.skipif(not cpu_has_bf16() and os.environ.get("MDARQN_SLOW") != "1",
                    reason="no bf16 matrix units on this CPU: bf16 is emulated (about 7x slower than fp32, 2 "
                           "minutes) and `precision: auto` never picks it; set MDARQN_SLOW=1")
def test_bf16_learns_the_same_decisions_on_the_synthetic_task() -> None:
    f32, q32, side = trained("fp32")
    f16, q16, _ = trained("bf16")
    # fp32 solved it (independent expectation: the paying action per side) ...
    assert (f32.argmax(1) == PAYS[side]).all()
    # ... and bf16, trained on the same minibatches from the same weights, decides the same everywhere.
    assert (f16.argmax(1) == f32.argmax(1)).all()
    assert np.abs(q16 - q32).max() < Q_TOL_TRAINED


@pytest.fixture(scope="module")
def smoke_day1(tmp_path_factory):
    from pathlib import Path

    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.campaign import Campaign

    root = Path(__file__).resolve().parents[1]
    run = tmp_path_factory.mktemp("bf16") / "smoke"
    c = Campaign.new(run, resolve(root / "experiments" / "smoke.yaml"))
    c.quiet = True
    for stage in ("collect", "augment", "learn"):
        c.run_stage(stage, 1)
    return run, c.cfg


def test_bf16_network_decides_like_fp32_on_a_smoke_campaign(smoke_day1) -> None:
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.protocol.stages.common import AGENT_STATE, load_agent

    run, cfg = smoke_day1
    agent = load_agent(cfg, run / "day_01" / "learn" / AGENT_STATE)
    with InteractionLogReader(run / "day_01" / "collect" / "interactions.mcap") as r:
        obs = {m: np.stack([r.frames(i, m) for i in range(len(r))]) for m in ("gray", "depth")}
    fused32, q32, _ = agent.q_values(obs)
    for learner in agent.learners.values():
        learner.precision = "bf16"
    fused16, q16, _ = agent.q_values(obs)
    assert (fused32.argmax(1) == fused16.argmax(1)).all()
    for m in q32:
        assert np.abs(q32[m] - q16[m]).max() < Q_TOL
