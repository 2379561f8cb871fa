"""`SocialInteractionEnv`: the simulated public place as a gymnasium environment (DESIGN.md section 5).

A decision plays out over 8 camera frames at 10 frames/s (paper IV: a state is the 8 most recent
frames); those frames, grey uint8 and depth uint16 millimetres, are the next state. `info` always
describes the state in the returned observation, i.e. the next decision: its oracle, the counterfactual
reward of each action (outcomes are pre-drawn), the robot pose, stimuli for non-greedy steering
(paper V-B) and the scene. After `scene_steps` decisions the scene is redrawn: the step returns
truncated=True and the caller resets (stepping on keeps the same scene and keeps saying truncated).

info keys:
- "oracle": {"acceptable": sorted actions, "best": action}: the volunteers' judgement of what the eight
  frames show (task.oracle over cues.observe, taken at the last frame, before the world moves on);
- "cues": the per-person cues behind it (cues.Cue as dicts; for analysis, never shown to the agent);
- "rewards": the reward each of the 4 actions would get now; step(a) returns rewards[a] exactly;
- "robot_pose": {"yaw", "pitch"} absolute joint angles in radians (yaw > 0 left, pitch > 0 up);
- "stimuli": {"movement": [x, y] pixel centroid of what moved between the first and last frame
  (x right, y down, 320x240) or None, "sound": {"direction": radians relative to the body's heading,
  > 0 left} or None}: what non-greedy steering turns toward;
- "scene": {"layout", "people" (present now), "episode" (scenes since the last seeded reset)};
- "handshake_p": the success probability behind rewards[3] (for analysis; the agent never sees it);
- "rule", "rule_slot": which of task.py's rules decided the label (1 handshake ... 6 nobody to engage), and
  the person slot it is about (None for rule 6);
- "ceiling" (with `ceiling_observer` set, rendering): the same rules judged from who the segmented picture
  shows inside the crop instead of the oracle's geometry (calibration's visible-state ceiling);
- after step(): "outcome": {"action", "handshake": "success" | "failure" | None}.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import asdict  # noqa: E402

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mdarqn_cli.config_sim import SimConfig  # noqa: E402
from mdarqn_cli.constants import FRAMES, HANDSHAKE, HEIGHT, N_ACTIONS, WAIT, WIDTH  # noqa: E402
from mdarqn_cli.envs.sim import task  # noqa: E402
from mdarqn_cli.envs.sim.cues import Cue, observe  # noqa: E402
from mdarqn_cli.envs.sim.people import Crowd, PeopleIndex, wrap, write_people  # noqa: E402
from mdarqn_cli.envs.sim.renderer import GreyDepthRenderer  # noqa: E402
from mdarqn_cli.envs.sim.robot import Robot  # noqa: E402
from mdarqn_cli.envs.sim.scene import ARM_GROUP, ScenePool, build_xml, draw_layout  # noqa: E402


class SocialInteractionEnv(gym.Env):
    """A Pepper-like robot among 0-6 people who behave and react; actions 0 wait, 1 look, 2 wave,
    3 handshake; reward +1 successful handshake, -failure_penalty unsuccessful, 0 otherwise (paper V-C)."""

    metadata = {"render_modes": []}

    def __init__(self, config: SimConfig | None = None, failure_penalty: float = 0.1, *,
                 render: bool = True) -> None:
        """`render=False` returns black frames and skips GL entirely: the world's dynamics, outcomes and
        oracle do not depend on pixels, so calibration runs that way (movement stimuli are then None)."""
        self.config = config or SimConfig()
        self.render_frames = bool(render)
        self.failure_penalty = float(failure_penalty)
        self.observation_space = gym.spaces.Dict({
            "gray": gym.spaces.Box(0, 255, (FRAMES, HEIGHT, WIDTH), np.uint8),
            "depth": gym.spaces.Box(0, np.iinfo(np.uint16).max, (FRAMES, HEIGHT, WIDTH), np.uint16),
        })
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.model = mujoco.MjModel.from_xml_string(build_xml(self.config))
        self.data = mujoco.MjData(self.model)
        self._pool = ScenePool(self.model)
        self._index = PeopleIndex(self.model)
        self._torso = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, f"p{i}_torso") for i in range(6)]
        self._right_hand = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, f"p{i}_rhand") for i in range(6)]
        self._camera = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "head")
        self.robot = Robot(self.config, self.model)
        self.crowd = Crowd(self.config)
        self._renderer: GreyDepthRenderer | None = None
        self._rng: np.random.Generator | None = None
        self._scene_key = 0
        self._episode = -1
        self._steps = 0
        self._layout = ""
        self._decision: dict = {}
        self._cues: list[Cue] = []
        #: Each present person's position at the last step's first frame (their gait in cues.observe).
        self.frame_start: dict[int, np.ndarray] = {}
        #: Calibration only: also judge each state from who the segmented picture shows (info["ceiling"]).
        self.ceiling_observer = False
        self._ceiling_cues: list[Cue] = []

    # -- gymnasium API ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Draw a new scene; with a seed, restart the world's random stream (it fully determines what
        follows). Without one, the next scene of the current stream. s_0: 8 frames of the robot idling."""
        super().reset(seed=seed)
        if seed is not None or self._rng is None:
            self._rng = np.random.Generator(np.random.PCG64(0 if seed is None else int(seed)))
            self._episode = -1
        self._episode += 1
        rng = self._rng
        cfg = self.config
        self._layout = str(cfg.layouts[int(rng.integers(len(cfg.layouts)))])
        layout = draw_layout(self._layout, rng)
        self._pool.apply(layout, rng)
        self.robot.reset()
        self.crowd.reset(layout, rng)
        self._scene_key = int(rng.integers(2**62))
        self._steps = 0
        obs = self._play(WAIT)
        self.crowd.end_step(self._step_rng(0))
        return obs, self._next_decision(obs)

    def _step_rng(self, part: int) -> np.random.Generator:
        """The random stream of the current decision (`part` 0: the world moving on after the frames and the
        next outcome; 1: people's reactions to the action): fixed by the scene and the step index alone, so
        two continuations of one state meet the same arrivals and the same luck at the same step whatever
        the robot did (common random numbers for calibration's return gains)."""
        return np.random.Generator(np.random.PCG64([self._scene_key, self._steps, part]))

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        """Play `action` over 8 frames; the frames are the next state (see the module docstring)."""
        if self._rng is None:
            raise RuntimeError("step() before reset()")
        if not self.action_space.contains(int(action)):
            raise ValueError(f"action {action!r} is not one of 0..{N_ACTIONS - 1}")
        action = int(action)
        d = self._decision
        reward = d["rewards"][action]
        success = action == HANDSHAKE and reward > 0
        self.robot.apply_steering()
        self.crowd.react(action, d["yaw"], d["target"], success, self._step_rng(1), d["acceptable"])
        obs = self._play(action)
        self._steps += 1
        self.crowd.see_gaze(self.robot.yaw)
        self.crowd.end_step(self._step_rng(0))
        info = self._next_decision(obs)
        shake = None if action != HANDSHAKE else ("success" if success else "failure")
        info["outcome"] = {"action": action, "handshake": shake}
        return obs, reward, False, self._steps >= self.config.scene_steps, info

    def steer(self, yaw: float, pitch: float) -> None:
        """Relative body-yaw / head-pitch turn (radians; yaw > 0 left, pitch > 0 up), applied at the start
        of the next step and clamped to the joint limits (attention steering, paper eq. 8)."""
        self.robot.steer(yaw, pitch)

    def hands_in_view(self) -> dict[int, bool]:
        """Slot -> whether the centre of that person's right hand projects inside the network's centre crop
        through the head camera, at the posed frame (`cues.Cue.hand_in_view`): |x / z| and |y / z| in the
        camera's frame within `crop_tan`, in front of the lens."""
        d, lim = self.data, self.config.crop_tan
        rot = d.cam_xmat[self._camera].reshape(3, 3)
        out: dict[int, bool] = {}
        for p in self.crowd.active():
            x, y, z = rot.T @ (d.geom_xpos[self._right_hand[p.slot]] - d.cam_xpos[self._camera])
            out[p.slot] = bool(-z > 0.05 and abs(x / -z) <= lim and abs(y / -z) <= lim)
        return out

    def person_pixels(self) -> dict[int, tuple[int, int]]:
        """Torso pixels of each person slot (inside the network's centre crop, in the whole frame) at the
        last rendered frame, from a segmentation pass without people's arms, so that an offered hand does not
        hide its own torso (calibration's ceiling observer; needs rendering)."""
        from mdarqn_cli.constants import CROP

        if self._renderer is None:
            raise RuntimeError("person_pixels() needs a rendering environment after reset()")
        seg = self._renderer.segment(self.data, hide_groups=(ARM_GROUP,))
        top, left = (HEIGHT - CROP) // 2, (WIDTH - CROP) // 2
        crop = seg[top:top + CROP, left:left + CROP]
        return {slot: (int((crop == g).sum()), int((seg == g).sum())) for slot, g in enumerate(self._torso)}

    def snapshot(self) -> dict:
        """The world's whole dynamic state (people, robot pose, random stream, pending decision): with
        `restore`, two continuations can be played from the same state (calibration's return gains)."""
        import copy

        state = {"crowd": self.crowd, "decision": self._decision, "cues": self._cues}
        snap = copy.deepcopy(state)
        snap.update(rng=copy.deepcopy(self._rng.bit_generator.state), steps=self._steps, episode=self._episode,
                    scene_key=self._scene_key,
                    layout=self._layout, robot=(self.robot.yaw, self.robot.pitch, self.robot._pending))
        return snap

    def restore(self, snap: dict) -> None:
        """Return to a `snapshot` (the snapshot stays usable for another restore)."""
        import copy

        state = copy.deepcopy({"crowd": snap["crowd"], "decision": snap["decision"], "cues": snap["cues"]})
        self.crowd, self._decision, self._cues = state["crowd"], state["decision"], state["cues"]
        self._rng.bit_generator.state = copy.deepcopy(snap["rng"])
        self._steps, self._episode, self._layout = snap["steps"], snap["episode"], snap["layout"]
        self._scene_key = snap["scene_key"]
        self.robot.yaw, self.robot.pitch, self.robot._pending = snap["robot"]

    def close(self) -> None:
        """Free the GL context (with its own context current, FACTS.md)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- internals -----------------------------------------------------------------------------------
    def _play(self, action: int) -> dict:
        """Advance people and robot through 8 frames of `action`, rendering each."""
        if self._renderer is None and self.render_frames:
            self._renderer = GreyDepthRenderer(self.model, "head", self.config.depth_near_mm,
                                               self.config.depth_far_mm)
        alloc = np.empty if self.render_frames else np.zeros
        gray = alloc((FRAMES, HEIGHT, WIDTH), np.uint8)
        depth = alloc((FRAMES, HEIGHT, WIDTH), np.uint16)
        dt = self.config.frame_dt
        start: dict[int, np.ndarray] = {}
        for f in range(FRAMES):
            self.crowd.advance(dt)
            self.robot.write(self.data, action, f, FRAMES)
            if self._renderer is not None:
                write_people(self.crowd, self.model, self.data, self._index)
                mujoco.mj_kinematics(self.model, self.data)
                mujoco.mj_camlight(self.model, self.data)
                self._renderer.render(self.data, gray[f], depth[f])
            if f == 0:
                start.update({p.slot: p.pos.copy() for p in self.crowd.active()})
        # What the frames show is judged now, before engagement decays and people come and go (end_step).
        self.frame_start = start
        if self._renderer is None:  # the last frame was not drawn: pose it anyway, to project the hands
            write_people(self.crowd, self.model, self.data, self._index)
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
        hands = self.hands_in_view()
        self._cues = observe(self.crowd, self.robot.yaw, self.robot.pitch, self.config, start,
                             (FRAMES - 1) * dt, hands=hands)
        if self.ceiling_observer and self._renderer is not None:
            self._ceiling_cues = observe(self.crowd, self.robot.yaw, self.robot.pitch, self.config, start,
                                         (FRAMES - 1) * dt, pixels=self.person_pixels(), hands=hands)
        return {"gray": gray, "depth": depth}

    def _next_decision(self, obs: dict) -> dict:
        """Pre-draw the outcome of the coming decision from what the frames showed; describe it."""
        cfg = self.config
        target_cue = task.handshake_target(self._cues, cfg)
        p = task.success_probability(cfg, target_cue)
        u = float(self._step_rng(2).random())
        rewards = task.rewards(p, u, self.failure_penalty)
        target = None if target_cue is None else self.crowd.people[target_cue.slot]
        oracle = task.oracle(self._cues, cfg)
        self._decision = {"yaw": self.robot.yaw, "target": target, "rewards": rewards,
                          "acceptable": tuple(oracle["acceptable"])}
        sound = self.crowd.sound
        rule, about = task.judge(self._cues, cfg)
        return {
            "oracle": oracle,
            "rule": rule,
            "rule_slot": None if about is None else about.slot,
            "cues": [asdict(c) for c in self._cues],
            "rewards": list(rewards),
            "robot_pose": self.robot.pose(),
            "stimuli": {"movement": self._movement(obs["gray"]) if self.render_frames else None,
                        "sound": None if sound is None else {"direction": wrap(sound["direction"] - self.robot.yaw)}},
            "scene": {"layout": self._layout, "people": self.crowd.count(), "episode": self._episode},
            "handshake_p": p,
            **({"ceiling": task.oracle(self._ceiling_cues, cfg)} if self.ceiling_observer else {}),
        }

    def _movement(self, gray: np.ndarray) -> list[float] | None:
        """Centroid (x, y) in 320x240 pixels of what changed between the first and last frame."""
        moved = np.abs(gray[-1].astype(np.int16) - gray[0].astype(np.int16)) > self.config.movement_threshold
        ys, xs = np.nonzero(moved)
        if len(xs) < self.config.movement_min_pixels:
            return None
        return [float(xs.mean()), float(ys.mean())]
