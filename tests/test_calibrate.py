"""Calibration of the simulated world against the real robot's campaign (issue 3; FACTS.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mdarqn_cli.envs.sim.calibrate import POLICIES, PolicyResult, calibrate, handshake_ratio, held_out_seeds


def test_fixed_policies_land_in_their_bands():
    # Days 1-2 of the real campaign cycled wait/look/wave/handshake and got 0.17 and 0.24 (FACTS.md).
    results = {r.policy: r for r in calibrate(1600, seed=0, n_seeds=8)}
    cyclic, oracle, always = results["cyclic"], results["oracle"], results["always_handshake"]
    assert cyclic.attempts == 400  # every fourth of 1600 decisions
    assert 0.15 <= cyclic.ratio <= 0.30
    assert oracle.attempts >= 30 and oracle.ratio >= 0.8
    assert always.attempts == 1600 and always.ratio < oracle.ratio / 4


def test_ratio_is_successes_over_attempts():
    assert PolicyResult("x", 10, 4, 1).ratio == 0.25
    assert PolicyResult("x", 10, 0, 0).ratio == 0.0


def test_held_out_seeds_are_distinct_per_run_and_unknown_policies_are_refused():
    a, b = held_out_seeds(8, 0), held_out_seeds(8, 1)
    assert len(set(a)) == 8 and not set(a) & set(b)
    with pytest.raises(ValueError, match="unknown policy"):
        handshake_ratio("random", 4, [1])


def test_calibrate_command_prints_json_for_the_three_policies():
    from mdarqn_cli.cli.env import app, calibration_table

    result = CliRunner().invoke(app, ["calibrate", "--steps", "40", "--json", "--seed", "2", "--ceiling-steps", "0"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert set(data) == set(POLICIES) | {"labels", "ceiling", "consistency", "margin", "seconds"}
    assert data["ceiling"] is None  # not measured: said so, not a number
    for p in POLICIES:
        row = data[p]
        assert row["steps"] == 40
        assert row["ratio"] == (row["successes"] / row["attempts"] if row["attempts"] else 0.0)
    # 40 decisions over the 16 held-out worlds: 2 or 3 each, the cycle restarting in each, one handshake each
    # world with 3 or more steps... none with 2: 8 worlds get 3 steps (40 = 16 x 2 + 8), cyclic never reaches
    # its 4th action, so it never offers a hand.
    assert data["cyclic"]["attempts"] == 0 and data["always_handshake"]["attempts"] == 40
    assert data["labels"]["steps"] == 40
    assert all(0.0 <= v <= 1.0 for v in data["labels"]["constant"].values())
    # the margin observer re-judges the same 40 states, at both levels of reading error
    assert data["margin"]["steps"] == 40 and set(data["margin"]) == {"steps", "small", "medium"}
    assert all(0.0 <= data["margin"][k]["accuracy"] <= 1.0 for k in ("small", "medium"))
    table = calibration_table(data)  # what the command prints without --json
    assert "margin (the rules on misread cues, 40 steps)" in table and max(map(len, table.splitlines())) <= 80


def test_calibrate_set_calibrates_a_world_variant_with_its_penalty_and_refuses_bad_keys():
    """--set reaches the world (env.sim) and the reward: an empty place (max_people 0) has only wait-only
    labels, and every offered hand fails at exactly -failure_penalty."""
    from mdarqn_cli.cli.main import app

    args = ["env", "calibrate", "--steps", "40", "--json", "--ceiling-steps", "0",
            "--set", "env.sim.max_people=0", "--set", "reward.failure_penalty=1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["labels"]["wait_only"] == 1.0 and data["labels"]["handshake_acceptable"] == 0.0
    assert data["always_handshake"]["successes"] == 0
    assert data["consistency"]["handshake_reward_otherwise"] == -1.0
    # Nobody to react: waiting, waving and looking return exactly the same, under the oracle's continuation and
    # under a random one shared by the branches (its offered hands fail alike in both).
    con = data["consistency"]
    assert con["wait_only_states"] > 0 and con["wait_only_gain_over_wave"] == 0.0
    uni = con["uniform_behaviour"]
    assert uni["wait_only_gain_over_wave"] == uni["wait_only_gain_over_look"] == 0.0
    assert uni["look_wave_return_gain"] is None  # no look/wave state in an empty place
    from mdarqn_cli.cli.env import calibration_table

    table = calibration_table(data)
    assert "only waiting right: over waving 0.000 +- 0.000, over looking 0.000 +- 0.000" in table
    assert "look/wave over wait  not measured" in table and max(map(len, table.splitlines())) <= 80
    # Nobody to shake hands with: no offered hand can succeed, so any penalty above 0 makes a blind stream refuse.
    assert con["blind_handshake"]["success"] == 0.0 and con["blind_handshake"]["indifference_penalty"] == 0.0
    assert con["blind_handshake"]["reward"] == -1.0 and con["blind_handshake"]["states"] == 40
    assert "values it as waiting at penalty 0.000" in table
    # As a user runs it (the entry point maps a user mistake to one line and exit code 2).
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    bad = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "calibrate", "--steps", "4", "--set",
                          "env.sim.no_such_key=1"], capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and "no_such_key" in bad.stderr and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def _info(cues: list[dict], acceptable: list[int]) -> dict:
    return {"cues": cues, "oracle": {"acceptable": acceptable}}


def _person(**kw) -> dict:
    base = {"slot": 0, "distance": 1.5, "bearing": 0.0, "facing": 1.0, "speed": 0.0, "radial": 0.0,
            "hand_out": 0.0, "photo": False, "waving": False}
    return {**base, **kw}


def test_margin_observer_is_right_half_the_time_on_a_threshold_and_always_far_from_one():
    from mdarqn_cli.config_sim import SimConfig
    from mdarqn_cli.constants import LOOK, WAVE
    from mdarqn_cli.envs.sim.calibrate import margin

    cfg = SimConfig()
    # Standing, facing, no hand out: rule 3 (look or wave) within engage_range_m, rule 5 (best: wait) beyond.
    # Exactly at the range, a symmetric distance error crosses it half the time; at 1.5 m a 5 % error never does.
    on_edge = _info([_person(distance=cfg.engage_range_m)], [LOOK, WAVE])
    far = _info([_person(distance=1.5)], [LOOK, WAVE])
    noise = {"d": {"distance": 0.05}}
    edge = margin([on_edge] * 800, cfg, levels=noise)["d"]["accuracy"]
    assert abs(edge - 0.5) < 4 * (0.25 / 800) ** 0.5  # binomial, 4 standard errors
    assert margin([far] * 200, cfg, levels=noise)["d"]["accuracy"] == 1.0
    # Without reading errors the observer is the oracle itself.
    assert margin([on_edge, far], cfg, levels={"none": {}})["none"]["accuracy"] == 1.0
    # Seeded: the same figures again.
    assert margin([on_edge] * 50, cfg, seed=3, levels=noise) == margin([on_edge] * 50, cfg, seed=3, levels=noise)


def test_in_an_empty_place_the_reward_leaves_every_wait_only_label_to_chance():
    """Nobody to react, nothing moves: after waiting, looking and waving the next frames are the same, so the
    three actions tie everywhere and choosing among them at random is right exactly a third of the time."""
    from mdarqn_cli.cli.env import calibration_table
    from mdarqn_cli.cli.main import app

    args = ["env", "calibrate", "--steps", "4", "--ceiling-steps", "6", "--json", "--set", "env.sim.max_people=0"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    c = json.loads(result.output)["ceiling"]
    assert c["steps"] == 6 and c["accuracy"] == 1.0
    ties = c["reward_ties"]
    assert ties["wait_only_states"] == 6 and ties["wave_as_wait"] == ties["look_as_wait"] == 1.0
    assert ties["accuracy"] == pytest.approx(1 / 3, abs=1e-12)
    table = calibration_table(json.loads(result.output))
    assert "choosing at random among such ties: accuracy 0.333" in table
    assert "after a wave 1.000, after a look 1.000" in table and max(map(len, table.splitlines())) <= 80


def test_reward_ties_are_the_gestures_whose_next_frames_equal_waiting_s():
    """On a peopled world: every tie holds wait; a gesture is tied exactly where replaying it from the same
    state gives the frames waiting gives (checked here by replaying apart from the visitor); the accuracy
    with ties broken at random lies between the ceiling and the ceiling less 2/3 of the wait-only share."""
    import numpy as np

    from mdarqn_cli.constants import LOOK, WAIT, WAVE
    from mdarqn_cli.envs.sim.calibrate import NextFrames, ceiling, reward_ties, uniform_states

    frames = NextFrames()
    replayed: list[tuple[int, ...]] = []

    def both(env, info):  # noqa: ANN001
        frames(env, info)
        if list(info["oracle"]["acceptable"]) != [WAIT]:
            return
        snap = env.snapshot()
        grey = {}
        for a in (WAVE, WAIT, LOOK):  # another order than the visitor's: the replays do not depend on it
            grey[a] = env.step(a)[0]
            env.restore(snap)
        replayed.append(tuple(a for a in (WAIT, LOOK, WAVE)
                              if all(np.array_equal(grey[a][m][:, 21:219, 61:259], grey[WAIT][m][:, 21:219, 61:259])
                                     for m in ("gray", "depth"))))

    infos = uniform_states(60, held_out_seeds(3, 6), render=True, visit=both)
    ties = reward_ties([i["oracle"]["acceptable"] for i in infos], [i["ceiling"]["best"] for i in infos],
                       frames.tied)
    assert len(frames.tied) == len(infos)
    assert [t for t in frames.tied if t is not None] == replayed and ties["wait_only_states"] == len(replayed) > 5
    assert all(t[0] == WAIT for t in replayed)
    share = ties["wait_only_states"] / len(infos)
    c = ceiling(infos)["accuracy"]
    assert c - 2 / 3 * share - 1e-12 <= ties["accuracy"] <= c + 1e-12
    # The walk is the one without the branches: the same labels step by step.
    plain = uniform_states(60, held_out_seeds(3, 6), render=True)
    assert [i["oracle"] for i in plain] == [i["oracle"] for i in infos]


def test_reward_ties_by_hand():
    """Three steps: a handshake step the observer gets right, a wait-only step with all three tied (wait chosen:
    1/3 right), a wait-only step with only wave tied (wait chosen: 1/2). Accuracy (1 + 1/3 + 1/2) / 3."""
    from mdarqn_cli.constants import HANDSHAKE, LOOK, WAIT, WAVE
    from mdarqn_cli.envs.sim.calibrate import reward_ties

    r = reward_ties([[HANDSHAKE], [WAIT], [WAIT]], [HANDSHAKE, WAIT, WAIT], [None, (WAIT, LOOK, WAVE), (WAIT, WAVE)])
    assert r == {"wait_only_states": 2, "wave_as_wait": 1.0, "look_as_wait": 0.5,
                 "accuracy": pytest.approx((1 + 1 / 3 + 1 / 2) / 3)}
    assert reward_ties([[WAIT]], [WAVE], [(WAIT,)])["accuracy"] == 0.0  # a wrong observer stays wrong
    with pytest.raises(ValueError, match="tied actions"):
        reward_ties([[WAIT]], [WAIT], [None])


def test_a_blind_stream_s_handshake_by_hand():
    """Two states, success 0.5 and 0.1: a hand offered at random succeeds 0.3 of the time, so a blind stream's
    handshake value 0.3 - 0.7 p is 0 at p = 3/7; the reward is the mean of the two drawn rewards."""
    from mdarqn_cli.envs.sim.calibrate import blind_handshake

    infos = [{"handshake_p": 0.5, "rewards": [0, 0, 0, 1.0]}, {"handshake_p": 0.1, "rewards": [0, 0, 0, -0.25]}]
    out = blind_handshake(infos)
    assert out["success"] == pytest.approx(0.3) and out["indifference_penalty"] == pytest.approx(3 / 7)
    assert out["reward"] == pytest.approx(0.375) and out["states"] == 2
    assert blind_handshake([])["success"] is None and blind_handshake([])["indifference_penalty"] is None
    assert blind_handshake([{"handshake_p": 1.0, "rewards": [0, 0, 0, 1.0]}])["indifference_penalty"] is None
