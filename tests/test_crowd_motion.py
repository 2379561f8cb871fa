"""The crowd's motion (envs/sim/people.py `Crowd.advance`) against the social-force model it implements, by
hand: dv/dt = (v_desired - v) / tau + pushes, integrated one frame at a time (explicit Euler), and the
repulsion A exp((r - d) / B) from another person."""

from __future__ import annotations

import math

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.envs.sim.people import PASSING, Crowd
from mdarqn_cli.envs.sim.scene import Layout

CFG = SimConfig()
DT = 0.1


def _crowd(*people: tuple[tuple[float, float], tuple[float, float]]) -> Crowd:
    """An empty room (no furniture, wide bounds) with PASSING people at pos, walking to goal at 1 m/s."""
    crowd = Crowd(CFG)
    crowd.layout = Layout("room", (-20.0, 20.0, -20.0, 20.0), (), (), 3.0, 1.0)
    for p, (pos, goal) in zip(crowd.people[: len(people)], people, strict=True):
        p.active, p.behaviour, p.speed = True, PASSING, 1.0
        p.pos, p.goal, p.vel, p.heading = np.array(pos), np.array(goal), np.zeros(2), 0.0
    return crowd


def test_a_lone_walker_relaxes_toward_the_desired_velocity():
    # 8 m ahead of the robot (beyond the robot's 2.5 m push cutoff), goal 3 m to the left: desired v = (0, 1)
    crowd = _crowd(((8.0, 0.0), (8.0, 3.0)))
    p = crowd.people[0]
    v, pos = np.zeros(2), np.array([8.0, 0.0])
    for _ in range(3):
        crowd.advance(DT)
        v = v + (np.array([0.0, 1.0]) - v) / CFG.sf_tau * DT
        pos = pos + v * DT
        assert np.allclose(p.vel, v, rtol=0, atol=1e-12) and np.allclose(p.pos, pos, rtol=0, atol=1e-12)
    # 1 - (1 - dt / tau)^3 of the desired speed after three frames: 0.488 with tau 0.5
    assert math.isclose(p.vel[1], 1 - (1 - DT / CFG.sf_tau) ** 3, abs_tol=1e-12)


def test_two_walkers_push_each_other_apart_by_the_exponential_force():
    # side by side 0.5 m apart, 8 m out, both walking along +x to the same far point: the only push between them
    a, b = (8.0, 0.25), (8.0, -0.25)
    crowd = _crowd((a, (18.0, 0.25)), (b, (18.0, -0.25)))
    crowd.advance(DT)
    push = CFG.sf_strength * math.exp((0.55 - 0.5) / CFG.sf_range)  # r = 0.55 m between people, d = 0.5 m
    vy = push * DT  # desired v = (1, 0): the push alone moves them sideways
    assert math.isclose(crowd.people[0].vel[1], vy, rel_tol=1e-12)
    assert math.isclose(crowd.people[1].vel[1], -vy, rel_tol=1e-12)
    assert math.isclose(crowd.people[0].vel[0], 1.0 / CFG.sf_tau * DT, rel_tol=1e-12)
