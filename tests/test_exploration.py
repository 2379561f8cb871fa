"""`policy.exploration` (named deviations, issue 11): "cyclic" explores with wait, look, wave, handshake in turn
by the day's step index, as the authors' released histories show on days 1-3; "shuffled" explores each turn of four
steps with the four actions once, in a fresh order per turn; "uniform" is the paper's draw."""

from __future__ import annotations

import numpy as np
import pytest
from cli import SMOKE, mdarqn

from mdarqn_cli.agent.policy import EXPLORATIONS, epsilon_greedy, turn_action
from mdarqn_cli.config import resolve
from mdarqn_cli.data.logs.reader import InteractionLogReader
from mdarqn_cli.protocol.stages import collect


def test_cyclic_exploration_takes_the_steps_index_mod_4_with_one_draw():
    q = np.array([0.0, 0.0, 0.0, 1.0])  # greedy would be handshake
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    got = [epsilon_greedy(q, 1.0, rng, cycle_step=t) for t in range(9)]
    assert got == [(t % 4, False) for t in range(9)]
    for _ in range(9):  # exactly the epsilon draw per step, no second draw for the action
        twin.random()
    assert rng.random() == twin.random()
    # greedy steps are untouched by the cycle
    assert epsilon_greedy(q, 0.0, np.random.default_rng(0), cycle_step=1) == (3, True)
    assert EXPLORATIONS == ("uniform", "cyclic", "shuffled")


def test_shuffled_turns_are_permutations_in_fresh_orders_without_the_acting_generator():
    turns = [[turn_action("shuffled", 4 * k + i, (0, 1)) for i in range(4)] for k in range(64)]
    assert all(sorted(turn) == [0, 1, 2, 3] for turn in turns)  # each action once per turn of four steps
    # 64 turns in one fixed order by chance: (1/24)^63; all 24 orders seen in 64 turns with overwhelming odds
    assert len({tuple(t) for t in turns}) > 12
    # no action always follows another inside a turn: a wave (2) is followed by each of the other three somewhere
    after_wave = {t[t.index(2) + 1] for t in turns if t.index(2) < 3}
    assert after_wave == {0, 1, 3}
    # deterministic per (key, step): a resumed or parallel worker draws the same turn; another key another order
    assert turns == [[turn_action("shuffled", 4 * k + i, (0, 1)) for i in range(4)] for k in range(64)]
    other = [[turn_action("shuffled", 4 * k + i, (0, 2)) for i in range(4)] for k in range(64)]
    assert other != turns
    assert [turn_action("cyclic", t) for t in range(6)] == [0, 1, 2, 3, 0, 1]
    assert turn_action("uniform", 3) is None
    with pytest.raises(ValueError):
        turn_action("round", 0)
    # the turn's action is passed to the policy as its cycle step: still exactly one draw, the epsilon's
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    got = [epsilon_greedy(np.zeros(4), 1.0, rng, cycle_step=turn_action("shuffled", t, (0, 1)))[0] for t in range(8)]
    assert got == turns[0] + turns[1]
    for _ in range(8):
        twin.random()
    assert rng.random() == twin.random()


def test_uniform_exploration_draws_the_action():
    q = np.zeros(4)
    rng, twin = np.random.default_rng(7), np.random.default_rng(7)
    a, greedy = epsilon_greedy(q, 1.0, rng)
    twin.random()
    assert (a, greedy) == (int(twin.integers(4)), False)


def test_the_papers_exploration_keeps_its_collect_fingerprint():
    uniform = resolve(SMOKE)
    cyclic = resolve(SMOKE, overrides=["policy.exploration=cyclic"])
    assert "exploration" not in collect.config_slice(uniform, 1)["policy"]  # campaigns from before the key
    assert collect.config_slice(cyclic, 1)["policy"]["exploration"] == "cyclic"


