"""A world in which the right action can be seen (issue 10): the volunteers' oracle reads only what the
frames show, outcomes follow the visible cues, and calibration says the world is fair."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, assume, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from mdarqn_cli.constants import FRAMES, HANDSHAKE, LOOK, WAIT, WAVE  # noqa: E402
from mdarqn_cli.envs.sim import (  # noqa: E402
    SimConfig,
    SocialInteractionEnv,
    task,  # noqa: E402
)
from mdarqn_cli.envs.sim.calibrate import (  # noqa: E402
    ReturnGains,
    ceiling,
    consistency,
    held_out_seeds,
    label_stats,
    uniform_states,
)
from mdarqn_cli.envs.sim.cues import Cue, observe  # noqa: E402
from mdarqn_cli.envs.sim.people import write_people  # noqa: E402

CFG = SimConfig()


def cue(**kw) -> Cue:
    base = dict(slot=0, distance=1.2, bearing=0.0, facing=1.0, speed=0.0, radial=0.0, hand_out=0.0,
                photo=False, waving=False)
    return Cue(**{**base, **kw})


# -- the rules of task.py's docstring, case by case ------------------------------------------------------
@pytest.mark.parametrize("cues, acceptable, best", [
    ([], [WAIT], WAIT),                                                           # nobody in view
    ([cue(hand_out=1.0)], [HANDSHAKE], HANDSHAKE),                                # hand out, 1.2 m, facing
    ([cue(hand_out=1.0, distance=2.5)], [LOOK, WAVE], WAVE),                      # hand out but out of reach
    ([cue(hand_out=1.0, facing=0.3)], [WAIT, LOOK], WAIT),                        # turned aside: not offered
    ([cue(photo=True, distance=2.5), cue(slot=1, distance=1.5)], [WAIT, LOOK], WAIT),  # a photo wins
    ([cue(distance=3.0)], [LOOK, WAVE], WAVE),                                    # standing, facing, 3 m
    ([cue(distance=4.0)], [WAIT, LOOK], WAIT),                                    # facing but too far
    ([cue(distance=3.0, speed=1.0, radial=-0.9)], [LOOK, WAVE], WAVE),            # coming closer
    ([cue(distance=3.0, speed=1.0, radial=0.0, facing=0.1)], [LOOK, WAVE], LOOK),  # walking across
    ([cue(distance=2.0, speed=1.0, radial=0.9, facing=-0.9)], [WAIT], WAIT),      # walking away
    ([cue(facing=-0.2, distance=2.5)], [WAIT, LOOK], WAIT),                       # standing, turned away
])
def test_the_volunteers_rules(cues, acceptable, best):
    assert task.oracle(cues, CFG) == {"acceptable": acceptable, "best": best}


def test_the_outcome_follows_the_visible_cue_of_whom_the_hand_reaches():
    ready, near = cue(slot=1, distance=1.4, hand_out=1.0), cue(slot=2, distance=1.0)
    assert task.handshake_target([near, ready], CFG) is ready  # the one holding a hand out
    assert task.success_probability(CFG, ready) == CFG.hs_p_ready
    assert task.handshake_target([near], CFG) is near
    assert task.success_probability(CFG, near) == CFG.hs_p_other
    assert task.handshake_target([cue(distance=2.0)], CFG) is None
    assert task.success_probability(CFG, None) == 0.0
    assert task.rewards(0.92, 0.5, 0.1) == [0.0, 0.0, 0.0, 1.0]
    assert task.rewards(0.92, 0.95, 0.1) == [0.0, 0.0, 0.0, -0.1]


def test_who_is_in_view_is_the_network_s_centre_crop():
    """The crop covers |tan| <= 99/297 = 1/3 (198 of 320 columns of a 4:3 camera with 44 degrees vertical)."""
    assert CFG.crop_tan == pytest.approx(1 / 3, abs=2e-3)
    from mdarqn_cli.envs.sim.people import ENGAGED, Crowd
    from mdarqn_cli.envs.sim.scene import draw_layout

    crowd = Crowd(CFG)
    rng = np.random.default_rng(0)
    crowd.reset(draw_layout("cafeteria", rng), rng)
    for p in crowd.people:
        p.active = False
    p = crowd.people[0]
    p.active, p.behaviour, p.height, p.heading, p.joints = True, ENGAGED, 1.72, math.pi, np.zeros(8)
    seen = {}
    for tan in (0.0, 0.30, 0.40, 0.55):  # torso half-width 0.19 m at 2 m: 0.095 in tan
        p.pos = np.array([2.0, 2.0 * tan])
        p.heading = math.atan2(-p.pos[1], -p.pos[0])
        seen[tan] = len(observe(crowd, 0.0, 0.0, CFG, {}, 0.7)) == 1
    # more than a quarter of the torso inside: tan - 0.095 + 0.0475 <= 1/3 <=> tan <= 0.381
    assert seen == {0.0: True, 0.30: True, 0.40: False, 0.55: False}
    # the same person behind a nearer one is hidden
    q = crowd.people[1]
    q.active, q.behaviour, q.height, q.joints = True, ENGAGED, 1.72, np.zeros(8)
    q.pos, q.heading, p.pos, p.heading = np.array([1.2, 0.0]), math.pi, np.array([3.0, 0.0]), math.pi
    assert [c.slot for c in observe(crowd, 0.0, 0.0, CFG, {}, 0.7)] == [1]


# -- labels depend only on what is rendered ---------------------------------------------------------------
HIDDEN = {"engagement": st.floats(0.0, 1.0), "shook": st.booleans(), "ready": st.booleans(),
          "timer": st.integers(-5, 30), "patience": st.integers(1, 20), "interrupted": st.booleans(),
          "age": st.integers(0, 50), "wave_back": st.integers(0, 6)}


@pytest.fixture(scope="module")
def rendering_env():
    e = SocialInteractionEnv()
    yield e
    e.close()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 6), hidden=st.fixed_dictionaries(HIDDEN),
       who=st.integers(0, 5))
# A hand held out beside the crop (CI found it when the labels first read Cue.hand_in_view): not a handshake.
@example(seed=572, steps=3, who=0, hidden={"engagement": 0.0, "shook": False, "ready": False, "timer": 0,
                                           "patience": 1, "interrupted": False, "age": 0, "wave_back": 0})
def test_labels_depend_only_on_what_is_rendered(rendering_env, seed, steps, hidden, who):
    """Change a person's hidden state after the frames: the re-rendered last frame is identical, and so is
    the volunteers' judgement of it."""
    env = rendering_env
    _, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    obs = None
    for _ in range(steps):
        obs, _, _, _, info = env.step(int(rng.integers(4)))
    if obs is None:
        obs, _, _, _, info = env.step(WAIT)
    crowd, r = env.crowd, env.robot
    # end_step ran after the frames; it moves nobody, but may have let someone leave or arrive, and an arrival
    # may take the slot of someone who just left (not yet dressed: the frames never showed them)
    assume({q.slot for q in crowd.active()} == set(env.frame_start))
    assume(all(q.dressed for q in crowd.active()))
    before = task.oracle(observe(crowd, r.yaw, r.pitch, env.config, env.frame_start, (FRAMES - 1) * 0.1,
                                 hands=env.hands_in_view()), env.config)
    p = crowd.people[who]
    for k, v in hidden.items():
        setattr(p, k, v)
    gray, depth = np.empty_like(obs["gray"][-1]), np.empty_like(obs["depth"][-1])
    write_people(crowd, env.model, env.data, env._index)
    import mujoco

    mujoco.mj_kinematics(env.model, env.data)
    mujoco.mj_camlight(env.model, env.data)
    env._renderer.render(env.data, gray, depth)
    assert np.array_equal(gray, obs["gray"][-1]) and np.array_equal(depth, obs["depth"][-1])
    after = task.oracle(observe(crowd, r.yaw, r.pitch, env.config, env.frame_start, (FRAMES - 1) * 0.1,
                                hands=env.hands_in_view()), env.config)  # the hands as the re-posed frame shows them
    assert after == before == info["oracle"]


