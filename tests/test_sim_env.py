"""The simulated social environment: real MuJoCo rendering at the real size (DESIGN.md section 5)."""

from __future__ import annotations

import hashlib
import math
import multiprocessing as mp
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from mdarqn_cli.constants import CROP, FRAMES, HANDSHAKE, HEIGHT, WAIT, WIDTH  # noqa: E402
from mdarqn_cli.envs.sim import SimConfig, SocialInteractionEnv  # noqa: E402
from mdarqn_cli.envs.sim.people import ENGAGED  # noqa: E402
from mdarqn_cli.errors import UserError  # noqa: E402


@pytest.fixture(scope="module")
def env():
    e = SocialInteractionEnv()
    yield e
    e.close()


def _digest(obs: dict) -> str:
    h = hashlib.sha256()
    h.update(obs["gray"].tobytes())
    h.update(obs["depth"].tobytes())
    return h.hexdigest()


def _run(env: SocialInteractionEnv, seed: int, actions: list[int]) -> tuple[list[str], list[float], list]:
    obs, info = env.reset(seed=seed)
    digests, rewards, infos = [_digest(obs)], [], [info]
    for a in actions:
        obs, r, _, _, info = env.step(a)
        digests.append(_digest(obs))
        rewards.append(r)
        infos.append(info)
    return digests, rewards, infos


def test_observation_is_eight_real_frames_of_each_modality(env):
    obs, info = env.reset(seed=3)
    assert obs["gray"].shape == (FRAMES, HEIGHT, WIDTH) and obs["gray"].dtype == np.uint8
    assert obs["depth"].shape == (FRAMES, HEIGHT, WIDTH) and obs["depth"].dtype == np.uint16
    assert env.observation_space.contains(obs)
    assert obs["gray"].std() > 5  # a lit scene, not a black or blank frame
    for a in (1, 2, 3):
        obs, reward, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(obs) and terminated is False
        assert obs["gray"][-1].std() > 5
    assert set(info) >= {"oracle", "rewards", "robot_pose", "stimuli", "scene", "outcome"}
    o = info["oracle"]
    assert o["acceptable"] == sorted(o["acceptable"]) and o["best"] in o["acceptable"]
    assert len(info["rewards"]) == 4 and info["rewards"][:3] == [0.0, 0.0, 0.0]
    assert info["outcome"] == {"action": 3, "handshake": "success" if reward > 0 else "failure"}
    assert info["scene"]["layout"] in SimConfig().layouts and 0 <= info["scene"]["people"] <= 6


def test_same_seed_same_actions_give_identical_frames_and_rewards(env):
    actions = [0, 1, 2, 3, 2, 3]
    other = SocialInteractionEnv()
    try:
        a = _run(env, 11, actions)
        b = _run(other, 11, actions)
    finally:
        other.close()
    assert a[0] == b[0] and a[1] == b[1]
    assert [i["oracle"] for i in a[2]] == [i["oracle"] for i in b[2]]
    c = _run(env, 12, actions)
    assert c[0][0] != a[0][0]