@pytest.mark.parametrize("exploration", EXPLORATIONS)
def test_a_campaigns_exploratory_steps_follow_its_exploration(tmp_path, exploration):
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", f"policy.exploration={exploration}")
    mdarqn("stage", "run", "collect", "--day", "1", "--run", str(run), "--quiet", "--accept-code-change")
    with InteractionLogReader(run / "day_01/collect/interactions.mcap") as log:
        records = log.records()
    explored = [(r["step"], r["action"]) for r in records if not r["greedy"]]
    assert len(records) == 12 and len(explored) >= 8  # smoke: 12 steps at epsilon 1.0-0.82
    in_turn = [a == t % 4 for t, a in explored]
    if exploration == "cyclic":
        assert all(in_turn), explored
    elif exploration == "shuffled":  # the turn's order, seeded by the campaign's seed and the day
        assert all(a == turn_action("shuffled", t, (0, 1)) for t, a in explored), explored
        by_turn: dict[int, list[int]] = {}
        for t, a in explored:
            by_turn.setdefault(t // 4, []).append(a)
        assert all(len(set(acts)) == len(acts) for acts in by_turn.values()), explored  # no action twice a turn
    else:  # 12 uniform draws all in turn by chance: 4^-8 at most
        assert not all(in_turn), explored


def test_an_unknown_exploration_is_one_line_and_exit_2(tmp_path):
    r = mdarqn("campaign", "new", str(tmp_path / "r"), "--config", str(SMOKE), "--set", "policy.exploration=round",
               check=False)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "error: policy.exploration: expected one of uniform, cyclic, shuffled, got 'round'"], r.stderr
    assert not (tmp_path / "r").exists()


def test_the_papers_steering_keeps_its_fingerprints():
    from mdarqn_cli.protocol.stages import evaluate

    paper = resolve(SMOKE)
    still = resolve(SMOKE, overrides=["steering.attention=false", "steering.stimulus=false"])
    for stage in (collect, evaluate):
        assert not {"attention", "stimulus"} & set(stage.config_slice(paper, 1)["steering"])  # as before the keys
        assert stage.config_slice(still, 1)["steering"]["attention"] is False
        assert stage.config_slice(still, 1)["steering"]["stimulus"] is False


@pytest.mark.parametrize("attention", [True, False])
def test_greedy_steps_are_steered_by_attention_only_when_asked(tmp_path, attention):
    """At epsilon 0 every step is greedy: the paper's steering marks each step's attention (eq. 7-8) and turns
    the robot there; with `steering.attention` false no step is marked and the head turns only to a stimulus."""
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "policy.epsilon_start=0",
           "--set", "policy.epsilon_end=0", "--set", f"steering.attention={str(attention).lower()}")
    mdarqn("stage", "run", "collect", "--day", "1", "--run", str(run), "--quiet", "--accept-code-change")
    with InteractionLogReader(run / "day_01/collect/interactions.mcap") as log:
        records = log.records()
    assert len(records) == 12 and all(r["greedy"] for r in records)
    marks = [r["attention_mark"] for r in records]
    assert all(m is not None for m in marks) if attention else all(m is None for m in marks)
    if attention:  # the marks turned the robot (eq. 8) on some step
        assert any(r["robot_pose"]["yaw"] != 0.0 for r in records), [r["robot_pose"] for r in records]


def test_with_neither_steering_the_head_never_turns(tmp_path):
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE), "--set", "steering.attention=false",
           "--set", "steering.stimulus=false")
    mdarqn("stage", "run", "collect", "--day", "1", "--run", str(run), "--quiet", "--accept-code-change")
    with InteractionLogReader(run / "day_01/collect/interactions.mcap") as log:
        poses = [r["robot_pose"] for r in log.records()]
    from mdarqn_cli.config_sim import SimConfig

    assert len(poses) == 12  # the reset pose at every step: straight ahead, head at its neutral pitch
    assert all(p == {"yaw": 0.0, "pitch": SimConfig().neutral_pitch_rad} for p in poses), poses


@pytest.mark.parametrize("overrides, named", [
    ([], []),
    (["policy.exploration=cyclic"], ["exploring wait, look, wave, handshake in turn"]),
    (["policy.exploration=shuffled"], ["exploring the four actions in turns of a shuffled order"]),
    (["steering.attention=false"], ["no attention steering"]),
    (["steering.stimulus=false"], ["no turn towards a stimulus"]),
    (["policy.exploration=cyclic", "steering.attention=false", "steering.stimulus=false"],
     ["exploring wait, look, wave, handshake in turn", "a head that never turns"]),
])
def test_the_summary_names_the_deviations(overrides, named):
    from pathlib import Path

    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    run = RunData(root=Path("x"), config=resolve("paper", overrides=overrides).to_dict(), days=[])
    assert paper_setting_differences(run) == named