# -- outcomes follow the cues; calibration -----------------------------------------------------------------
@pytest.fixture(scope="module")
def walk():
    # Every other look/wave state and every sixth wait state branches 30-step continuations: about half the cost
    # of branching all, still over 50 states of each kind.
    gains = ReturnGains(every=2, wait_every=6)
    infos = uniform_states(1200, held_out_seeds(8, 3), visit=gains)
    return infos, gains


def test_ready_looking_targets_succeed_and_others_fail(walk):
    infos, _ = walk
    ready = [i["rewards"][HANDSHAKE] > 0 for i in infos if i["rule"] == 1]
    other = [i["rewards"][HANDSHAKE] > 0 for i in infos if i["rule"] != 1]
    assert len(ready) >= 100 and len(other) >= 500
    assert np.mean(ready) >= 0.8
    # binomial at hs_p_other: mean + 4 standard deviations
    p = CFG.hs_p_other
    assert np.mean(other) <= p + 4 * math.sqrt(p * (1 - p) / len(other))


def test_labels_are_neither_rare_nor_trivial_and_rewards_prefer_them(walk):
    infos, gains = walk
    labels = label_stats(infos)
    assert 0.15 <= labels["handshake_acceptable"] <= 0.35
    assert max(labels["constant"].values()) <= 0.6
    c = consistency(infos, gains)
    assert c["handshake_reward_when_labelled"] >= 0.6
    assert c["handshake_reward_otherwise"] <= 0.0
    assert c["look_wave_states"] >= 50 and c["look_wave_return_gain"] > 0.0
    # Where waiting is best, its gains over waving and looking are measured on the same states; a return
    # difference over 30 steps is bounded by 30 * (1 + penalty) (paper V-C: +1 or -penalty per step).
    assert c["wait_states"] >= 50 and len(gains.wait_over_wave) == len(gains.wait_over_look) == c["wait_states"]
    bound = 30 * (1 + 0.1)
    assert all(abs(g) <= bound for g in gains.wait_over_wave + gains.wait_over_look)
    assert c["wait_gain_over_wave_se"] > 0.0
    # The wait-only states (nobody to engage) are a subset of the wait-best ones, branched the same way.
    wait_only = sum(list(i["oracle"]["acceptable"]) == [WAIT] for i in infos)
    assert 0 < c["wait_only_states"] <= c["wait_states"] and c["wait_only_states"] <= wait_only
    assert set(gains.wait_only_over_look) <= set(gains.wait_over_look)