def test_depth_is_z_depth_in_mm_with_zero_outside_the_sensor_limits():
    # Camera exactly at 1.2 m, level: the bottom-centre pixel's ray meets the floor at
    # 1.2 / tan(half vertical FOV at that pixel centre) metres ahead, independent of the scene.
    cfg = SimConfig(layouts=("cafeteria",), max_people=0, arrival_rate=0.0, neutral_pitch_rad=0.0)
    e = SocialInteractionEnv(cfg)
    try:
        obs, _ = e.reset(seed=4)
        depth = obs["depth"][-1]
        half = math.radians(cfg.fovy_deg / 2)
        expected = 1000 * cfg.camera_height_m / (math.tan(half) * (HEIGHT / 2 - 0.5) / (HEIGHT / 2))
        assert abs(int(depth[HEIGHT - 1, WIDTH // 2]) - expected) < 8
        # The cafeteria's far wall is 7 m or more away: beyond the sensor's far limit, so no reading.
        assert depth[HEIGHT // 2, WIDTH // 2] == 0
        nonzero = obs["depth"][obs["depth"] > 0]
        assert nonzero.min() >= cfg.depth_near_mm and nonzero.max() <= cfg.depth_far_mm
    finally:
        e.close()


def test_reward_equals_the_counterfactual_reward_announced_before_the_action():
    e = SocialInteractionEnv(render=False)
    rng = np.random.default_rng(0)
    _, info = e.reset(seed=21)
    successes_where_acceptable = successes = 0
    for _ in range(600):
        a = int(rng.integers(4))
        before = info
        _, r, _, truncated, info = e.step(a)
        assert r == before["rewards"][a]
        assert before["rewards"][HANDSHAKE] in (1.0, -0.1)
        if a == HANDSHAKE and r > 0:
            successes += 1
            successes_where_acceptable += HANDSHAKE in before["oracle"]["acceptable"]
            assert info["outcome"]["handshake"] == "success"
        if truncated:
            _, info = e.reset()
    assert successes >= 5
    assert successes_where_acceptable / successes >= 0.6


def test_failure_penalty_sets_the_reward_of_a_failed_handshake():
    e = SocialInteractionEnv(SimConfig(max_people=0, arrival_rate=0.0), failure_penalty=0.5, render=False)
    _, info = e.reset(seed=1)
    assert info["rewards"] == [0.0, 0.0, 0.0, -0.5]
    _, r, _, _, info = e.step(HANDSHAKE)
    assert r == -0.5 and info["outcome"]["handshake"] == "failure"
    assert info["oracle"] == {"acceptable": [WAIT], "best": WAIT}


def test_steering_turns_the_view_and_is_clamped_to_the_joint_limits(env):
    cfg = env.config
    obs0, info = env.reset(seed=5)
    still, _, _, _, _ = env.step(WAIT)
    env.reset(seed=5)
    env.steer(0.5, -0.2)
    turned, _, _, _, info = env.step(WAIT)
    assert info["robot_pose"]["yaw"] == pytest.approx(0.5)
    assert info["robot_pose"]["pitch"] == pytest.approx(cfg.neutral_pitch_rad - 0.2)
    assert np.abs(turned["gray"][-1].astype(int) - still["gray"][-1].astype(int)).mean() > 3
    env.steer(10.0, 10.0)
    _, _, _, _, info = env.step(WAIT)
    assert info["robot_pose"] == {"yaw": cfg.yaw_limit_rad, "pitch": cfg.pitch_max_rad}


def test_a_person_ready_to_shake_hands_holds_a_hand_out_in_the_depth_image():
    cfg = SimConfig(layouts=("corridor",), max_people=1, arrival_rate=0.0)
    e = SocialInteractionEnv(cfg)
    try:
        nearest, pixels = {}, {}
        for ready in (True, False):
            e.reset(seed=2)
            p = e.crowd.people[0]
            p.active, p.dressed, p.behaviour, p.shook = True, False, ENGAGED, False
            p.pos, p.vel, p.heading, p.height = np.array([1.3, 0.0]), np.zeros(2), math.pi, 1.72
            p.face_point, p.engagement, p.timer, p.joints = np.zeros(2), 0.3, 50, np.zeros(8)
            p.ready = ready
            obs, _, _, _, info = e.step(WAIT)
            # The network's view: the 198x198 centre crop. The offered hand must show in its middle third,
            # at about the camera's height (it was raised to the crop's top edge before), and within the
            # sensor's range at this distance.
            top, left = (HEIGHT - CROP) // 2, (WIDTH - CROP) // 2
            crop = obs["depth"][-1][top:top + CROP, left:left + CROP].astype(int)
            nearest[ready] = int(crop[crop > 0].min())
            rows, cols = np.nonzero((crop > 0) & (crop < 850))
            if ready:
                assert rows.size > 200 and rows.min() > CROP / 3 and rows.mean() < 2 * CROP / 3
                assert not (crop[rows.min():rows.max() + 1, cols.min():cols.max() + 1] == 0).any()
            assert (HANDSHAKE in info["oracle"]["acceptable"]) == ready
            assert info["handshake_p"] == (cfg.hs_p_ready if ready else cfg.hs_p_other)
            # The ceiling observer's segmentation leaves arms out: the offered hand, which covers part of the
            # torso in the picture, does not hide it from that observer.
            torso = e._torso[0]
            drawn = int((e._renderer.segment(e.data) == torso).sum())
            pixels[ready] = (e.person_pixels()[0], drawn)
        # Chest front at about 1.3 - 0.15 - 0.12 (camera ahead of the body axis) = 1.03 m, the relaxed hands
        # (0.19 m forward, at hip height, where the camera's downward pitch shortens z-depth a little) about as
        # near; the held-out hand reaches about half a metre closer.
        assert nearest[False] > 950
        assert nearest[True] < 850
        assert pixels[True][0] == pixels[False][0]  # same torso, same place: the same count without arms
        assert pixels[True][1] < pixels[False][1] - 500  # drawn with arms, the offered hand covers the torso
    finally:
        e.close()


def test_scene_is_redrawn_after_scene_steps():
    e = SocialInteractionEnv(SimConfig(scene_steps=3), render=False)
    _, info = e.reset(seed=7)
    assert info["scene"]["episode"] == 0
    flags = [e.step(0)[3] for _ in range(3)]
    assert flags == [False, False, True]
    _, info = e.reset()
    assert info["scene"]["episode"] == 1
    _, info = e.reset(seed=7)
    assert info["scene"]["episode"] == 0


def test_sim_config_from_dict_rejects_unknown_keys_and_round_trips():
    cfg = SimConfig.from_dict({"max_people": 3, "layouts": ["corridor"]})
    assert cfg.max_people == 3 and cfg.layouts == ("corridor",)
    assert SimConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(UserError, match="max_peple"):
        SimConfig.from_dict({"max_peple": 3})
    with pytest.raises(UserError, match="layouts"):
        SimConfig.from_dict({"layouts": ["moon"]})


def test_registered_gymnasium_id():
    import gymnasium as gym

    import mdarqn_cli.envs  # noqa: F401

    e = gym.make("mdarqn/SocialInteraction-v0", render=False)
    try:
        obs, info = e.reset(seed=0)
        assert obs["gray"].shape == (FRAMES, HEIGHT, WIDTH) and "oracle" in info
    finally:
        e.close()


def _child(seed: int, q) -> None:  # noqa: ANN001
    e = SocialInteractionEnv()
    digests, rewards, _ = _run(e, seed, [1, 3])
    e.close()
    q.put((digests, rewards))


def test_env_runs_in_a_spawned_process_and_matches_the_parent(env):
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_child, args=(13, q))
    proc.start()
    child = q.get(timeout=120)
    proc.join(timeout=60)
    assert proc.exitcode == 0
    assert child == _run(env, 13, [1, 3])[:2]


def test_preview_command_writes_a_contact_sheet(tmp_path):
    from PIL import Image

    from mdarqn_cli.cli.env import app

    result = CliRunner().invoke(app, ["preview", "--steps", "2", "--out", str(tmp_path / "p"), "--seed", "1"])
    assert result.exit_code == 0, result.output
    png = tmp_path / "p" / "preview.png"
    with Image.open(png) as im:
        assert im.format == "PNG"
        assert im.size == (6 * WIDTH // 2, 2 * (HEIGHT // 2 + 16))


def test_the_contact_sheet_names_the_reward_s_ties_where_only_waiting_is_right():
    from mdarqn_cli.envs.sim.preview import row_label

    info = {"oracle": {"acceptable": [0], "best": 0}, "cues": [], "rule": 6, "rule_slot": None,
            "scene": {"layout": "corridor"}}
    assert row_label(info, 0, (0, 1, 2)) == ("corridor in view=0  acceptable=wait  best=wait: nobody to engage  "
                                          "reward ties: look/wave  -> wait")
    assert row_label(info, 0, (0,)).endswith("reward ties: none  -> wait")
    assert "reward ties" not in row_label(info, 0)  # not measured (a step where more than waiting is right)


def test_rendering_does_not_change_the_world():
    actions = [1, 2, 3, 0, 2, 3, 3, 1]
    with_frames = SocialInteractionEnv()
    without = SocialInteractionEnv(render=False)
    try:
        a, b = _run(with_frames, 31, actions), _run(without, 31, actions)
    finally:
        with_frames.close()
        without.close()
    assert a[1] == b[1]
    strip = lambda infos: [{k: v for k, v in i.items() if k != "stimuli"} for i in infos]  # noqa: E731
    assert strip(a[2]) == strip(b[2])


def _person(crowd, slot: int, behaviour: str, pos, heading: float, engagement: float):
    p = crowd.people[slot]
    p.active, p.behaviour, p.shook, p.dressed = True, behaviour, False, False
    p.pos, p.vel, p.heading, p.engagement = np.array(pos, float), np.zeros(2), heading, engagement
    p.face_point, p.timer, p.goal = np.zeros(2), 10, np.array(pos, float)
    return p


def test_people_react_to_waves_photos_and_handshakes_as_the_issue_says():
    from mdarqn_cli.constants import LOOK, WAIT, WAVE
    from mdarqn_cli.envs.sim.people import LEAVING, PHOTO, Crowd
    from mdarqn_cli.envs.sim.scene import draw_layout

    cfg = SimConfig()
    crowd = Crowd(cfg)
    rng = np.random.default_rng(0)
    crowd.reset(draw_layout("cafeteria", rng), rng)
    for p in crowd.people:
        p.active = False
    facing = _person(crowd, 0, ENGAGED, (2.0, 0.0), math.pi, 0.1)  # 2 m ahead, facing the robot
    away = _person(crowd, 1, ENGAGED, (2.0, 0.3), 0.0, 0.1)  # facing away: does not see the robot
    aside = _person(crowd, 2, ENGAGED, (0.5, 2.0), math.atan2(-2.0, -0.5), 0.1)  # sees it, not faced by it
    photo = _person(crowd, 3, PHOTO, (3.0, -0.5), math.atan2(0.5, -3.0), 0.3)
    crowd.react(WAVE, 0.0, None, False, rng, acceptable=(LOOK, WAVE))  # rule 3: a wave is welcome
    # proximity at 2 m: 1.2 - 2/5 = 0.8
    assert facing.engagement == pytest.approx(0.1 + cfg.wave_gain * 0.8)
    assert away.engagement == pytest.approx(0.1)
    assert aside.engagement == pytest.approx(0.1)  # gestures reach whom the robot faces
    assert photo.behaviour == LEAVING and photo.engagement == 0.0 and photo.interrupted
    assert facing.put_off == aside.put_off == 0

    # A wave that nobody faced can answer puts off whoever sees it.
    facing.behaviour = LEAVING
    crowd.react(WAVE, 0.0, None, False, rng, acceptable=(WAIT,))
    assert aside.engagement == pytest.approx(0.1 - cfg.misplaced_annoyance)
    # ... and, the label being wait, none of those who see it comes over on their own for put_off_steps.
    assert aside.put_off == cfg.put_off_steps and away.put_off == 0

    # An accepted handshake: the person shakes, then walks away and does not offer a hand again.
    near = _person(crowd, 4, ENGAGED, (1.1, 0.0), math.pi, 0.9)
    near.ready = True
    crowd.react(HANDSHAKE, 0.0, near, True, rng, acceptable=(HANDSHAKE,))
    assert near.shook and near.shaking and not near.ready
    crowd.end_step(rng)
    assert near.behaviour == LEAVING and near.readiness() == 0.0


def test_a_look_where_the_label_is_wait_keeps_passers_by_from_coming_over_for_put_off_steps():
    """Issue 10 item 3: where the label is "wait", a gesture must cost future success. A look or a wave the
    label does not accept, where no hand is held out, puts off whoever sees it for `put_off_steps` decisions:
    a passer-by among them does not come over on their own (else 4 % a decision), and is free to again after
    that. The look itself costs no engagement; a look the label accepts, or any gesture where the label is a
    handshake, puts off nobody; whoever does not see the robot is not put off."""
    from mdarqn_cli.constants import LOOK, WAIT, WAVE
    from mdarqn_cli.envs.sim.people import APPROACHING, PASSING, Crowd
    from mdarqn_cli.envs.sim.scene import draw_layout

    rng = np.random.default_rng(0)
    crowd = Crowd(SimConfig(put_off_steps=300, arrival_rate=0.0))
    crowd.reset(draw_layout("cafeteria", rng), rng)
    for p in crowd.people:
        p.active = False
    walker = _person(crowd, 0, PASSING, (3.0, 1.5), math.atan2(-1.5, -3.0), 0.0)  # sees the robot, not faced
    blind = _person(crowd, 1, PASSING, (3.0, -1.5), 0.0, 0.0)  # walking away from the robot: does not see it
    for p in (walker, blind):
        p.goal = np.array([-5.0, 5.0])  # far: they do not arrive and vanish
    crowd.react(LOOK, 0.0, None, False, rng, acceptable=(WAIT, LOOK))  # a conversation: a look is accepted
    crowd.react(WAVE, 0.0, None, False, rng, acceptable=(HANDSHAKE,))  # a hand held out: wrong, not put-off
    assert walker.put_off == 0
    crowd.react(LOOK, 0.0, None, False, rng, acceptable=(WAIT,))  # nobody to engage: misplaced
    assert walker.put_off == 300 and blind.put_off == 0 and walker.engagement == 0.0
    for left in range(299, 0, -1):
        walker.age = 0
        crowd.end_step(rng)
        assert walker.behaviour == PASSING and walker.put_off == left
    # Put-off over: 4 % a decision again, so within 300 decisions they turn to approach (1 - 0.96^300 ~ 1).
    for _ in range(300):
        walker.age = 0
        crowd.end_step(rng)
        if walker.behaviour == APPROACHING:
            break
    assert walker.behaviour == APPROACHING


def test_put_off_steps_is_validated():
    from mdarqn_cli.errors import UserError

    for bad in (-1, 1.5):
        with pytest.raises(UserError, match="put_off_steps"):
            SimConfig(put_off_steps=bad)


def test_dressed_alike_changes_only_what_the_grey_camera_shows():
    """`sim.dressed_alike` (README "Why the grey stream stays blind"): the same seed and actions give the same
    labels, rewards and depth frames as the people's own shades; everyone wears `ALIKE_SHADES`, and the grey
    frames differ wherever someone is in view."""
    from mdarqn_cli.envs.sim.people import ALIKE_SHADES

    actions = [1, 2, 3, 0, 2, 1, 3, 3]
    worlds = [SocialInteractionEnv(SimConfig()), SocialInteractionEnv(SimConfig(dressed_alike=True))]
    runs = []
    for w in worlds:
        obs, info = w.reset(seed=5)
        steps = [(obs, info["oracle"], None)]
        for a in actions:
            obs, r, _, _, info = w.step(a)
            steps.append((obs, info["oracle"], r))
        runs.append(steps)
    (own, alike), grey_differs = runs, 0
    for (o1, label1, r1), (o2, label2, r2) in zip(own, alike, strict=True):
        assert label1 == label2 and r1 == r2
        assert np.array_equal(o1["depth"], o2["depth"])
        grey_differs += not np.array_equal(o1["gray"], o2["gray"])
    assert grey_differs == len(own)  # this scene has people in view at every step
    shades = [[p.shades for p in w.crowd.people if p.active] for w in worlds]
    assert shades[1] and all(np.array_equal(s, ALIKE_SHADES) for s in shades[1])
    assert not all(np.array_equal(s, ALIKE_SHADES) for s in shades[0])
    for w in worlds:
        w.close()
    with pytest.raises(UserError, match="dressed_alike"):
        SimConfig(dressed_alike="yes")


def test_a_seeded_scene_does_not_remember_the_scenes_before_it():
    """Episodes are independent (exact resume, collect workers): a seeded reset after a long run in the same
    world gives what the same seed gives in a fresh world, step after step."""
    actions = [1, 2, 3, 0, 2, 1] * 5
    used = SocialInteractionEnv(SimConfig(), render=False)
    used.reset(seed=11)
    for a in actions * 3:
        used.step(a)
    fresh = SocialInteractionEnv(SimConfig(), render=False)
    got = [_run_world(used, 22, actions), _run_world(fresh, 22, actions)]
    assert got[0] == got[1]
    used.close()
    fresh.close()


def _run_world(env: SocialInteractionEnv, seed: int, actions: list[int]) -> list:
    _, info = env.reset(seed=seed)
    out = [(info["oracle"], info["rewards"])]
    for a in actions:
        _, r, _, _, info = env.step(a)
        out.append((r, info["oracle"], info["rewards"], [round(p.pos[0], 9) for p in env.crowd.people]))
    return out


def _alone(cfg: SimConfig):
    from mdarqn_cli.envs.sim.people import Crowd
    from mdarqn_cli.envs.sim.scene import draw_layout

    rng = np.random.default_rng(0)
    crowd = Crowd(cfg)
    crowd.reset(draw_layout("cafeteria", rng), rng)
    for p in crowd.people:
        p.active = False
    return crowd, rng


def test_a_misplaced_wave_engages_nobody_without_misplaced_engages():
    """`sim.misplaced_engages` off (README "Can the rewards teach the labels?"): where the label is wait (a
    conversation: {wait, look}), a wave at someone the robot faces puts them off as before and no longer raises their
    engagement, so it cannot draw them over; with the key on (the world before) it raises it by wave_gain x
    proximity. A welcome look there still engages."""
    from mdarqn_cli.constants import LOOK, WAVE
    from mdarqn_cli.envs.sim.people import GROUP

    for engages in (True, False):
        crowd, rng = _alone(SimConfig(misplaced_engages=engages))
        talker = _person(crowd, 0, GROUP, (2.0, 0.0), math.pi, 0.1)  # faced, facing the robot: receptive
        crowd.react(WAVE, 0.0, None, False, rng, acceptable=(WAIT, LOOK))
        want = 0.1 + SimConfig().wave_gain * 0.8 if engages else 0.1  # proximity at 2 m: 0.8
        assert talker.engagement == pytest.approx(want) and talker.put_off == SimConfig().put_off_steps
        crowd.react(LOOK, 0.0, None, False, rng, acceptable=(WAIT, LOOK))
        assert talker.engagement == pytest.approx(want + SimConfig().look_gain * 0.8)


def test_someone_ignored_walks_away_with_ignored_leave_p():
    """`sim.ignored_leave_p`: where the label is a greeting, an engaged person within engage range, facing the robot,
    no hand out, whom the robot faces and waits at, walks away with that probability; a look keeps them; someone
    with a hand out, or one the robot does not face, is not affected, nor anyone where the label accepts waiting.
    At 1 it is certain, at 0 (the world before) it never happens."""
    from mdarqn_cli.constants import LOOK, WAVE
    from mdarqn_cli.envs.sim.people import LEAVING

    crowd, rng = _alone(SimConfig(ignored_leave_p=1.0))
    near = _person(crowd, 0, ENGAGED, (2.0, 0.0), math.pi, 0.3)
    ready = _person(crowd, 1, ENGAGED, (1.0, -0.1), math.pi, 0.9)
    ready.ready = True
    aside = _person(crowd, 2, ENGAGED, (0.5, 2.0), math.atan2(-2.0, -0.5), 0.3)  # not faced
    crowd.react(LOOK, 0.0, None, False, rng, acceptable=(LOOK, WAVE))
    assert near.behaviour != LEAVING  # greeted: they stay (and step in: engagement 0.3 + 0.22 x 0.8 > 0.45)
    near.behaviour = ENGAGED
    crowd.react(WAIT, 0.0, None, False, rng, acceptable=(LOOK, WAVE))
    assert near.behaviour == LEAVING and ready.behaviour == ENGAGED and aside.behaviour == ENGAGED
    # where the label accepts waiting (someone at the edge of the gaze, the crop showing nobody to greet): nobody
    crowd, rng = _alone(SimConfig(ignored_leave_p=1.0))
    near = _person(crowd, 0, ENGAGED, (2.0, 0.0), math.pi, 0.3)
    crowd.react(WAIT, 0.0, None, False, rng, acceptable=(WAIT,))
    assert near.behaviour == ENGAGED
    crowd, rng = _alone(SimConfig(ignored_leave_p=0.0))
    near = _person(crowd, 0, ENGAGED, (2.0, 0.0), math.pi, 0.3)
    crowd.react(WAIT, 0.0, None, False, rng, acceptable=(LOOK, WAVE))
    assert near.behaviour == ENGAGED
    # over many ignored people at 0.3, the share that leaves is 0.3 (binomial, n = 2,000: sd 0.010)
    crowd, rng = _alone(SimConfig(ignored_leave_p=0.3))
    left = 0
    for _ in range(2000):
        p = _person(crowd, 0, ENGAGED, (2.0, 0.0), math.pi, 0.3)
        crowd.react(WAIT, 0.0, None, False, rng, acceptable=(LOOK, WAVE))
        left += p.behaviour == LEAVING
    assert abs(left / 2000 - 0.3) < 0.04


def test_a_misplaced_gesture_deters_newcomers_for_misplaced_deters_steps():
    """`sim.misplaced_deters_steps` N: after a look or a wave where only waiting is right, nobody new arrives for N
    decisions (arrival_rate 1: otherwise one arrives every decision); a welcome gesture deters nobody; after N
    decisions people arrive again."""
    from mdarqn_cli.constants import LOOK

    crowd, rng = _alone(SimConfig(misplaced_deters_steps=3, arrival_rate=1.0))
    crowd.react(LOOK, 0.0, None, False, rng, acceptable=(WAIT, LOOK))  # accepted: nobody deterred
    assert crowd.deterred == 0
    crowd.react(LOOK, 0.0, None, False, rng, acceptable=(WAIT,))
    arrived = []
    for _ in range(5):
        crowd.end_step(rng)
        arrived.append(crowd.count())
        for p in crowd.people:
            p.active = False  # keep room for the next arrival
    assert arrived == [0, 0, 0, 1, 1]


def test_the_new_reaction_keys_are_validated():
    for kwargs, name in (({"ignored_leave_p": 1.5}, "ignored_leave_p"), ({"misplaced_deters_steps": -1},
                                                                           "misplaced_deters_steps")):
        with pytest.raises(UserError, match=name):
            SimConfig(**kwargs)
