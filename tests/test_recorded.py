"""Recorded environment (DESIGN.md section 5): counterfactual and logged-only replay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mdarqn_cli.data.logs import InteractionLogWriter
from mdarqn_cli.envs.recorded import RecordedEnv
from mdarqn_cli.errors import UserError


def _gray(i: int) -> np.ndarray:
    return np.full((8, 240, 320), 10 + i, np.uint8)


def _depth(i: int) -> np.ndarray:
    return np.full((8, 240, 320), 1000 + i, np.uint16)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("recorded")
    sim, real = d / "sim.mcap", d / "real.mcap"
    with InteractionLogWriter(sim, {}) as w:  # counterfactual: the reward of every action is known
        for i in range(3):
            w.write_step({"day": 1, "step": i, "episode": 0, "action": 0, "greedy": False, "reward": 0.0,
                          "rewards": [0.0, 0.0, 0.0, 1.0 if i == 1 else -0.1],
                          "oracle": {"acceptable": [3] if i == 1 else [0], "best": 3 if i == 1 else 0},
                          "robot_pose": {"yaw": 0.1 * i, "pitch": 0.0}, "logged_only": False},
                         _gray(i), _depth(i))
    with InteractionLogWriter(real, {}) as w:  # a real robot's: depth only, what was done
        for day, n in ((4, 2), (5, 3)):
            for i in range(n):
                w.write_step({"day": day, "step": i, "episode": 0, "action": 3 if i == 1 else 2,
                              "greedy": False, "reward": 1.0 if i == 1 else 0.0,
                              "handshake": "success" if i == 1 else None, "logged_only": True},
                             None, _depth(10 * day + i))
    return {"sim": sim, "real": real}


def test_counterfactual_replay_rewards_any_action(logs: dict[str, Path]) -> None:
    env = RecordedEnv([logs["sim"]])
    assert env.observation_space["gray"].shape == (8, 240, 320) and env.action_space.n == 4
    obs, info = env.reset()
    assert env.observation_space.contains(obs) and info["modalities"] == ["gray", "depth"]
    assert not info["logged_only"] and info["oracle"]["best"] == 0 and info["stimuli"] is None
    obs, r, term, trunc, info = env.step(3)  # a handshake on step 0: the logged counterfactual -0.1
    assert r == pytest.approx(-0.1) and not term and not trunc
    assert info["outcome"]["handshake"] == "failure" and info["outcome"]["action"] == 3
    assert np.all(obs["gray"] == 11) and info["oracle"]["best"] == 3 and info["scene"]["episode"] == 0
    env.steer(0.5, -0.2)  # no-op
    obs, r, term, _, info = env.step(3)
    assert r == 1.0 and info["outcome"]["handshake"] == "success" and np.all(obs["depth"] == 1002)
    obs, r, term, _, info = env.step(1)
    assert r == 0.0 and term and info["outcome"]["handshake"] is None
    with pytest.raises(UserError, match="past the end"):
        env.step(0)


def test_logged_only_replay_dictates_logged_actions(logs: dict[str, Path]) -> None:
    env = RecordedEnv([logs["real"]])
    obs, info = env.reset()
    assert info["logged_only"] and info["logged_action"] == 2 and info["modalities"] == ["depth"]
    assert np.all(obs["gray"] == 0) and obs["gray"].dtype == np.uint8 and np.all(obs["depth"] == 1040)
    _, r, _, _, info = env.step(0)  # whatever is asked, the logged action (wave) is what happened
    assert r == 0.0 and info["outcome"]["action"] == 2 and info["logged_action"] == 3
    _, r, _, _, info = env.step(0)
    assert r == 1.0 and info["outcome"] == {"action": 3, "reward": 1.0, "handshake": "success",
                                            "logged_only": True}
    assert info["scene"]["day"] == 5  # day 4's two steps, then day 5


def test_one_day_and_start_positions(logs: dict[str, Path]) -> None:
    env = RecordedEnv([logs["sim"], logs["real"]], day=5)
    assert len(env) == 3
    obs, info = env.reset(options={"start": 2})
    assert np.all(obs["depth"] == 1052) and info["scene"]["step"] == 2
    *_, term, _, _ = env.step(1)
    assert term
    with pytest.raises(UserError, match=r"day 9 \(the logs hold days \[1, 4, 5\]\)"):
        RecordedEnv([logs["sim"], logs["real"]], day=9)
    with pytest.raises(UserError, match="start 3 outside"):
        env.reset(options={"start": 3})
