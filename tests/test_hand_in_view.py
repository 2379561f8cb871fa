"""An offered hand counts only where the network's crop shows it (issue 10 item 1: the labels are what the eight
frames show). Checked against the picture itself: a segmentation pass says where the hand's pixels are."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mdarqn_cli.constants import CROP, HANDSHAKE, HEIGHT, LOOK, N_ACTIONS, WAIT, WAVE, WIDTH  # noqa: E402
from mdarqn_cli.envs.sim import SimConfig, SocialInteractionEnv, task  # noqa: E402
from mdarqn_cli.envs.sim.cues import Cue  # noqa: E402
from mdarqn_cli.envs.sim.people import APPROACHING, ENGAGED, Crowd  # noqa: E402
from mdarqn_cli.envs.sim.scene import Layout  # noqa: E402

CFG = SimConfig()
TOP, LEFT = (HEIGHT - CROP) // 2, (WIDTH - CROP) // 2


def test_a_hand_held_out_beside_the_crop_is_not_an_offer():
    seen = Cue(slot=0, distance=1.0, bearing=0.0, facing=1.0, speed=0.0, radial=0.0, hand_out=1.0, photo=False,
               waving=False, hand_in_view=True)
    beside = Cue(**{**seen.__dict__, "hand_in_view": False})
    assert task.oracle([seen], CFG) == {"acceptable": [HANDSHAKE], "best": HANDSHAKE}
    # Someone near and facing the robot, hand not seen: greet them (rule 3); a hand offered to them mostly fails.
    assert task.oracle([beside], CFG) == {"acceptable": [LOOK, WAVE], "best": WAVE}
    assert task.success_probability(CFG, task.handshake_target([beside], CFG)) == CFG.hs_p_other
    assert task.success_probability(CFG, task.handshake_target([seen], CFG)) == CFG.hs_p_ready


def test_the_label_says_handshake_exactly_where_the_picture_shows_the_offered_hand():
    """Over rendered steps of held-out worlds, for every person holding a hand out (arm cue), torso in view,
    standing, facing, within reach: where the label counts them ready, the hand's own pixels lie inside the crop;
    where the hand's centre projects outside it (by the camera's own projection of the hand's position), the
    label does not. Before this check, 38 % of the steps labelled "hand held out" showed no pixel of the hand; now
    all but a few (a hand hidden behind someone nearer) show it."""
    env = SocialInteractionEnv(CFG)
    hand = [mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, f"p{i}_rhand") for i in range(6)]
    cam = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_CAMERA, "head")
    f = (HEIGHT / 2) / math.tan(math.radians(env.model.cam_fovy[cam]) / 2)
    offered, shown, beside = 0, 0, 0
    try:
        for seed in range(850_000, 850_012):
            rng = np.random.default_rng(seed)
            _, info = env.reset(seed=seed)
            for _ in range(25):
                seg = None
                for c in info["cues"]:
                    if not (c["hand_out"] >= CFG.hand_out_min and c["distance"] <= CFG.hs_reach_max_m
                            and c["facing"] >= CFG.hs_facing_min and c["speed"] < CFG.walking_speed
                            and not c["photo"]):
                        continue
                    seg = env._renderer.segment(env.data) if seg is None else seg  # noqa: SLF001 (test of the picture)
                    inside = int((seg[TOP:TOP + CROP, LEFT:LEFT + CROP] == hand[c["slot"]]).sum())
                    d = env.data
                    v = d.cam_xmat[cam].reshape(3, 3).T @ (d.geom_xpos[hand[c["slot"]]] - d.cam_xpos[cam])
                    u, w = WIDTH / 2 + f * v[0] / -v[2], HEIGHT / 2 - f * v[1] / -v[2]
                    centre_inside = LEFT <= u < LEFT + CROP and TOP <= w < TOP + CROP
                    if c["hand_in_view"]:
                        offered, shown = offered + 1, shown + (inside > 0)
                    if not centre_inside:
                        beside += 1
                        assert not c["hand_in_view"], (seed, c, u, w)
                        if info["rule_slot"] == c["slot"]:
                            assert info["rule"] != 1
                _, _, _, truncated, info = env.step(int(rng.integers(N_ACTIONS)))
                if truncated:
                    _, info = env.reset()
    finally:
        env.close()
    assert offered >= 20 and beside >= 5, (offered, beside)
    assert shown >= 0.95 * offered, (shown, offered)


def test_rendering_or_not_the_hands_are_judged_alike():
    """Calibration walks the world without drawing it; the hands are posed and projected all the same."""
    rendered, blind = SocialInteractionEnv(CFG), SocialInteractionEnv(CFG, render=False)
    try:
        for env in (rendered, blind):
            env.reset(seed=850_003)
        for k in range(40):
            a = k % N_ACTIONS
            (_, _, _, _, i1), (_, _, _, _, i2) = rendered.step(a), blind.step(a)
            assert [c["hand_in_view"] for c in i1["cues"]] == [c["hand_in_view"] for c in i2["cues"]]
            assert i1["oracle"] == i2["oracle"] and i1["rewards"] == i2["rewards"]
    finally:
        rendered.close()
        blind.close()


def test_someone_ready_steps_up_in_front_of_the_robot_s_gaze():
    """`Crowd.offer_point`: offer_distance_m from the robot, at offer_bearing_rad from the yaw it last showed; and a
    short step is walked, not abandoned at its first slow frame (it used to be: at 0.25 m a person "arrived"
    before moving)."""
    crowd = Crowd(CFG)
    crowd.layout = Layout("room", (-20.0, 20.0, -20.0, 20.0), (), (), 3.0, 1.0)
    crowd.robot_yaw = 0.4
    goal = crowd.offer_point()
    assert math.hypot(*goal) == pytest.approx(CFG.offer_distance_m, abs=1e-12)
    assert math.atan2(goal[1], goal[0]) == pytest.approx(0.4 + CFG.offer_bearing_rad, abs=1e-12)
    p = crowd.people[0]
    p.active, p.behaviour, p.speed = True, APPROACHING, 1.0
    p.pos, p.vel, p.heading, p.age, p.patience = np.array([3.0, 0.0]), np.zeros(2), 0.0, 0, 3
    p.goal = np.array([3.0, 0.3])
    for frame in range(16):  # two decisions of eight frames; end_step would age the approach between them
        crowd.advance(0.1)
        if p.behaviour == ENGAGED:
            break
        if frame == 7:
            p.age += 1
    assert p.behaviour == ENGAGED and math.hypot(*(p.pos - p.goal)) < 0.12


@pytest.mark.parametrize("follow", [0.15, 0.0])
def test_an_offered_hand_follows_the_robot_s_gaze(follow):
    """`sim.offer_follow_rad`: someone holding out a hand, when the robot turns its body by pi/6 (as stimulus steering
    does, paper V-B), steps back in front of its gaze and holds the hand out again inside the crop within three
    decisions, and is labelled ready again. Without it they stay where they stood: their hand, at the old gaze's
    -0.1 rad, is now -0.62 rad off the camera's axis, beyond the crop's half-angle atan(1/3) = 0.32 rad."""
    cfg = SimConfig(layouts=("corridor",), max_people=1, arrival_rate=0.0, offer_follow_rad=follow)
    env = SocialInteractionEnv(cfg, render=False)
    try:
        env.reset(seed=2)
        p = env.crowd.people[0]
        for q in env.crowd.people:
            q.active = q is p
        p.active, p.dressed, p.behaviour, p.shook, p.ready = True, False, ENGAGED, False, True
        p.pos, p.vel, p.face_point = env.crowd.offer_point(), np.zeros(2), np.zeros(2)
        p.heading = math.atan2(-p.pos[1], -p.pos[0])
        p.engagement, p.timer, p.patience = 0.9, 20, 20
        for _ in range(2):
            _, _, _, _, info = env.step(WAIT)
        assert env.hands_in_view()[0] and info["oracle"]["acceptable"] == [HANDSHAKE]
        env.steer(math.pi / 6, 0.0)
        _, _, _, _, info = env.step(WAIT)
        assert not env.hands_in_view()[0]   # the turn left the hand beside the crop
        seen = []
        for _ in range(3):
            _, _, _, _, info = env.step(WAIT)
            seen.append(env.hands_in_view().get(0, False) and info["oracle"]["acceptable"] == [HANDSHAKE])
        assert any(seen) == (follow > 0), seen
        if follow:
            assert math.hypot(*(p.pos - env.crowd.offer_point())) < 0.7   # arrived (or held off the spot)
    finally:
        env.close()


def test_the_contact_sheet_says_when_a_hand_is_held_out_beside_the_crop():
    from mdarqn_cli.envs.sim.preview import row_label

    c = {"slot": 2, "distance": 1.0, "facing": 1.0, "speed": 0.0, "hand_out": 1.0, "photo": False,
         "hand_in_view": False}
    info = {"oracle": {"acceptable": [LOOK, WAVE], "best": WAVE}, "cues": [c], "rule": 3, "rule_slot": 2,
            "scene": {"layout": "cafeteria"}}
    assert "1.0m facing +1.0 standing hand out beside the crop" in row_label(info, None)
    assert "standing hand out)" in row_label({**info, "cues": [{**c, "hand_in_view": True}]}, None)