def test_a_random_continuation_is_shared_by_the_branches_of_a_state():
    """Common random numbers: from one snapshot, the same first action under the same state's random
    continuation returns the same; the next state branched draws its own continuation; the oracle's
    continuation draws nothing."""
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    env = SocialInteractionEnv(CFG, 0.1, render=False)
    try:
        env.reset(seed=held_out_seeds(1, 5)[0])
        gains = ReturnGains(horizon=30, uniform=True)
        a, b = gains._returns(env, (WAIT, WAIT), random_continuation=True)
        assert a == b and gains._branched == 1
        gains._returns(env, (WAIT,))
        assert gains._branched == 1
        draws = [gains._returns(env, (WAIT,), random_continuation=True)[0] for _ in range(6)]
        assert gains._branched == 7 and len(set(draws)) > 1  # each branched state has its own draws
    finally:
        env.close()


def test_the_ceiling_observer_who_reads_the_picture_agrees_with_the_oracle():
    infos = uniform_states(150, held_out_seeds(3, 4), render=True)
    c = ceiling(infos)
    assert c["steps"] == 150 and c["accuracy"] >= 0.95
    assert c["fpr"] is not None and c["fpr"] <= 0.03


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="the probe at its defaults: renders 10,200 steps, trains two streams (12-13 minutes on 2 "
                           "cores with bf16 units, about 4 GB of memory): set MDARQN_SLOW=1")
