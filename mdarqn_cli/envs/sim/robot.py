"""The Pepper-like robot: body yaw and head pitch (driven by attention steering, paper V-B eq. 7-8),
arms that play the four actions (paper V-A), a touch sensor in the right hand.

Sign conventions: yaw > 0 turns the body left (counter-clockwise seen from above, MuJoCo z-up);
pitch > 0 tilts the head camera up. Both are absolute joint angles, 0 = looking straight along +x.
"""

from __future__ import annotations

import math

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import HANDSHAKE, LOOK, WAVE

ARM_JOINTS = ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow", "l_shoulder_pitch", "l_shoulder_roll",
              "l_elbow")


class Robot:
    """Pose state and per-frame joint angles of the robot."""

    def __init__(self, cfg: SimConfig, model) -> None:  # noqa: ANN001 (mujoco.MjModel)
        import mujoco

        self.cfg = cfg
        self.yaw = 0.0
        self.pitch = 0.0
        self._pending = (0.0, 0.0)
        adr = lambda n: int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])  # noqa: E731
        self._yaw_adr, self._pitch_adr = adr("body_yaw"), adr("head_pitch")
        self._arm_adr = np.array([adr(n) for n in ARM_JOINTS])
        self.touch_sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "r_hand_touch")

    def reset(self) -> None:
        """Face straight ahead, head at its neutral pitch, no steering pending."""
        self.yaw, self.pitch, self._pending = 0.0, self.cfg.neutral_pitch_rad, (0.0, 0.0)

    def steer(self, yaw: float, pitch: float) -> None:
        """Queue a relative turn, applied at the start of the next step (clamped to the joint limits)."""
        dy, dp = self._pending
        self._pending = (dy + float(yaw), dp + float(pitch))

    def apply_steering(self) -> None:
        """Turn by the queued amount, within the joint limits."""
        dy, dp = self._pending
        self._pending = (0.0, 0.0)
        c = self.cfg
        self.yaw = float(np.clip(self.yaw + dy, -c.yaw_limit_rad, c.yaw_limit_rad))
        self.pitch = float(np.clip(self.pitch + dp, c.pitch_min_rad, c.pitch_max_rad))

    def arm_angles(self, action: int, frame: int, frames: int) -> np.ndarray:
        """Arm joint angles at one frame of an action: a raised, waving right arm; a right hand held out;
        a nod of the head is left to steering, so looking keeps the arms at rest."""
        u = (frame + 1) / frames
        rest = np.array([0.1, 0.1, 0.3, 0.1, 0.1, 0.3])
        if action == WAVE:
            lift = min(1.0, 3 * u)
            rest[:3] = (0.3 * lift, 2.4 * lift, 0.6 + 0.5 * math.sin(2 * math.pi * 2 * u))
        elif action == HANDSHAKE:
            reach = min(1.0, 2.5 * u)
            rest[:3] = (1.2 * reach, 0.1, 0.3)
        elif action == LOOK:
            rest[3:] = (0.1, 0.1, 0.3)
        return rest

    def write(self, data, action: int, frame: int, frames: int) -> None:  # noqa: ANN001 (mujoco.MjData)
        """Put the pose of one frame into qpos."""
        data.qpos[self._yaw_adr] = self.yaw
        data.qpos[self._pitch_adr] = self.pitch
        data.qpos[self._arm_adr] = self.arm_angles(action, frame, frames)

    def pose(self) -> dict[str, float]:
        """The pose for info["robot_pose"]."""
        return {"yaw": self.yaw, "pitch": self.pitch}
