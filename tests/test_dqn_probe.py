"""`mdarqn env dqn-probe` (issue 11): the handshake AUC and ranking (which the evaluate stage also reports) and
the day-1 rewards by hand, its CLI's refusals, and (slow) a small real run through the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mdarqn_cli.evaluation.dqn_probe import day_one_rewards
from mdarqn_cli.evaluation.metrics import handshake_auc, handshake_ranking
from mdarqn_cli.evaluation.probe import ProbeData

S = 3  # handshake


def test_handshake_auc_by_hand():
    # margins Q_S - max(others): 0.5, -0.25, 0.125, -0.25 (exact in binary) -> positives (steps 0, 1) against
    # negatives (2, 3): pairs (0,2) win, (0,3) win, (1,2) lose, (1,3) tie -> (1 + 1 + 0 + 0.5) / 4 = 0.625
    q = np.array([[0, 0.125, 0, 0.625], [0.5, 0, 0, 0.25], [0.25, 0, 0, 0.375], [0, 0.75, 0, 0.5]])
    acc = [[S], [2, S], [0], [1]]
    assert handshake_auc(q, acc) == pytest.approx(0.625)
    assert handshake_auc(q, [[S], [S], [S], [S]]) is None  # one class only
    # separating perfectly, and reversed
    assert handshake_auc(q[[0, 2]], [[S], [0]]) == 1.0
    assert handshake_auc(q[[0, 2]], [[0], [S]]) == 0.0


def test_handshake_ranking_by_hand():
    # the same four steps: margins 0.5, -0.25 (acceptable) and 0.125, -0.25 (not)
    q = np.array([[0, 0.125, 0, 0.625], [0.5, 0, 0, 0.25], [0.25, 0, 0, 0.375], [0, 0.75, 0, 0.5]])
    r = handshake_ranking(q, [[S], [2, S], [0], [1]])
    assert r == {"auc": pytest.approx(0.625), "margin_acceptable": pytest.approx(0.125),
                 "margin_other": pytest.approx(-0.0625)}
    # a ranking learnt but not acted on: every margin below 0 (no greedy handshake), yet perfectly ordered
    q2 = np.array([[0, 0, 0, -0.25], [0, 0, 0, -0.5], [0, 0, 0, -1.0], [0, 0, 0, -0.75]])
    r2 = handshake_ranking(q2, [[S], [S], [0], [1, 2]])
    assert r2 == {"auc": 1.0, "margin_acceptable": pytest.approx(-0.375), "margin_other": pytest.approx(-0.875)}
    # one kind of step absent: no AUC, no median for the missing kind
    assert handshake_ranking(q2[:2], [[S], [S]]) == {"auc": None, "margin_acceptable": pytest.approx(-0.375),
                                                    "margin_other": None}
    with pytest.raises(ValueError):
        handshake_ranking(q2, [[S]])


def test_day_one_rewards_follow_the_paper():
    data = ProbeData(frames={}, best=np.zeros(4, np.int64), acceptable=[[0]] * 4,
                     action=np.array([S, S, 0, 2]), success=np.array([True, False, False, False]))
    assert day_one_rewards(data, 0.1).tolist() == pytest.approx([1.0, -0.1, 0.0, 0.0])
    assert day_one_rewards(data, 1.0).tolist() == [1.0, -1.0, 0.0, 0.0]


def mdarqn(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args, words", [(["--stream", "sonar"], "--stream"), (["--updates", "0"], "need"),
                                         (["-c", "paper", "-c", "no-such-config"], "no-such-config")])
def test_bad_input_is_one_line_and_exit_2(args, words):
    p = mdarqn("env", "dqn-probe", *args)
    assert p.returncode == 2, p.stderr
    lines = [x for x in p.stderr.strip().splitlines() if x]
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in p.stderr


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1", reason="renders and trains (about 30 s): MDARQN_SLOW=1")
def test_a_small_run_compares_two_learners_on_the_same_steps():
    p = mdarqn("env", "dqn-probe", "-c", "paper", "-c", "paper-sim", "--steps", "50", "--test-steps", "25",
               "--updates", "2", "--every", "1", "--json")
    assert p.returncode == 0, p.stderr
    reports = json.loads(p.stdout)
    assert [r["config"] for r in reports] == ["paper", "paper-sim"]
    assert [r["optimizer"] for r in reports] == ["rmsprop", "adam"]
    assert [r["failure_penalty"] for r in reports] == [0.1, 1.0]
    for r in reports:
        assert [c["updates"] for c in r["curve"]] == [1, 2]
        assert r["train_steps"] == 50 and r["test_steps"] == 25
        assert sum(r["greedy_actions"]) == 25 and 0 <= r["handshake_auc"] <= 1
    # the same gathered steps: the same successes and the same best constant for both
    assert reports[0]["train_handshake_successes"] == reports[1]["train_handshake_successes"]
    assert reports[0]["best_constant_accuracy"] == reports[1]["best_constant_accuracy"]
