"""The recorded world: interaction logs replayed as a `gymnasium.Env` (DESIGN.md section 5).

Steps are replayed in log order. A log that carries counterfactual outcomes (each record's ``rewards``:
the reward every action would have earned, as the simulator logs them) gives the reward of whatever
action is taken. A log that carries only what was done (a real robot's, ``logged_only``, or any record
without ``rewards``) is replayed with its logged actions: the reward is the logged action's, and the info
that comes with each observation says ``logged_only`` and ``logged_action`` so the caller acts as logged.

The info that comes with an observation describes that observation's step (oracle, counterfactual
rewards, robot pose, scene); the info of `step` also carries ``outcome`` of the action just taken.
Imports nothing from the simulator.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mdarqn_cli.constants import FRAMES, HANDSHAKE, HEIGHT, MODALITIES, N_ACTIONS, WIDTH
from mdarqn_cli.data.logs import InteractionLogReader
from mdarqn_cli.errors import UserError

_DTYPES = {"gray": np.uint8, "depth": np.uint16}


def observation_space() -> gym.spaces.Dict:
    """The simulator's observation space: 8 frames of 240x320 grey (uint8) and depth (uint16 mm)."""
    shape = (FRAMES, HEIGHT, WIDTH)
    return gym.spaces.Dict({"gray": gym.spaces.Box(0, 255, shape, np.uint8),
                            "depth": gym.spaces.Box(0, 65535, shape, np.uint16)})


class RecordedEnv(gym.Env):
    """Replays one or more interaction logs; optionally only the steps of one day."""

    metadata = {"render_modes": []}

    def __init__(self, paths: list[str | Path], day: int | None = None) -> None:
        if not paths:
            raise UserError("recorded environment: no logs given")
        self.observation_space = observation_space()
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self._readers = [InteractionLogReader(p) for p in paths]
        self._index: list[tuple[int, int]] = []
        self._records: list[dict[str, Any]] = []
        for k, r in enumerate(self._readers):
            for i, rec in enumerate(r.records()):
                if day is None or rec["day"] == day:
                    self._index.append((k, i))
                    self._records.append(rec)
        if not self._records:
            days = sorted({rec["day"] for r in self._readers for rec in r.records()})
            where = f" for day {day} (the logs hold days {days})" if day is not None else ""
            raise UserError(f"recorded environment: no steps{where} in {', '.join(map(str, paths))}")
        self._t = 0

    def __len__(self) -> int:
        return len(self._records)

    def _obs(self, t: int) -> tuple[dict[str, np.ndarray], list[str]]:
        k, i = self._index[t]
        reader = self._readers[k]
        obs, real = {}, []
        for m in MODALITIES:
            frames = reader.frames(i, m)
            if frames is None:
                frames = np.zeros((FRAMES, HEIGHT, WIDTH), _DTYPES[m])
            else:
                real.append(m)
            obs[m] = frames
        return obs, real

    def _info(self, t: int, modalities: list[str]) -> dict[str, Any]:
        rec = self._records[t]
        logged_only = bool(rec["logged_only"] or rec["rewards"] is None)
        return {"oracle": rec["oracle"], "rewards": rec["rewards"], "robot_pose": rec["robot_pose"],
                "stimuli": None, "scene": {"episode": rec["episode"], "day": rec["day"], "step": rec["step"],
                                           "log": str(self._readers[self._index[t][0]].path)},
                "modalities": modalities, "logged_only": logged_only, "logged_action": rec["action"],
                "position": t}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Go to the first step, or to ``options["start"]`` (a position in the replayed sequence)."""
        super().reset(seed=seed)
        start = int((options or {}).get("start", 0))
        if not 0 <= start < len(self):
            raise UserError(f"recorded environment: start {start} outside its {len(self)} steps")
        self._t = start
        obs, real = self._obs(start)
        return obs, self._info(start, real)

    def step(self, action: int):
        """Reward of `action` (counterfactual logs) or of the logged action (logged-only logs)."""
        if self._t >= len(self):
            raise UserError("recorded environment: stepped past the end of its logs (reset first)")
        if not self.action_space.contains(int(action)):
            raise UserError(f"recorded environment: action {action} is not one of 0..{N_ACTIONS - 1}")
        rec = self._records[self._t]
        logged_only = bool(rec["logged_only"] or rec["rewards"] is None)
        taken = rec["action"] if logged_only else int(action)
        reward = rec["reward"] if logged_only else float(rec["rewards"][taken])
        handshake = None
        if taken == HANDSHAKE:
            handshake = rec["handshake"] if taken == rec["action"] and rec["handshake"] else (
                "success" if reward > 0 else "failure")
        self._t += 1
        terminated = self._t >= len(self)
        if terminated:
            obs = {m: np.zeros((FRAMES, HEIGHT, WIDTH), _DTYPES[m]) for m in MODALITIES}
            info: dict[str, Any] = {"oracle": None, "rewards": None, "robot_pose": None, "stimuli": None,
                                    "scene": None, "modalities": [], "logged_only": logged_only,
                                    "logged_action": None, "position": self._t}
        else:
            obs, real = self._obs(self._t)
            info = self._info(self._t, real)
        info["outcome"] = {"action": taken, "reward": reward, "handshake": handshake,
                           "logged_only": logged_only}
        return obs, reward, terminated, False, info

    def steer(self, yaw: float, pitch: float) -> None:
        """A recording cannot turn the robot: a no-op (the logged pose is in the info)."""

    def close(self) -> None:
        for r in self._readers:
            r.close()
