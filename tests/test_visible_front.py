"""Which way someone faces shows in the depth image too (issue 10 item 1: the oracle's "facing" must be
what the frames show). The geometry of `scene._person_xml` and `people._REST_POSE` puts, at the template
height, a chest 0.15 m and hands about 0.19 m in front of the torso's centre, against a flat back 0.11 m and
the hair 0.128 m behind it. So, pixel by pixel, a person standing 1.2 m straight ahead shows a chest about
40 mm nearer when they face the camera than the back they show when they turn away (scaled by their height),
and the arms, hanging forward, change much of the picture (measured: 35 % of the person's pixels by 15 mm or
more, against 19 % before; the chest 42 mm against 16 mm). With the torso a box symmetric front to back and
the arms hanging straight, the front stood at most 16 mm nearer down the middle.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mdarqn_cli.constants import CROP, HEIGHT, WIDTH  # noqa: E402
from mdarqn_cli.envs.sim import SocialInteractionEnv  # noqa: E402
from mdarqn_cli.envs.sim.people import GROUP, write_people  # noqa: E402


@pytest.fixture(scope="module")
def env():
    e = SocialInteractionEnv()
    yield e
    e.close()


def _render_one(env: SocialInteractionEnv, heading_offset: float | None, distance: float
                ) -> tuple[np.ndarray, float, int]:
    """The depth crop (mm) with one standing person `distance` metres along the camera's axis, turned
    `heading_offset` from facing it (0: facing the camera, pi: back turned; None: nobody there); that
    person's height; and their torso's pixels in the ceiling observer's segmentation pass."""
    env.reset(seed=3)
    crowd, robot = env.crowd, env.robot
    keep = crowd.people[0]
    for q in crowd.people:
        q.active = q is keep and heading_offset is not None
    heading_offset = heading_offset or 0.0
    mujoco.mj_kinematics(env.model, env.data)
    yaw = robot.yaw
    keep.pos = np.array([distance * math.cos(yaw), distance * math.sin(yaw)])
    keep.heading = yaw + math.pi + heading_offset
    keep.behaviour, keep.ready, keep.wave_back = GROUP, False, 0
    keep.joints = np.array([0.08, 0.08, 0.55, 0.08, 0.08, 0.55, 0.0, 0.0])  # people._REST_POSE
    write_people(crowd, env.model, env.data, env._index)
    mujoco.mj_kinematics(env.model, env.data)
    mujoco.mj_camlight(env.model, env.data)
    gray = np.empty((HEIGHT, WIDTH), np.uint8)
    depth = np.empty((HEIGHT, WIDTH), np.uint16)
    env._renderer.render(env.data, gray, depth)
    y0, x0 = (HEIGHT - CROP) // 2, (WIDTH - CROP) // 2
    return depth[y0:y0 + CROP, x0:x0 + CROP].astype(np.int64), keep.height, env.person_pixels()[0][1]


def test_someone_facing_the_camera_is_nearer_at_the_front_than_one_who_turns_away(env):
    empty, _, _ = _render_one(env, None, 1.2)
    front, h, torso_front = _render_one(env, 0.0, 1.2)
    back, h2, torso_back = _render_one(env, math.pi, 1.2)
    assert h == h2
    # The ceiling observer reads who is in view off the torso box's pixels with the front's parts left out
    # (scene.ARM_GROUP): a box symmetric front to back covers the same pixels either way.
    assert torso_front == torso_back > 1000
    k = h / 1.72
    both = (np.abs(front - empty) > 50) & (np.abs(back - empty) > 50)   # the person's pixels in both pictures
    # Down the crop's middle column (the camera pitches down, so compare pixel by pixel, not nearest points):
    # somewhere the front (the chest) is nearer than the back by about 40 mm.
    mid = CROP // 2
    gap = (back - front)[:, mid][both[:, mid]]
    assert gap.max() >= 30 * k, gap.max()
    # and the two pictures differ over much of the person, not in a few pixels (the arms hang forward)
    changed = np.abs(front - back) >= 15
    assert (changed & both).sum() >= 0.28 * both.sum(), ((changed & both).sum(), both.sum())
