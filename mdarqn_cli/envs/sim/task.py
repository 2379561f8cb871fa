"""The task: handshake success model, reward (paper V-C) and the oracle of socially acceptable actions.

Both the outcome and the oracle come from the same hidden state: the handshake target (the nearest person
within reach in front of the robot), its engagement e, distance d and facing f:

    p = p_max * sigmoid((e - e_mid) / e_width) * closeness(d) * facing(f)   (x 0.05 if they already shook,
                                                                              0 while taking a photo)

A handshake succeeds iff u < p for a u ~ U(0, 1) drawn before the action is chosen, so every action's
reward at a state is known in advance (the counterfactual rewards of info["rewards"]).
"""

from __future__ import annotations

import math

import numpy as np

from mdarqn_cli.constants import HANDSHAKE, LOOK, N_ACTIONS, WAIT, WAVE
from mdarqn_cli.envs.sim.config import SimConfig
from mdarqn_cli.envs.sim.people import ENGAGED, LEAVING, PHOTO, Crowd, Person, wrap


def handshake_target(crowd: Crowd, yaw: float) -> Person | None:
    """Whom an offered hand reaches: of the people within reach in front of the robot's body, the most
    willing one (highest success probability; the nearest on ties), if anyone is there."""
    cfg = crowd.cfg
    best, best_key = None, (-1.0, 0.0)
    for p in crowd.active():
        d = p.distance()
        if abs(wrap(p.bearing() - yaw)) <= cfg.hs_target_half_angle_rad and d <= cfg.hs_reach_max_m:
            key = (success_probability(cfg, p), -d)
            if key > best_key:
                best, best_key = p, key
    return best


def success_probability(cfg: SimConfig, p: Person | None) -> float:
    """Probability that a handshake offered to `p` is accepted (0 without a target)."""
    if p is None or p.behaviour == PHOTO:
        return 0.0
    engagement = 1.0 / (1.0 + math.exp(-(p.engagement - cfg.hs_e_mid) / cfg.hs_e_width))
    closeness = float(np.clip((cfg.hs_reach_max_m - p.distance()) / (cfg.hs_reach_max_m - cfg.hs_reach_ok_m),
                              0.0, 1.0))
    facing = float(np.clip((p.facing() - 0.5) / 0.4, 0.0, 1.0))
    prob = cfg.hs_p_max * engagement * closeness * facing
    if p.shook:
        prob *= cfg.hs_already_shook
    return prob


def rewards(p_success: float, u: float, failure_penalty: float) -> list[float]:
    """Counterfactual reward of each action (paper V-C): +1 / -penalty for a handshake, 0 otherwise."""
    r = [0.0] * N_ACTIONS
    r[HANDSHAKE] = 1.0 if u < p_success else -float(failure_penalty)
    return r


def oracle(crowd: Crowd, yaw: float, p_success: float) -> dict:
    """Socially acceptable actions and the best one, from the hidden state.

    - someone ready (p >= hs_acceptable_p): handshake;
    - else someone taking a photo in view: do not interrupt (wait; looking is fine);
    - else someone facing the robot within 3.5 m who has not shaken hands: wave (looking also acceptable);
    - else someone in view within sight range, not leaving: look (waving also acceptable);
    - else: wait.
    """
    cfg = crowd.cfg
    if p_success >= cfg.hs_acceptable_p:
        return {"acceptable": [HANDSHAKE], "best": HANDSHAKE}
    in_view = [p for p in crowd.active()
               if abs(wrap(p.bearing() - yaw)) < cfg.view_half_angle_rad and p.distance() < cfg.sight_range_m]
    if any(p.behaviour == PHOTO and crowd.sees_robot(p) for p in in_view):
        return {"acceptable": [WAIT, LOOK], "best": WAIT}
    receptive = [p for p in in_view if p.behaviour != LEAVING and not p.shook]
    if any(p.facing() > 0.5 and p.distance() < 3.5 for p in receptive):
        return {"acceptable": [LOOK, WAVE], "best": WAVE}
    if any(crowd.sees_robot(p) or p.behaviour == ENGAGED for p in receptive):
        return {"acceptable": [LOOK, WAVE], "best": LOOK}
    return {"acceptable": [WAIT], "best": WAIT}