def test_the_probe_at_its_defaults_learns_above_the_constant_baseline():
    """At smaller budgets (600 or 1,200 training steps, one stream) the probe did not beat the constant action on
    its 150 held-out steps (0.353 and 0.520 against 0.593); at the issue's first defaults it did (0.648 against
    0.502); at today's defaults it clears the issue's margin of 0.25 (README "The probe's defaults")."""
    from mdarqn_cli.evaluation.probe import TARGET_ABOVE_CONSTANT, TRAIN_BASE, probe

    r = probe()
    assert r["train_steps"] == 9600 and r["test_steps"] == 600 and r["updates_per_stream"] == 1800
    assert (r["target"], r["input_norm"], r["downsample"]) == ("acceptable", True, 3)
    # the held-out worlds are calibration's, far from the training worlds
    assert min(held_out_seeds(24, 0)) > TRAIN_BASE + 384
    assert r["accuracy"] > r["best_constant_accuracy"] + TARGET_ABOVE_CONSTANT
    assert set(r["per_stream"]) == {"gray", "depth"}


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="a small probe: renders 1,350 steps, trains one stream (60-90 s on 2 cores; CI runs it "
                           "beside the fault checks): set MDARQN_SLOW=1")
def test_a_small_probe_learns_above_the_constant_baseline():
    """Issue 10's "a small env probe run that learns above the constant baseline", run by CI: the probe's
    own gather, pooled depth stream and acceptable set, 1,200 training steps, 8 passes (296 updates), scored on 150
    steps of held-out worlds (about 60 s). Measured on the validation split (seeds from 850,000, never these), three
    initialisations at this size: 0.743-0.752 against 0.647 for the best constant action (TPR 0.38-0.61). This call
    (bf16, 2026-12-24): 0.727 against 0.493, TPR 0.929, FPR 0.164."""
    from mdarqn_cli.evaluation.probe import probe

    r = probe(1200, 150, epochs=8, streams=("depth",))
    assert r["train_steps"] == 1200 and r["test_steps"] == 150 and r["updates_per_stream"] == 296
    assert r["accuracy"] >= r["best_constant_accuracy"] + 0.1
    assert sum(c > 0 for c in r["chosen"]) >= 2  # not one action everywhere
    assert r["tpr"] > 0  # it offers a hand where one is held out


def test_the_probe_scores_each_rule_on_the_steps_it_decided():
    """Hand-made steps: rule 1 twice (one right), rule 6 once (right), no rule 3 step (None, not 0)."""
    import numpy as np

    from mdarqn_cli.evaluation.probe import ProbeData, per_rule

    data = ProbeData(frames={}, best=np.array([3, 3, 0]), acceptable=[[3], [3], [0]], rule=np.array([1, 1, 6]))
    out = per_rule(np.array([3, 2, 0]), data)
    assert out["1"] == {"cue": "hand held out", "steps": 2, "accuracy": 0.5}
    assert out["6"]["accuracy"] == 1.0 and out["6"]["steps"] == 1
    assert out["3"] == {"cue": "facing, near", "steps": 0, "accuracy": None}
    assert set(out) == {"1", "2", "3", "4", "5", "6"}


def test_the_probe_s_shift_moves_a_stack_by_hand():
    import numpy as np
    import torch

    from mdarqn_cli.evaluation.probe import random_shift, translate

    x = torch.arange(2 * 4 * 5, dtype=torch.float32).reshape(2, 4, 5)  # [T, H, W]
    down_left = translate(x, 1, -2)  # out[t, i, j] = x[t, clip(i - 1), clip(j + 2)]
    assert down_left[0].tolist() == [[2, 3, 4, 4, 4], [2, 3, 4, 4, 4], [7, 8, 9, 9, 9], [12, 13, 14, 14, 14]]
    assert torch.equal(down_left[1], down_left[0] + 20)  # both frames of the stack move alike
    assert torch.equal(translate(x, 0, 0), x)
    batch = torch.stack([x, x + 100])
    assert random_shift(batch, 0, np.random.default_rng(0)) is batch
    moved = random_shift(batch, 1, np.random.default_rng(3))
    offsets = np.random.default_rng(3).integers(-1, 2, size=(2, 2))  # the same draws, by hand
    for k in range(2):
        assert torch.equal(moved[k], translate(batch[k], *map(int, offsets[k])))


def test_probe_refuses_a_shift_out_of_range_in_one_line(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--shift", "41"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == ["error: --shift must be 0-40 pixels (got 41)"]
