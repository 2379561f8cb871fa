"""One episode of interaction: act, steer, step (paper V-B, V-D). Shared by `collect` and live trials."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.constants import HANDSHAKE
from mdarqn_cli.protocol.stages.common import sim_config, steering_maps, stimulus_turn


def interact(cfg: CampaignConfig, env, agent, rng: np.random.Generator, steps: range,
             epsilon: Callable[[int], float], obs: dict, info: dict, day: int = 0) -> Iterator[dict[str, Any]]:
    """Yield one step record per step of `steps`, with the observation it was decided on under "_obs".

    Greedy steps steer by the attention mark of the configured stream (eq. 7-8); exploratory steps look
    towards a stimulus. A logged-only recorded world dictates its logged action. With `policy.exploration`
    "cyclic" an exploratory step's action is `t mod 4`, t the day's step index, and with "shuffled" position t mod 4
    of turn t // 4's order, seeded by the campaign's seed and `day` (`policy.turn_action`); with
    `steering.attention` False greedy steps turn as exploratory ones, with `steering.stimulus` False those keep
    the orientation.
    """
    from mdarqn_cli.agent import steering
    from mdarqn_cli.agent.policy import turn_action

    position = (0, 0)  # I^a_0 = 0 (eq. 7)
    fov = sim_config(cfg).fov_deg
    thresholds = (cfg.steering.x_thresholds, cfg.steering.y_thresholds)
    for t in steps:
        eps = float(epsilon(t))
        decision = agent.act(obs, eps, rng, depth_max_mm=cfg.depth_max_mm,
                             cycle_step=turn_action(cfg.policy.exploration, t, (cfg.seed, day)))
        action, greedy = decision.action, decision.greedy
        if info.get("logged_only"):
            action, greedy = int(info["logged_action"]), False
        att = steering_maps(decision.attention, cfg.steering.stream)
        mark = None
        if greedy and att is not None and cfg.steering.attention:
            mark = steering.attention_mark(att[-1])
            new = steering.next_position(steering.indicators(mark, thresholds), position)
            yaw, pitch = steering.omega(new, position)
            position = new
            # image x grows rightwards and y downwards; the robot's yaw > 0 turns left and pitch > 0 looks up
            turn = (-yaw, -pitch)
        elif cfg.steering.stimulus:
            turn = stimulus_turn(info.get("stimuli"), fov)
        else:
            turn = (0.0, 0.0)
        env.steer(*turn)
        nxt, reward, terminated, truncated, nxt_info = env.step(action)
        outcome = (nxt_info.get("outcome") or {}).get("handshake")
        if outcome is None and action == HANDSHAKE:
            outcome = "success" if reward > 0 else "failure"
        yield {
            "step": t, "action": int(action), "greedy": bool(greedy), "reward": float(reward), "epsilon": eps,
            "q_fused": [float(v) for v in decision.q_fused],
            "q": {k: [float(v) for v in q] for k, q in decision.q.items()},
            "attention_mark": [float(mark[0]), float(mark[1])] if mark is not None else None,
            "robot_pose": info.get("robot_pose"), "oracle": info.get("oracle"),
            "rewards": [float(r) for r in info["rewards"]] if info.get("rewards") is not None else None,
            "handshake": outcome, "logged_only": bool(info.get("logged_only", False)), "_obs": obs,
        }
        obs, info = nxt, nxt_info
        if terminated:
            return
        if truncated:  # the scene is over: the next scene of the same seeded stream
            obs, info = env.reset()
            position = (0, 0)
