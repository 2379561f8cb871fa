"""The schema of the simulated public place (DESIGN.md section 5): `SimConfig`, a campaign's `env.sim`.

Every number that shapes the world lives here, with a default, so that a campaign's frozen config says
exactly which world its robot lived in. It sits with `config` at the bottom of the layering (the
simulator in `envs/sim` and the stages read it; it imports neither); `mdarqn_cli.envs.sim` re-exports it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from mdarqn_cli.constants import CROP, HEIGHT, WIDTH
from mdarqn_cli.errors import UserError

LAYOUTS: tuple[str, ...] = ("cafeteria", "common_room", "entrance", "corridor")


@dataclass(frozen=True)
class SimConfig:
    """The world's parameters; `SimConfig.from_dict` builds one from a plain dict (unknown keys rejected)."""

    # -- scenes ------------------------------------------------------------------------------------------
    layouts: tuple[str, ...] = LAYOUTS
    max_people: int = 6
    #: Decisions before the scene is redrawn; the env then returns truncated=True and expects reset().
    scene_steps: int = 60
    #: Camera frames per second; 8 frames per decision (paper IV: 8 most recent frames).
    frame_rate: float = 10.0
    #: Expected arrivals per decision while fewer than max_people are present.
    arrival_rate: float = 0.35
    #: Shares of the behaviours a new arrival starts with: passing, approaching, photo, group.
    arrival_mix: tuple[float, float, float, float] = (0.3, 0.45, 0.15, 0.1)
    #: Shares of the behaviours of the people a scene starts with: passing, approaching, engaged, photo, group.
    initial_mix: tuple[float, float, float, float, float] = (0.1, 0.25, 0.4, 0.1, 0.15)

    # -- the depth sensor (Kinect-like) and camera --------------------------------------------------------
    depth_near_mm: int = 500
    depth_far_mm: int = 4500
    camera_height_m: float = 1.2
    fovy_deg: float = 44.0
    yaw_limit_rad: float = 1.57
    pitch_min_rad: float = -0.70
    pitch_max_rad: float = 0.60
    #: Head pitch after reset: slightly up, so that the face of someone standing at arm's length shows.
    neutral_pitch_rad: float = 0.15

    # -- people --------------------------------------------------------------------------------------------
    walk_speed: tuple[float, float] = (0.8, 1.4)
    height_m: tuple[float, float] = (1.50, 1.90)
    #: Social-force model (Helbing & Molnar 1995): relaxation time, repulsion strength and range.
    sf_tau: float = 0.5
    sf_strength: float = 2.0
    sf_range: float = 0.3
    #: Distance at which an approaching person stops in front of the robot.
    stand_distance_m: tuple[float, float] = (1.0, 1.3)
    #: How far a person notices the robot, and the half-angle of their field of view.
    sight_range_m: float = 6.0
    sight_half_angle_rad: float = 1.4

    # -- engagement ---------------------------------------------------------------------------------------
    look_gain: float = 0.22
    wave_gain: float = 0.38
    engagement_decay: float = 0.93
    #: Engagement above which a passer-by or group member turns to approach the robot.
    approach_threshold: float = 0.45
    #: Engagement below which an engaged person gives up and walks away.
    leave_threshold: float = 0.12
    #: Engagement lost by a failed handshake, and by a person whose photo was interrupted.
    failure_annoyance: float = 0.25
    photo_annoyance: float = 1.0
    #: Decisions a person stands engaged before they may leave on their own.
    patience_steps: tuple[int, int] = (2, 7)

    #: Engagement at which an engaged person standing within reach holds a hand out, and the decisions they
    #: then wait with it out before giving up: 2-5 decisions (numpy's half-open range). It was 1-3 until an offered
    #: hand had to be inside the crop to count; that check alone halved the steps labelled "hand held out".
    hs_e_ready: float = 0.45
    ready_patience_steps: tuple[int, int] = (2, 6)
    #: Engagement lost by someone whose offered hand was left hanging (they lower it and may try again later).
    ignored_annoyance: float = 0.2
    #: Where a person who decided to shake hands stands to offer theirs: metres from the robot, and the bearing
    #: from the robot's gaze (radians, < 0 to its right) that puts the right hand they hold out in front of the
    #: camera (`Crowd.offer_point`; a hand beside the crop does not count as offered, `cues.Cue.hand_in_view`).
    offer_distance_m: float = 0.95
    offer_bearing_rad: float = -0.1
    #: Someone holding out a hand keeps it in front of the robot's gaze: when the robot has turned by more than
    #: `offer_follow_rad` since they chose their offer point (above), they step back in front of its gaze as the
    #: frames just played show it. Without it (0) a robot whose head turns toward movement on exploratory steps
    #: (paper V-B) leaves most offered hands beside the crop: under uniform actions with stimulus steering at every
    #: step, a hand was in view at 7.5 % of 1,600 steps, against 19.4 % with the head still (README "Offered hands
    #: follow the robot's gaze"). A robot that never turns sees the same world either way.
    offer_follow_rad: float = 0.15
    #: A photographer who was not interrupted turns to the robot afterwards with this probability.
    photo_then_engage: float = 0.6
    #: Engagement lost by everyone who sees the robot wave when nobody it faces can answer.
    misplaced_annoyance: float = 0.1
    #: Decisions for which whoever sees a look or a wave where the volunteers' label is "wait" is put off: a
    #: passer-by among them does not come over on their own (issue 10 item 3: it makes waiting pay where only
    #: waiting is right; 8 was too short to show, 20-30 gave the same gains, README). 0: no put-off.
    put_off_steps: int = 20
    #: Two reactions measured with `env reward-probe` and `env calibrate` (README "Can the rewards teach the labels
    #: at all?"). misplaced_engages: whether a misplaced look or wave (above) still raises the engagement of those it
    #: reaches and can draw them in (a wave at a conversation then draws its people over, so the rewards can prefer
    #: waving where the label says wait). Kept True: off, beside ignored_leave_p, a hand is acceptable at 14.5 % of
    #: calibration's steps, under its 15 %.
    misplaced_engages: bool = True
    #: Probability that someone engaged with the robot or coming over to it (within `engage_range_m`, facing it,
    #: no hand out yet) whom the robot faces and waits at, where the label is a greeting (no wait acceptable),
    #: gives up and walks away at that decision (visible in the next frames). It was 0 until 2026-12-22: a greeting
    #: a decision late then returned about what one now did (30-step gain of the labelled look or wave 0.071,
    #: now 0.204).
    ignored_leave_p: float = 0.3
    #: Decisions for which, after a misplaced look or wave, the robot looks odd: people keep clear of it (nobody new
    #: arrives) and no passer-by comes over on their own. The cost is hidden from the next frames; measured, not
    #: adopted (0): beside the two above it empties the world (always-wait 0.61-0.63, above calibration's 0.6).
    misplaced_deters_steps: int = 0
    #: A diagnostic variant, not the paper's world: everyone wears the same shades (`people.ALIKE_SHADES`), so an
    #: offered hand has the same grey contrast against its torso for everyone. The people are drawn as before
    #: (same behaviour, outcomes and labels); only what the grey camera shows changes (README "Why the grey
    #: stream stays blind": the grey stream's day-1 handshake AUC 0.488 with the people's own shades, 0.676 alike).
    dressed_alike: bool = False

    # -- what the volunteers judge from the frames (task.py, cues.py) ------------------------------------------
    #: People farther than this are not judged (the depth sensor's range).
    judge_range_m: float = 4.5
    #: Share of a person's torso width that must be inside the crop (and not hidden) for them to be seen.
    view_min_fraction: float = 0.25
    #: Torso pixels in the whole frame below which the ceiling observer counts a person as hidden.
    min_pixels: int = 30
    #: Ground speed (m/s over the eight frames) above which a person is walking.
    walking_speed: float = 0.3
    #: How far the right hand must be held out (0..1) to read as offered.
    hand_out_min: float = 0.6
    #: A person facing the robot (cos >= engage_facing_min) within this distance can be engaged.
    engage_range_m: float = 3.5
    engage_facing_min: float = 0.5

    # -- handshake outcome: p = hs_p_ready for a visibly ready target, hs_p_other for anyone else -------------
    hs_p_ready: float = 0.92
    hs_p_other: float = 0.04
    hs_reach_max_m: float = 1.6
    hs_facing_min: float = 0.7

    # -- stimuli ------------------------------------------------------------------------------------------
    movement_threshold: int = 24
    movement_min_pixels: int = 60
    talk_probability: float = 0.35
    greet_probability: float = 0.3

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Reject values that make no world; raise UserError naming the field."""
        for name in self.layouts:
            if name not in LAYOUTS:
                raise UserError(f"sim.layouts: unknown layout {name!r} (known: {', '.join(LAYOUTS)})")
        if not self.layouts:
            raise UserError("sim.layouts: at least one layout is needed")
        if not 0 <= self.max_people <= 6:
            raise UserError(f"sim.max_people: {self.max_people} is outside 0..6")
        if self.scene_steps < 1:
            raise UserError(f"sim.scene_steps: {self.scene_steps} must be at least 1")
        if self.frame_rate <= 0:
            raise UserError(f"sim.frame_rate: {self.frame_rate} must be positive")
        if not 0 < self.depth_near_mm < self.depth_far_mm <= 20000:
            raise UserError("sim.depth_near_mm/depth_far_mm: need 0 < near < far <= 20000")
        if len(self.arrival_mix) != 4 or min(self.arrival_mix) < 0 or sum(self.arrival_mix) <= 0:
            raise UserError("sim.arrival_mix: four non-negative shares (passing, approaching, photo, group)")
        if len(self.initial_mix) != 5 or min(self.initial_mix) < 0 or sum(self.initial_mix) <= 0:
            raise UserError("sim.initial_mix: five non-negative shares (passing, approaching, engaged, photo, group)")
        if not 0 < self.engagement_decay <= 1:
            raise UserError(f"sim.engagement_decay: {self.engagement_decay} is outside (0, 1]")
        for name in ("hs_p_ready", "hs_p_other", "photo_then_engage", "hand_out_min", "hs_e_ready"):
            if not 0 <= getattr(self, name) <= 1:
                raise UserError(f"sim.{name}: {getattr(self, name)} is outside [0, 1]")
        if self.hs_p_other > self.hs_p_ready:
            raise UserError("sim.hs_p_other must not exceed sim.hs_p_ready")
        if not 0 < self.hs_reach_max_m <= self.engage_range_m <= self.judge_range_m:
            raise UserError("sim: need 0 < hs_reach_max_m <= engage_range_m <= judge_range_m")
        if not isinstance(self.dressed_alike, bool):
            raise UserError(f"sim.dressed_alike: {self.dressed_alike!r} must be true or false")
        if not isinstance(self.misplaced_deters_steps, int) or self.misplaced_deters_steps < 0:
            raise UserError(f"sim.misplaced_deters_steps: {self.misplaced_deters_steps!r} must be a whole number >= 0")
        if not 0 <= self.ignored_leave_p <= 1:
            raise UserError(f"sim.ignored_leave_p: {self.ignored_leave_p} is outside [0, 1]")
        if not isinstance(self.put_off_steps, int) or self.put_off_steps < 0:
            raise UserError(f"sim.put_off_steps: {self.put_off_steps!r} must be a whole number >= 0")
        if not 0 <= self.offer_follow_rad <= math.pi:
            raise UserError(f"sim.offer_follow_rad: {self.offer_follow_rad} is outside [0, pi] (0: hands stay put)")
        lo, hi = self.ready_patience_steps
        if not 1 <= lo < hi:
            raise UserError("sim.ready_patience_steps: need 1 <= low < high")

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> SimConfig:
        """Build from a plain dict (YAML); unknown keys are a UserError naming the key."""
        d = dict(d or {})
        known = {f.name: f for f in dataclasses.fields(cls)}
        for key in d:
            if key not in known:
                raise UserError(f"sim: unknown key {key!r}")
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            default = known[key].default
            if isinstance(default, tuple):
                if not isinstance(value, list | tuple):
                    raise UserError(f"sim.{key}: expected a list, got {value!r}")
                value = tuple(value)
            kwargs[key] = value
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise UserError(f"sim: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """A plain dict (tuples as lists) that `from_dict` reads back."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    def deviations(self) -> dict[str, Any]:
        """The keys whose values differ from the built-in world's (as `to_dict` writes them): what a report names
        when it was measured on a world variant; empty for the built-in world."""
        default = SimConfig().to_dict()
        return {k: v for k, v in self.to_dict().items() if v != default[k]}

    @property
    def crop_tan(self) -> float:
        """tan of the half-angle that the network's 198x198 centre crop covers, the same on both axes
        (198/320 of the 4:3 frame's width, 198/240 of its height): 1/3 at the default 44 degrees."""
        return math.tan(math.radians(self.fovy_deg) / 2) * 4 / 3 * (CROP / 2) / (WIDTH / 2)

    @property
    def gesture_half_angle_rad(self) -> float:
        """Half-angle around the robot's heading within which its look or wave reaches someone: the
        network's view plus a body's half width of margin."""
        return math.atan(self.crop_tan) + 0.1

    @property
    def fov_deg(self) -> tuple[float, float]:
        """The head camera's (horizontal, vertical) field of view in degrees, as stimulus steering turns by
        it: `fovy_deg`, and the 4:3 frame's horizontal angle 2 atan(tan(fovy/2) 4/3) to a whole degree
        (57 x 44 at the default, DESIGN section 5)."""
        horizontal = 2 * math.atan(math.tan(math.radians(self.fovy_deg) / 2) * WIDTH / HEIGHT)
        return float(round(math.degrees(horizontal))), float(self.fovy_deg)

    @property
    def frame_dt(self) -> float:
        """Seconds between two camera frames."""
        return 1.0 / self.frame_rate

