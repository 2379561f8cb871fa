"""What the reward leaves to chance, as a campaign records it (issue 10's ceiling explained; README "Where the
accuracy is lost"): the test set stage's tied gestures, the evaluate stage's count of them chosen, the report."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from cli import assert_reward_ties_agree

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.yaml"


def _mdarqn(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("MDARQN_CRASH_AT", None)
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=600)


def test_a_campaign_records_the_reward_s_ties_and_its_report_says_what_they_cost(tmp_path):
    run = tmp_path / "ties"
    r = _mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "days=1", "--model", "mdqn",
                "--streams", "depth", "--no-augment", "--set", "evaluate.test_steps=60",
                "--set", "collect.episode_steps=20")
    assert r.returncode == 0, r.stderr
    r = _mdarqn("campaign", "run", "--run", str(run), "--quiet")
    assert r.returncode == 0, r.stderr
    assert assert_reward_ties_agree(run) >= 3  # 60 uniform steps hold a few wait-only ones (23 % of steps)
    status = _mdarqn("campaign", "status", "--run", str(run))
    ties = json.loads((run / "testset" / "DONE.json").read_text())["metrics"]["ceiling"]["reward_ties"]
    assert f"({ties['accuracy']:.3f} with the reward's ties at random)" in status.stdout
    from mdarqn_cli.report.rundata import read_run
    from mdarqn_cli.report.summary import reward_blind

    chosen = json.loads((run / "day_01" / "evaluate" / "metrics.json").read_text())["test"]["fused"]["reward_ties"]
    from mdarqn_cli.constants import ACTION_LETTERS, ACTIONS
    from mdarqn_cli.report.summary import campaign_summary

    base = campaign_summary(read_run(run))["baselines"]
    clause = reward_blind(read_run(run), base)
    assert chosen["chosen"] > 0 and clause is not None  # the seeded run chooses tied gestures: the clause is there
    assert clause.startswith(f"{chosen['chosen']} of day 1's ")
    best = base["untied"]["best_constant"]
    assert clause.endswith(f"on the {chosen['untied_steps']} test steps without such a tie its accuracy is "
                           f"{chosen['untied_accuracy']:.3f} against {best['accuracy']:.3f} for the best constant "
                           f"action there ({ACTION_LETTERS[ACTIONS.index(best['action'])]} {best['action']})")


def test_tied_choices_by_hand():
    """Four steps: a handshake step (no ties), wait-only with look and wave tied (wave chosen: counted), wait-only
    with nothing tied but wait (wave chosen: wrong, but not a tie), wait-only with wave tied (wait chosen: right)."""
    import pytest

    from mdarqn_cli.evaluation.metrics import tied_choices

    acceptable = [[3], [0], [0], [0]]
    assert tied_choices([3, 2, 2, 0], acceptable, [None, [0, 1, 2], [0], [0, 2]]) == {
        "steps": 2, "chosen": 1, "untied_steps": 2, "untied_accuracy": 0.5}  # right at the handshake, not the wave
    assert tied_choices([0], [[0]], [[0, 1]])["untied_accuracy"] is None  # no step without a tie
    with pytest.raises(ValueError, match="differ in length"):
        tied_choices([0], [[0]], [])


def test_the_verdict_counts_wrong_choices_the_reward_cannot_tell_from_waiting(tmp_path):
    """Built runs: day 2 chose a tied gesture at 3 of its 4 wrong steps; the test set's ceiling with ties at random
    is 0.8. A day evaluated before the count existed says nothing; a day with no tied gesture chosen neither."""
    from test_report import done, make_campaign, write_evaluate

    from mdarqn_cli.report.rundata import read_run
    from mdarqn_cli.report.summary import campaign_summary, reward_blind, summary_line, summary_table

    root = make_campaign(tmp_path / "c", days=2)
    write_evaluate(root, 1, 0.5, 0.0, 0.0, 0, 0)
    assert reward_blind(read_run(root)) is None
    write_evaluate(root, 2, 0.5, 0.0, 0.0, 0, 0)  # 8 steps: 4 wrong
    m = root / "day_02" / "evaluate" / "metrics.json"
    metrics = json.loads(m.read_text())
    metrics["test"]["fused"]["reward_ties"] = {"steps": 5, "chosen": 3, "untied_steps": 3, "untied_accuracy": 1 / 3}
    m.write_text(json.dumps(metrics))
    done(root / "testset", 0, {"ceiling": {"accuracy": 1.0, "tpr": 1.0, "fpr": 0.0, "reward_ties": {
        "wait_only_states": 6, "wave_as_wait": 0.8, "look_as_wait": 1.0, "accuracy": 0.8}}})
    run = read_run(root)
    expected = ("3 of day 2's 4 wrong choices are gestures where only waiting is right and the next frames are "
                "those after waiting, so the reward cannot tell them from waiting (the ceiling with such ties at "
                "random: 0.800)")
    assert reward_blind(run) == expected
    base = {"untied": {"best_constant": {"action": "look", "accuracy": 2 / 3}}}
    assert reward_blind(run, base) == expected + ("; on the 3 test steps without such a tie its accuracy is 0.333 "
                                                  "against 0.667 for the best constant action there (L look)")
    s = campaign_summary(run)
    assert "ceiling accuracy 1.000 (0.800 with the reward's ties at random)" in summary_line(s)
    assert summary_table(s).row("The ceiling, the reward's ties at random")["Accuracy"] == "0.800"
    metrics["test"]["fused"]["reward_ties"] = {"steps": 5, "chosen": 0, "untied_steps": 3, "untied_accuracy": 1.0}
    m.write_text(json.dumps(metrics))
    assert reward_blind(read_run(root)) is None
