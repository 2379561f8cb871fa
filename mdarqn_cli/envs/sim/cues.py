"""What the eight frames show of each person, as the network sees them (issue 10; paper V-H, VII-A).

The paper's labels are what three volunteers judged from a step's eight frames. This module reads off,
for every person the network's view shows at the step's last frame, exactly the quantities a person
watching those frames could see, and nothing of the hidden state (engagement, patience, history):

- in view: at least a quarter of the torso's width inside the network's input (the 198x198 centre crop of
  the 320x240 head camera: |tan| <= 99/297 = 1/3 on both axes) and not behind a nearer person's torso,
  0.5-`judge_range_m` metres ahead;
- distance and bearing (the depth image), facing (the torso is wider than deep; at the front a rounded chest,
  a nose, feet and the relaxed arms' forward bend, hair at the back: `scene._person_xml`);
- gait over the eight frames: speed and radial velocity (walking towards, across, away);
- arm cues as rendered: a right hand held out (shoulder flexion toward the robot), a camera held to the
  face with both hands (photo), a raised waving left arm;
- whether that right hand itself is inside the crop: an offered hand is held at half the torso's distance
  from the camera, so its bearing is about twice the torso's, and a person whose torso is in view often holds
  their hand out beside the crop (measured before this check: no pixel of the offered hand in the crop at 38 %
  of the uniform-behaviour steps then labelled "hand held out"; README "An offered hand counts only where the
  crop shows it"). Only a hand the network can see makes someone ready (`Cue.ready`).

Every field is computed from the poses that `write_people` draws (position, heading, joint angles) at the
first and last frame, so two states whose renders are identical give identical cues.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.envs.sim.people import HAND_OUT_SHOULDER, Crowd, Person, wrap

#: Torso half-width (m) at the template height (scene.py: box half size 0.19).
TORSO_HALF_WIDTH = 0.19
#: Torso centre height (m) at the template height 1.72 m.
TORSO_Z = 1.21


@dataclass(frozen=True)
class Cue:
    """One person as the eight frames show them."""

    slot: int
    #: Metres from the camera to the torso centre along the floor (last frame).
    distance: float
    #: Horizontal bearing in the camera's view, radians, > 0 left of the image centre.
    bearing: float
    #: cos of the angle between the person's heading and the direction to the robot (1 = facing it).
    facing: float
    #: Ground speed over the eight frames (m/s).
    speed: float
    #: Rate of change of distance over the eight frames (m/s; < 0 = coming closer).
    radial: float
    #: How far the right hand is held out toward the robot, 0..1, as the arm is drawn.
    hand_out: float
    #: Both hands at the face holding a camera.
    photo: bool
    #: The left arm raised, waving back.
    waving: bool
    #: The centre of the right hand projects inside the crop at the last frame (`SocialInteractionEnv` projects
    #: it through the head camera). `observe` without `hands` (geometry tests with no model) counts it in view.
    hand_in_view: bool = True

    def walking(self, cfg: SimConfig) -> bool:
        """Moving over the eight frames."""
        return self.speed >= cfg.walking_speed

    def leaving(self, cfg: SimConfig) -> bool:
        """Walking and not toward the robot: back or side turned, or the distance growing."""
        return self.walking(cfg) and (self.facing < 0.0 or self.radial > 0.3)

    def ready(self, cfg: SimConfig) -> bool:
        """Close, facing, standing, hand held out where the crop shows it: ready to shake hands (Fig. 3's
        handshake case)."""
        return (self.hand_out >= cfg.hand_out_min and self.hand_in_view and self.distance <= cfg.hs_reach_max_m
                and self.facing >= cfg.hs_facing_min and not self.walking(cfg) and not self.photo)


def arm_cues(p: Person) -> tuple[float, bool, bool]:
    """(hand_out, photo, waving) from the drawn joint angles (people.JOINTS order)."""
    j = p.joints
    photo = bool(j[0] > 0.8 and j[3] > 0.8 and j[2] > 1.0 and j[5] > 1.0)
    base, span = HAND_OUT_SHOULDER
    hand_out = 0.0 if photo else float(np.clip((j[0] - base) / span, 0.0, 1.0))
    waving = bool(j[4] > 1.5)
    return hand_out, photo, waving


def _visible_length(lo: float, hi: float, covers: list[tuple[float, float]]) -> float:
    """Length of [lo, hi] not covered by any of the intervals `covers`."""
    pieces = [(lo, hi)]
    for a, b in covers:
        nxt = []
        for x, y in pieces:
            if b <= x or a >= y:
                nxt.append((x, y))
                continue
            if a > x:
                nxt.append((x, a))
            if b < y:
                nxt.append((b, y))
        pieces = nxt
    return sum(y - x for x, y in pieces)


def observe(crowd: Crowd, yaw: float, pitch: float, cfg: SimConfig, start: dict[int, np.ndarray],
            seconds: float, pixels: dict[int, tuple[int, int]] | None = None,
            hands: dict[int, bool] | None = None) -> list[Cue]:
    """Cues of the people the network's view shows at the last frame, nearest first.

    `start` holds each present person's position at the first frame (gait); `seconds` is the time
    between the first and the last frame. A person is in view when at least `view_min_fraction` of their
    torso's width lies inside the crop and is not hidden behind the torso of someone nearer (geometry, in
    the tangent plane). With `pixels` (slot -> torso pixels inside the crop, torso pixels in the whole frame,
    from a segmentation pass) the same fraction is read off the picture instead: calibration's ceiling
    observer, who also sees occlusion by furniture and by limbs. `hands` (slot -> the right hand's centre inside
    the crop, from the env's projection of the last frame) fills `Cue.hand_in_view`; a slot it lacks counts as
    in view.
    """
    lim = cfg.crop_tan
    seen: list[tuple[float, float, Person]] = []
    for p in crowd.active():
        b = wrap(p.bearing() - yaw)
        d = p.distance()
        fwd, lat = d * math.cos(b), d * math.sin(b)
        if fwd < 0.5 or d > cfg.judge_range_m:
            continue
        z = TORSO_Z * p.height / 1.72
        elev = math.atan2(z - cfg.camera_height_m, fwd) - pitch
        if abs(math.tan(elev)) > lim:
            continue
        seen.append((fwd, lat / fwd, p))
    seen.sort(key=lambda t: t[0])
    cues: list[Cue] = []
    nearer: list[tuple[float, float]] = []
    for fwd, tan_b, p in seen:
        w = TORSO_HALF_WIDTH * p.height / 1.72 / fwd
        if pixels is not None:
            inside, whole = pixels.get(p.slot, (0, 0))
            visible = whole >= cfg.min_pixels and inside >= cfg.view_min_fraction * whole
        else:
            lo, hi = max(tan_b - w, -lim), min(tan_b + w, lim)
            visible = hi > lo and _visible_length(lo, hi, nearer) >= cfg.view_min_fraction * 2 * w
        nearer.append((tan_b - w, tan_b + w))
        if not visible:
            continue
        p0 = start.get(p.slot, p.pos)
        d0 = float(math.hypot(p0[0], p0[1]))
        speed = float(np.hypot(*(p.pos - p0))) / seconds
        hand_out, photo, waving = arm_cues(p)
        cues.append(Cue(slot=p.slot, distance=p.distance(), bearing=math.atan(tan_b), facing=p.facing(),
                        speed=speed, radial=(p.distance() - d0) / seconds, hand_out=hand_out, photo=photo,
                        waving=waving, hand_in_view=True if hands is None else bool(hands.get(p.slot, True))))
    return cues
