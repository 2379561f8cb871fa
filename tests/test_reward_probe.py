"""`env reward-probe`: a learner that sees what the oracle reads, learning from the paper's rewards under a
campaign's protocol (issue 11). Fitted Q by hand, the protocol's backups, and what it must learn from rewards alone."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mdarqn_cli.config import resolve
from mdarqn_cli.evaluation.reward_probe import (
    backups_per_day,
    fitted_q,
    perceived_state,
    reward_probe,
    run_once,
    score,
)
from tests.cli import mdarqn


def test_fitted_q_by_hand():
    memory = [((1,), 3, 1.0, (6,)), ((1,), 3, -1.0, (6,)), ((6,), 0, 0.0, (1,)), ((2,), 1, 0.0, (9,))]
    target = {(1,): np.array([0.0, 0.0, 0.0, 2.0]), (6,): np.array([0.5, 0.0, 0.0, 0.0])}
    q = fitted_q(memory, target, gamma=0.5)
    # Q(1, S) = mean(1 + 0.5 * 0.5, -1 + 0.5 * 0.5) = 0.25; Q(6, W) = 0 + 0.5 * max(0, 0, 0, 2) = 1
    assert q[(1,)].tolist() == [0.0, 0.0, 0.0, 0.25]
    assert q[(6,)].tolist() == [1.0, 0.0, 0.0, 0.0]
    # a successor the target never saw bootstraps from 0; a new state's other actions start at 0
    assert q[(2,)].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert target[(1,)].tolist() == [0.0, 0.0, 0.0, 2.0]  # the target itself is left alone


def test_fitted_q_standard_errors_by_hand():
    from mdarqn_cli.evaluation.reward_probe import fitted_q_with_se

    # Q(1, S): targets 1 and -1 (gamma 0): mean 0, sample sd sqrt(2), se sqrt(2) / sqrt(2) = 1.
    # Q(6, W): targets 0, 0.5, 1 (0 + 1 x the target's max of 0, 0.5, 1 at the successors): mean 0.5,
    # sample sd 0.5, se 0.5 / sqrt(3). Q(2, L): one target, no standard error (NaN).
    target = {(7,): np.array([0.5, 0.0, 0.0, 0.0]), (8,): np.array([0.0, 1.0, 0.0, 0.0])}
    memory = [((1,), 3, 1.0, (9,)), ((1,), 3, -1.0, (9,)), ((6,), 0, 0.0, (9,)), ((6,), 0, 0.0, (7,)),
              ((6,), 0, 0.0, (8,)), ((2,), 1, 0.0, (9,))]
    q, se = fitted_q_with_se(memory, target, gamma=1.0)
    assert q[(1,)][3] == 0.0 and se[(1,)][3] == pytest.approx(1.0)
    assert q[(6,)][0] == pytest.approx(0.5) and se[(6,)][0] == pytest.approx(0.5 / np.sqrt(3))
    assert np.isnan(se[(2,)][1]) and np.isnan(se[(6,)][1])  # one target; none


def test_backups_follow_the_target_copies():
    paper = resolve("paper")
    assert backups_per_day(paper) == 1  # the update_target stage, once a day
    # 10 passes x 2,000 / 25 = 800 updates, a copy every 60: 14 backups
    assert backups_per_day(resolve("paper", overrides=["learn.target_sync_every=60"])) == 14


def test_score_by_hand():
    chosen = [3, 0, 3, 1]
    acceptable = [[3], [0, 1], [1, 2], [0]]
    s = score(chosen, acceptable)
    assert s == {"accuracy": 0.5, "tpr": 1.0, "fpr": pytest.approx(1 / 3)}


def test_perceived_state_reads_the_person_the_rule_is_about():
    info = {"rule": 3, "rule_slot": 4,
            "cues": [{"slot": 1, "distance": 0.8, "facing": -1.0, "radial": 0.0},
                     {"slot": 4, "distance": 2.5, "facing": 0.9, "radial": -0.5}]}
    assert perceived_state(info) == (3,)
    assert perceived_state(info, "cues") == (3, 2, 1, 1, 0)
    assert perceived_state({"rule": 6, "rule_slot": None, "cues": []}, "cues") == (6,)


def test_rewards_alone_teach_the_held_out_hand():
    """With gamma 0 a day's value of each action is its mean reward: a hand held out (rule 1) is taken with
    probability hs_p_ready = 0.92, so Q(rule 1, handshake) ~ 0.92 - 0.08 * penalty > 0 = every other action's, and
    with nobody in reach (rule 6) an offered hand always fails: Q = -penalty. Whatever the gestures' noise, the
    learnt policy must shake every held-out hand and never offer one to nobody."""
    cfg = resolve("smoke", overrides=["learn.gamma=0", "days=2", "collect.steps_per_day=[400]",
                                      "collect.episode_steps=25", "learn.replay_capacity=800",
                                      "evaluate.test_steps=120", "evaluate.live_steps=40"])
    report = run_once(cfg)
    last = report["days"][-1]
    q1, q6 = np.array(last["q_by_rule"]["1"]), np.array(last["q_by_rule"]["6"])
    assert q1[3] > 0.5 and q1[3] == q1.max()
    assert q6[3] == pytest.approx(-cfg.reward.failure_penalty)
    by_rule = last["greedy_by_rule"]
    assert "1" in by_rule and by_rule["1"][3] == sum(by_rule["1"])  # every held-out hand is shaken
    assert by_rule.get("6", [0, 0, 0, 0])[3] == 0
    # the constants are the shares of the test walk whose acceptable set holds each action
    assert 0 < report["constants"][0] < 1 and report["test_steps"] == 120


def test_cli_json_and_bad_input():
    r = mdarqn("env", "reward-probe", "-c", "smoke", "--runs", "2", "--json")
    rep = json.loads(r.stdout)
    assert rep["runs"] == 2 and len(rep["days"]) == 3 and rep["ceiling_accuracy"] == 1.0
    lo, hi = rep["days"][0]["accuracy_range"]
    assert lo <= rep["days"][0]["accuracy"] <= hi and len(rep["days"][0]["per_run"]) == 2
    assert rep["best_constant_accuracy"] == max(rep["constant"].values())
    for args in (["--detail", "pixels"], ["--runs", "0"]):
        bad = mdarqn("env", "reward-probe", "-c", "smoke", *args, check=False)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_runs_in_processes_give_the_same_figures():
    cfg = resolve("smoke")
    one = reward_probe(cfg, runs=2, workers=1)
    two = reward_probe(cfg, runs=2, workers=2)
    assert one["days"] == two["days"] and one["constant"] == two["constant"]


def test_by_rule_by_hand():
    from mdarqn_cli.evaluation.reward_probe import by_rule

    # two runs' last days: rule 6 (acceptable {wait}) played wait 3 times and wave once in run 1, wave twice in run 2
    days = [{"greedy_by_rule": {"6": [3, 0, 1, 0]}, "q_by_rule": {"6": [0.5, 0.2, 0.4, -1.0]}},
            {"greedy_by_rule": {"6": [0, 0, 2, 0]}, "q_by_rule": {"6": [0.3, 0.1, 0.6, -1.0]}}]
    r = by_rule(days)["6"]
    assert r["greedy_actions"] == [3, 0, 3, 0] and r["right"] == 0.5 and r["test_steps"] == 3
    # preference: (0.5 - 0.4) and (0.3 - 0.6), their mean
    assert r["label_preference"] == pytest.approx(-0.1)
    assert r["preference_se"] is None  # these days carry no standard errors
    # with them: the lead's error is the root of the squared errors of wait's and the best other action's values
    days[0]["q_se_by_rule"] = {"6": [0.03, 0.5, 0.04, 0.9]}
    days[1]["q_se_by_rule"] = {"6": [0.06, 0.5, 0.08, 0.9]}
    assert by_rule(days)["6"]["preference_se"] == pytest.approx((0.05 + 0.1) / 2)
    assert by_rule(days)["1"]["right"] is None and by_rule(days)["1"]["label_preference"] is None


def test_training_worlds_never_meet_the_test_and_live_walks():
    """Runs 0-2 keep the seeds every figure in the README was measured on; later runs move past calibration's
    held-out blocks (900,000 + 1,000 * seed), where the test walk (16 worlds) and the live walk (4) are."""
    from mdarqn_cli.envs.sim.calibrate import held_out_seeds
    from mdarqn_cli.evaluation.reward_probe import LIVE_SEED_SET, train_seeds

    assert train_seeds(1, 2)[:2] == [702_000, 702_001]
    training = {x for run in range(30) for day in range(1, 15) for x in train_seeds(run, day)}
    held = {x for seed in range(50) for x in held_out_seeds(16, seed) + held_out_seeds(4, LIVE_SEED_SET + 10 * seed)}
    assert not training & held


def test_a_gesture_cost_breaks_the_empty_scenes_tie_toward_waiting():
    """`learn.gesture_cost` c: with gamma 0 a day's value is the mean charged reward, so with nobody in reach
    (rule 6) Q = 0 for waiting, exactly -c for a look or a wave, -penalty for a hand; the greedy action there is
    waiting on every test step, where without the cost the three zeros tie."""
    cost = 0.04
    cfg = resolve("smoke", overrides=["learn.gamma=0", "days=2", "collect.steps_per_day=[400]",
                                      "collect.episode_steps=25", "learn.replay_capacity=800",
                                      "evaluate.test_steps=120", "evaluate.live_steps=40",
                                      f"learn.gesture_cost={cost}"])
    last = run_once(cfg)["days"][-1]
    q6 = last["q_by_rule"]["6"]
    assert q6 == pytest.approx([0.0, -cost, -cost, -cfg.reward.failure_penalty])
    assert last["greedy_by_rule"]["6"][0] == sum(last["greedy_by_rule"]["6"]) > 0
