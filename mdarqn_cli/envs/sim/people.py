"""People in the public place: behaviours, social-force walking, engagement and reactions.

Behaviours (DESIGN.md section 5): passing by, approaching the robot, standing engaged and facing it,
walking away, standing and taking a photo, talking in groups. Walking follows the social-force model
(Helbing & Molnar 1995): relaxation toward a desired velocity plus exponential repulsion from other
people, the robot and furniture. A person's hidden state shows in the pixels: where they stand, which
way they face (the torso is wider than deep, hair at the back of the head), and their arms (a hand held
out when ready to shake hands, arms up to the face for a photo, a wave back, gestures while talking).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, field, fields

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import HANDSHAKE, LOOK, WAIT, WAVE
from mdarqn_cli.envs.sim.scene import HIDDEN_Z, PERSON_HEIGHT, Layout

PASSING, APPROACHING, ENGAGED, LEAVING, PHOTO, GROUP = (
    "passing", "approaching", "engaged", "leaving", "photo", "group")
WALKING = (PASSING, APPROACHING, LEAVING)
#: Shoulder flexion (rad) of the right arm at readiness 0 and its increase up to readiness 1: the offered hand
#: (`_pose`), read back by `cues.arm_cues`.
HAND_OUT_SHOULDER = (0.1, 0.6)
#: Everyone's shirt, legs, skin and hair shades under `sim.dressed_alike` (a dark shirt under light skin: an offered
#: hand is lighter than its torso for everyone; README "Why the grey stream stays blind").
ALIKE_SHADES = np.array([0.25, 0.3, 0.75, 0.15])
#: Arm joints per side in the order of the MJCF: shoulder flexion, shoulder abduction, elbow flexion.
JOINTS = ("rsf", "rsa", "re", "lsf", "lsa", "le", "rhip", "lhip")


#: Arm and leg angles of someone standing still (JOINTS order); `Crowd._pose` starts from a copy. The elbows
#: are bent forward (0.55 rad), as relaxed arms hang, so that the hands show which way someone faces (scene's
#: `_person_xml`); the right shoulder stays below `HAND_OUT_SHOULDER[0]`, so at rest no hand is out.
_REST_POSE = np.array([0.08, 0.08, 0.55, 0.08, 0.08, 0.55, 0.0, 0.0])


def wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class Person:
    """The hidden state of one person slot."""

    slot: int
    active: bool = False
    pos: np.ndarray = field(default_factory=lambda: np.zeros(2))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(2))
    heading: float = 0.0
    speed: float = 1.0
    height: float = PERSON_HEIGHT
    behaviour: str = PASSING
    goal: np.ndarray = field(default_factory=lambda: np.zeros(2))
    face_point: np.ndarray = field(default_factory=lambda: np.zeros(2))
    engagement: float = 0.0
    shook: bool = False
    timer: int = 0
    age: int = 0
    phase: float = 0.0
    wave_back: int = 0
    shaking: bool = False
    joints: np.ndarray = field(default_factory=lambda: np.zeros(len(JOINTS)))
    patience: int = 8
    #: Holding a hand out for the robot (latched until they shake hands or give up waiting).
    ready: bool = False
    #: A photo was interrupted: they leave annoyed instead of turning to the robot afterwards.
    interrupted: bool = False
    #: Decisions left during which a misplaced gesture they saw keeps them from coming over on their own.
    put_off: int = 0
    #: The robot's gaze (world yaw) when they chose where to hold out their hand (`Crowd.offer_point`).
    offer_yaw: float = 0.0
    #: Shirt, trousers, skin, hair shades; `dressed` is False until the model shows this person's looks.
    shades: np.ndarray = field(default_factory=lambda: np.full(4, 0.5))
    dressed: bool = False

    def distance(self) -> float:
        """Distance to the robot (at the origin)."""
        return float(math.hypot(self.pos[0], self.pos[1]))

    def bearing(self) -> float:
        """Direction of this person seen from the robot (world yaw)."""
        return math.atan2(self.pos[1], self.pos[0])

    def facing(self) -> float:
        """cos of the angle between this person's heading and the direction to the robot (1 = facing)."""
        return math.cos(wrap(self.heading - math.atan2(-self.pos[1], -self.pos[0])))

    def readiness(self) -> float:
        """How far the right hand is to be held out, 0 or 1: an engaged person who decided to offer it."""
        return 1.0 if self.behaviour == ENGAGED and self.ready and not self.shook else 0.0


class Crowd:
    """Up to six people, their behaviours and their reactions to the robot's actions."""

    def __init__(self, cfg: SimConfig) -> None:
        self.cfg = cfg
        self.people = [Person(slot=i) for i in range(6)]
        self.layout: Layout | None = None
        self._boxes = np.zeros((0, 4))
        self.sound: dict | None = None
        self.time = 0.0
        #: The robot's gaze (world yaw) as people last saw it (`react`); where a ready person steps (`offer_point`).
        self.robot_yaw = 0.0
        #: Decisions left during which newcomers keep their distance after a misplaced look or wave
        #: (`SimConfig.misplaced_deters_steps`).
        self.deterred = 0

    # -- scene set-up -------------------------------------------------------------------------------------
    def reset(self, layout: Layout, rng: np.random.Generator) -> None:
        """Empty the place and draw its first 0..max_people people."""
        self.layout = layout
        self._boxes = np.array([(b.x - b.hx, b.x + b.hx, b.y - b.hy, b.y + b.hy) for b in layout.furniture]
                               or np.zeros((0, 4)))
        for p in self.people:  # every slot back to its defaults: a scene depends only on its own seed
            fresh = Person(slot=p.slot)
            for f in fields(Person):
                setattr(p, f.name, getattr(fresh, f.name))
        self.time, self.robot_yaw, self.deterred = 0.0, 0.0, 0
        n = int(rng.integers(min(1, self.cfg.max_people), self.cfg.max_people + 1))
        mix = np.array(self.cfg.initial_mix, dtype=float)
        while self.count() < n:
            kind = (PASSING, APPROACHING, ENGAGED, PHOTO, GROUP)[int(rng.choice(5, p=mix / mix.sum()))]
            self._spawn(kind, rng, initial=True, room=n - self.count())

    def count(self) -> int:
        """People present."""
        return sum(p.active for p in self.people)

    def active(self) -> list[Person]:
        """The people present, in slot order."""
        return [p for p in self.people if p.active]

    def _free_slot(self) -> Person | None:
        for p in self.people[: self.cfg.max_people]:
            if not p.active:
                return p
        return None

    def _free_point(self, rng: np.random.Generator, r_min: float, r_max: float, half_angle: float,
                    yaw: float = 0.0) -> np.ndarray:
        """A point r_min..r_max from the robot within half_angle of yaw, clear of furniture and people."""
        x0, x1, y0, y1 = self.layout.bounds
        pt = np.array([r_min, 0.0])
        best, best_room = pt, -1.0
        for _ in range(30):
            r, a = rng.uniform(r_min, r_max), yaw + rng.uniform(-half_angle, half_angle)
            pt = np.array([r * math.cos(a), r * math.sin(a)])
            inside = x0 + 0.4 < pt[0] < x1 - 0.4 and y0 + 0.4 < pt[1] < y1 - 0.4
            taken = [q.pos for q in self.active()] + [q.goal for q in self.active() if q.behaviour == APPROACHING]
            room = min([self._clearance(pt) + 0.25] + [float(np.hypot(*(pt - q))) for q in taken])
            if inside and room > 0.7:
                return pt
            if inside and room > best_room:
                best, best_room = pt, room
        # A crowded or narrow place: the roomiest point tried, kept inside the walls.
        return np.array([min(max(best[0], x0 + 0.4), x1 - 0.4), min(max(best[1], y0 + 0.4), y1 - 0.4)])

    def _clearance(self, pt: np.ndarray) -> float:
        if not len(self._boxes):
            return 10.0
        b = self._boxes
        dx = np.maximum(np.maximum(b[:, 0] - pt[0], pt[0] - b[:, 1]), 0.0)
        dy = np.maximum(np.maximum(b[:, 2] - pt[1], pt[1] - b[:, 3]), 0.0)
        return float(np.min(np.hypot(dx, dy)))

    def _entry(self, rng: np.random.Generator, away_from: np.ndarray | None = None) -> np.ndarray:
        pts = np.array(self.layout.entry_points())
        if away_from is not None:
            far = np.hypot(*(pts - away_from).T) > 3.0
            pts = pts[far] if far.any() else pts
        return pts[int(rng.integers(len(pts)))].copy()

    def _new_person(self, p: Person, rng: np.random.Generator) -> None:
        cfg = self.cfg
        p.active, p.shook, p.wave_back, p.shaking, p.age, p.timer = True, False, 0, False, 0, 0
        p.ready, p.interrupted, p.put_off = False, False, 0
        p.dressed = False
        p.joints = np.zeros(len(JOINTS))
        p.speed = float(rng.uniform(*cfg.walk_speed))
        p.height = float(rng.uniform(*cfg.height_m))
        p.phase = float(rng.uniform(0, 2 * math.pi))
        p.vel = np.zeros(2)
        p.engagement = float(rng.uniform(0.0, 0.2))
        p.shades = rng.uniform([0.1, 0.1, 0.55, 0.05], [0.95, 0.7, 0.85, 0.45])  # shirt, legs, skin, hair
        if cfg.dressed_alike:  # drawn above all the same, so that the world's random stream is unchanged
            p.shades = ALIKE_SHADES.copy()

    def _spawn(self, kind: str, rng: np.random.Generator, initial: bool, room: int = 6) -> None:
        """One arrival (or, for a group, two or three)."""
        cfg = self.cfg
        if kind == GROUP:
            size = int(min(rng.integers(2, 4), room))
            if size < 2:
                kind = PASSING
            else:
                centre = self._free_point(rng, 2.5, 4.5, 0.9)
                members = []
                for k in range(size):
                    p = self._free_slot()
                    if p is None:
                        break
                    self._new_person(p, rng)
                    a = 2 * math.pi * k / size + rng.uniform(-0.3, 0.3)
                    p.pos = centre + 0.55 * np.array([math.cos(a), math.sin(a)])
                    p.behaviour, p.face_point = GROUP, centre.copy()
                    p.heading = math.atan2(*(centre - p.pos)[::-1])
                    p.timer = int(rng.integers(8, 25))
                    members.append(p)
                return
        p = self._free_slot()
        if p is None:
            return
        self._new_person(p, rng)
        if kind == PASSING:
            p.pos = self._entry(rng) if not initial else self._free_point(rng, 1.8, 6.0, 1.2)
            p.goal = self._entry(rng, away_from=p.pos)
            p.behaviour = PASSING
        elif kind == APPROACHING:
            p.pos = self._entry(rng) if not initial else self._free_point(rng, 2.5, 5.5, 1.0)
            p.engagement = float(rng.uniform(0.35, 0.6))
            self._approach(p, rng)
        elif kind == ENGAGED:
            p.pos = self._free_point(rng, 1.0, 1.7, 0.28)
            p.behaviour, p.face_point = ENGAGED, np.zeros(2)
            p.engagement = float(rng.uniform(0.2, 0.75))
            p.timer = int(rng.integers(*cfg.patience_steps))
        elif kind == PHOTO:
            p.pos = self._free_point(rng, 1.8, 3.5, 0.35)
            p.behaviour, p.face_point = PHOTO, np.zeros(2)
            p.timer = int(rng.integers(3, 9))
        p.heading = (math.atan2(*(p.goal - p.pos)[::-1]) if p.behaviour in WALKING
                     else math.atan2(-p.pos[1], -p.pos[0]))

    def _approach(self, p: Person, rng: np.random.Generator, yaw: float = 0.0) -> None:
        p.behaviour = APPROACHING
        p.goal = self._free_point(rng, *self.cfg.stand_distance_m, 0.25, yaw)
        p.patience = int(rng.integers(*self.cfg.patience_steps))
        p.age = 0

    def offer_point(self) -> np.ndarray:
        """Where someone who decided to shake hands stands: `offer_distance_m` in front of the robot's gaze as
        they last saw it (`react`'s yaw, or with `offer_follow_rad` the gaze of the frames just played,
        `see_gaze`), `offer_bearing_rad` to its side, so that the right hand they hold out is in front of the
        camera (`cues.Cue.hand_in_view`)."""
        a = self.robot_yaw + self.cfg.offer_bearing_rad
        return np.array([math.cos(a), math.sin(a)]) * self.cfg.offer_distance_m

    def see_gaze(self, yaw: float) -> None:
        """The robot's gaze (world yaw) over the frames just played, after any steering: with `offer_follow_rad`
        it is where a ready person steps to (`offer_point`); without it people keep the gaze of the decision."""
        if self.cfg.offer_follow_rad > 0:
            self.robot_yaw = float(yaw)

    def _step_in(self, p: Person, rng: np.random.Generator) -> None:
        """An engaged person who stands too far for a handshake steps up to arm's length."""
        p.behaviour = APPROACHING
        p.goal = p.pos / p.distance() * float(rng.uniform(*self.cfg.stand_distance_m))
        p.patience, p.age = max(p.timer, 2), 0

    def _leave(self, p: Person, rng: np.random.Generator) -> None:
        p.behaviour, p.ready = LEAVING, False
        p.goal = self._entry(rng, away_from=np.zeros(2))
        p.age = 0

    # -- perception by people --------------------------------------------------------------------------------
    def sees_robot(self, p: Person) -> bool:
        """The robot is within this person's sight range and field of view."""
        away = math.acos(max(-1.0, min(1.0, p.facing())))
        return p.distance() < self.cfg.sight_range_m and away < self.cfg.sight_half_angle_rad

    def faced_by_robot(self, p: Person, yaw: float) -> bool:
        """The robot's head faces this person: within the network's view (the centre crop) plus a margin.
        Gestures reach the people the robot faces (paper VII-B: attention steering makes it perceivable)."""
        return abs(wrap(p.bearing() - yaw)) <= self.cfg.gesture_half_angle_rad

    def proximity(self, p: Person) -> float:
        """How strongly a gesture reaches someone: 1 at 1 m, fading to 0.2 at 5 m."""
        return float(np.clip(1.2 - p.distance() / 5.0, 0.2, 1.0))

    # -- the robot's actions ------------------------------------------------------------------------------
    def react(self, action: int, yaw: float, target: Person | None, success: bool,
              rng: np.random.Generator, acceptable: Collection[int]) -> None:
        """People react at the start of a step to the action the robot now plays (issue 10):

        - a look or a wave reaches those who see the robot and whom it faces; their engagement rises, a
          passer-by may turn to approach, an engaged person standing too far steps in;
        - a wave or an offered hand spoils the picture of a photographer it faces: they leave annoyed;
        - a wave that nobody it faces can answer (no one receptive in view) puts off everyone who sees it;
        - a look or a wave where the volunteers' label is "wait" (a photo, a conversation, nobody to engage: the
          decision's `acceptable` set holds neither it nor a handshake) puts off everyone who sees it: for
          `put_off_steps` decisions a passer-by among them does not come over on their own (a look or a wave
          aimed at them still can draw them in). This is what makes waiting pay where the label is wait
          (issue 10 item 3; `env calibrate`'s wait-only gains);
        - with `misplaced_engages` off, such a misplaced look or wave also engages nobody and draws nobody in;
        - with `ignored_leave_p` > 0, where the label is a greeting (the acceptable set holds no wait: rules 1, 3,
          4), someone engaged or coming over (within `engage_range_m`, facing the robot, no hand out) whom the
          robot faces and waits at gives up and walks away with that probability: a greeting put off costs what
          it would have won (rule 3's label pays now, not only a decision later). Keyed to the label, so that
          someone at the edge of the gaze, outside the crop, does not make waiting wrong where the frames show
          nobody to greet;
        - with `misplaced_deters_steps` N > 0, after such a misplaced look or wave the robot looks odd for N
          decisions: people keep clear of it (nobody new arrives), and no passer-by comes over on their own;
        - a handshake: the target who accepts it shakes, then walks away; one who refuses is put off.
        """
        cfg = self.cfg
        self.robot_yaw = float(yaw)
        faced = [p for p in self.active() if self.faced_by_robot(p, yaw)]
        receptive = [p for p in faced if self.sees_robot(p) and p.behaviour not in (LEAVING, PHOTO) and not p.shook]
        misplaced = action in (LOOK, WAVE) and action not in acceptable and HANDSHAKE not in acceptable
        if misplaced and cfg.misplaced_deters_steps:
            self.deterred = cfg.misplaced_deters_steps
        for p in self.active():
            seen, facing_it = self.sees_robot(p), p in faced
            if p.behaviour == PHOTO and seen and facing_it and action in (WAVE, HANDSHAKE):
                p.engagement, p.interrupted = 0.0, True
                self._leave(p, rng)
                continue
            if misplaced and seen:
                p.put_off = cfg.put_off_steps
            if action == WAVE and seen and not receptive:
                p.engagement = max(0.0, p.engagement - cfg.misplaced_annoyance)
                continue
            if misplaced and not cfg.misplaced_engages:
                continue
            if not (seen and facing_it) or p.behaviour in (LEAVING, PHOTO) or p.shook:
                continue
            if (action == WAIT and WAIT not in acceptable and cfg.ignored_leave_p > 0
                    and p.behaviour in (ENGAGED, APPROACHING) and not p.ready
                    and p.distance() <= cfg.engage_range_m and p.facing() >= cfg.engage_facing_min
                    and rng.random() < cfg.ignored_leave_p):
                self._leave(p, rng)
                continue
            if action == LOOK:
                p.engagement = min(1.0, p.engagement + cfg.look_gain * self.proximity(p))
            elif action == WAVE:
                p.engagement = min(1.0, p.engagement + cfg.wave_gain * self.proximity(p))
                p.wave_back = 6
            if action in (LOOK, WAVE) and p.behaviour in (PASSING, GROUP) and p.engagement > cfg.approach_threshold \
                    and rng.random() < 0.8:
                self._approach(p, rng, yaw)
            elif (action in (LOOK, WAVE) and p.behaviour == ENGAGED and p.engagement > cfg.approach_threshold
                  and p.distance() > cfg.stand_distance_m[1] + 0.1):
                self._step_in(p, rng)
        if action == HANDSHAKE and target is not None:
            if success:
                target.shook, target.shaking, target.ready, target.timer = True, True, False, 0
            else:
                target.engagement = max(0.0, target.engagement - cfg.failure_annoyance)

    def end_step(self, rng: np.random.Generator) -> None:
        """Engagement decays, behaviours change, people leave and arrive (once per decision)."""
        cfg = self.cfg
        self.sound = None
        loudest = 0.0
        for p in self.active():
            p.engagement *= cfg.engagement_decay
            p.shaking = False
            p.put_off = max(0, p.put_off - 1)
            p.age += 1
            p.timer -= 1
            b = p.behaviour
            if (b == PASSING and self.sees_robot(p) and not p.shook and not p.put_off and not self.deterred
                    and rng.random() < 0.04):
                p.engagement = max(p.engagement, float(rng.uniform(0.4, 0.6)))
                self._approach(p, rng)
            elif b == ENGAGED:
                if p.shook:
                    self._leave(p, rng)
                elif p.ready and p.timer <= 0:  # an offered hand left hanging: lowered, and they are put off
                    p.ready = False
                    p.engagement = max(0.0, p.engagement - cfg.ignored_annoyance)
                    p.timer = int(rng.integers(*cfg.patience_steps))
                elif (p.ready and cfg.offer_follow_rad > 0
                      and abs(wrap(self.robot_yaw - p.offer_yaw)) > cfg.offer_follow_rad):
                    # The robot turned away from an offered hand: step back in front of its gaze, hand lowered
                    # on the way, and hold it out again on arrival (the arrival restarts their patience).
                    p.offer_yaw = self.robot_yaw
                    p.behaviour, p.age, p.goal = APPROACHING, 0, self.offer_point()
                elif not p.ready and (p.engagement < cfg.leave_threshold or (p.timer <= 0 and rng.random() < 0.4)):
                    self._leave(p, rng)
                elif (not p.ready and p.engagement >= cfg.hs_e_ready
                      and p.distance() <= cfg.stand_distance_m[1] + 0.3):
                    # Ready: they step up to arm's length in front of the robot's gaze (`offer_point`) and, once
                    # there, hold a hand out.
                    p.ready, p.offer_yaw = True, self.robot_yaw
                    p.patience = p.timer = int(rng.integers(*cfg.ready_patience_steps))
                    goal = self.offer_point()
                    if np.hypot(*(goal - p.pos)) > 0.1:
                        p.behaviour, p.age, p.goal = APPROACHING, 0, goal
            elif b == PHOTO and p.timer <= 0:
                if not p.interrupted and rng.random() < cfg.photo_then_engage:
                    p.engagement = max(p.engagement, float(rng.uniform(0.45, 0.6)))
                    self._approach(p, rng)
                else:
                    self._leave(p, rng)
            elif b == GROUP and p.timer <= 0:
                self._leave(p, rng)
            elif b == APPROACHING and p.age > 12:
                if p.distance() < 2.0:
                    p.behaviour, p.face_point, p.vel, p.timer = ENGAGED, np.zeros(2), np.zeros(2), p.patience
                else:
                    self._leave(p, rng)
            elif b in (PASSING, LEAVING) and (p.age > (40 if b == PASSING else 15)
                                              or np.hypot(*(p.goal - p.pos)) < 0.4):
                p.active = False
            loud = 0.0
            if b == GROUP and rng.random() < cfg.talk_probability:
                loud = 1.0 / max(p.distance(), 0.5)
            elif b == APPROACHING and rng.random() < cfg.greet_probability:
                loud = 1.5 / max(p.distance(), 0.5)
            if loud > loudest:
                loudest, self.sound = loud, {"direction": p.bearing()}
        if self.count() < cfg.max_people and rng.random() < cfg.arrival_rate and not self.deterred:
            mix = np.array(cfg.arrival_mix, dtype=float)
            kind = (PASSING, APPROACHING, PHOTO, GROUP)[int(rng.choice(4, p=mix / mix.sum()))]
            self._spawn(kind, rng, initial=False, room=cfg.max_people - self.count())
        self.deterred = max(0, self.deterred - 1)

    # -- motion, one camera frame ---------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Move everyone by one frame: social force for walkers, turning for those who stand."""
        cfg = self.cfg
        self.time += dt
        present = self.active()
        x0, x1, y0, y1 = self.layout.bounds
        pushes = self._pushes(present)
        for k, p in enumerate(present):
            if p.behaviour in WALKING:
                # Component by component in Python floats: the same IEEE operations, in the same order, as
                # the 2-vector numpy expressions they replace, without numpy's overhead on tiny arrays.
                (px, py), (vx, vy), (fx, fy) = p.pos.tolist(), p.vel.tolist(), pushes[k].tolist()
                tx, ty = float(p.goal[0]) - px, float(p.goal[1]) - py
                dist = float(np.hypot(tx, ty))
                want = p.speed * (min(1.0, dist / 0.6) if p.behaviour == APPROACHING else 1.0)
                norm = max(dist, 1e-6)
                # desired velocity toward the goal; social force = (desired - v) / tau + pushes
                fx = (tx / norm * want - vx) / cfg.sf_tau + fx
                fy = (ty / norm * want - vy) / cfg.sf_tau + fy
                vx, vy = vx + fx * dt, vy + fy * dt
                sp = float(np.hypot(vx, vy))
                if sp > 1.3 * p.speed:
                    cap = 1.3 * p.speed / sp
                    vx, vy = vx * cap, vy * cap
                p.vel = np.array([vx, vy])
                p.pos = np.array([min(max(px + vx * dt, x0 + 0.25), x1 - 0.25),
                                  min(max(py + vy * dt, y0 - 0.5), y1 + 0.5)])
                # Arrived, or held off the spot by someone standing there: stand where they are. Only after a
                # decision under way: at the first frames of a short step everyone is still slow.
                if p.behaviour == APPROACHING and (dist < 0.12 or (dist < 0.7 and sp < 0.15 and p.age >= 1)) \
                        and sp < 0.3:
                    p.behaviour, p.face_point, p.vel = ENGAGED, np.zeros(2), np.zeros(2)
                    p.timer = p.patience
                if sp > 0.15:
                    self._turn(p, math.atan2(p.vel[1], p.vel[0]), 6.0 * dt)
                p.phase += dt * 2 * math.pi * sp / 1.3
            else:
                p.vel = np.zeros(2)
                self._turn(p, math.atan2(*(p.face_point - p.pos)[::-1]), 3.0 * dt)
            self._pose(p, dt)

    def _pushes(self, present: list[Person]) -> np.ndarray:
        """Social-force repulsion on each person (n x 2), from positions at the start of the frame:
        A exp((r - d) / B) along the away direction, from other people (r = 0.55 m), the robot at the
        origin (r = 0.6 m) and the nearest point of each piece of furniture (r = 0.3 m)."""
        a, b_range = self.cfg.sf_strength, self.cfg.sf_range
        pos = np.array([p.pos for p in present]).reshape(-1, 2)

        def push(d: np.ndarray, radius: float, cutoff: float) -> np.ndarray:
            dist = np.hypot(d[..., 0], d[..., 1])
            mag = np.where((dist > 1e-6) & (dist < cutoff), a * np.exp((radius - dist) / b_range), 0.0)
            return d / np.maximum(dist, 1e-6)[..., None] * mag[..., None]

        total = push(pos[:, None, :] - pos[None, :, :], 0.55, 2.5).sum(axis=1) + push(pos, 0.6, 2.5)
        if len(self._boxes):
            bx = self._boxes
            near = np.stack([np.clip(pos[:, :1], bx[None, :, 0], bx[None, :, 1]),
                             np.clip(pos[:, 1:], bx[None, :, 2], bx[None, :, 3])], axis=-1)
            total += push(pos[:, None, :] - near, 0.3, 2.0).sum(axis=1)
        return total

    @staticmethod
    def _turn(p: Person, target: float, max_step: float) -> None:
        # min/max, not np.clip: the same value, without numpy's per-call overhead on a Python float (the
        # crowd's motion is the sim's hot loop; README "Speed" has the profile)
        p.heading = wrap(p.heading + min(max(wrap(target - p.heading), -max_step), max_step))

    def _pose(self, p: Person, dt: float) -> None:
        """Arm and leg angles that show the person's state; eased toward their target each frame."""
        t = self.time
        target = _REST_POSE.copy()
        if p.behaviour in WALKING:
            s = math.sin(p.phase)
            target[0], target[3] = 0.35 * s, -0.35 * s
            target[6], target[7] = -0.45 * s, 0.45 * s
            target[2] = target[5] = 0.3
        elif p.behaviour == PHOTO:
            target[:6] = (1.1, -0.6, 1.6, 1.1, -0.6, 1.6)
        elif p.behaviour == GROUP:
            target[0], target[2] = 0.35, 0.8 + 0.4 * math.sin(2.5 * t + p.slot)
        if p.behaviour == ENGAGED:
            x = 1.0 if p.shaking else p.readiness()
            # The right hand is offered as in a handshake: the upper arm forward and in toward the robot's right
            # hand (adduction), the elbow bent so that the forearm points at the robot at about the camera's
            # height, in the middle of the network's crop and nearer than the torso in depth.
            target[0] = HAND_OUT_SHOULDER[0] + HAND_OUT_SHOULDER[1] * x
            target[1], target[2] = 0.08 - 0.35 * x, 0.25 + 0.9 * x
            if p.shaking:
                target[2] += 0.15 * math.sin(12.0 * t)
        if p.wave_back > 0:
            p.wave_back -= 1
            target[3:6] = (0.2, 2.6, 0.4 + 0.5 * math.sin(10.0 * t))
        step = 4.0 * dt * 2.5
        move = target - p.joints
        p.joints += np.minimum(np.maximum(move, -step, out=move), step, out=move)  # np.clip, minus its overhead


class PeopleIndex:
    """Where each person slot lives in the model: limb qpos addresses, its bodies and geoms (with their
    nominal, height-1.72 placement, scaled per person) and its four materials."""

    def __init__(self, model) -> None:  # noqa: ANN001 (mujoco.MjModel)
        import mujoco

        self.qpos, self.bodies, self.geoms, self.mats = [], [], [], []
        self.body_pos, self.geom_pos, self.geom_size = [], [], []
        for i in range(6):
            root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"p{i}")
            jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"p{i}_{j}") for j in JOINTS]
            self.qpos.append(np.array([model.jnt_qposadr[j] for j in jid]))
            rootid = model.body_rootid
            bodies = np.array([b for b in range(model.nbody) if rootid[b] == root and b != root])
            geoms = np.array([g for g in range(model.ngeom) if rootid[model.geom_bodyid[g]] == root])
            self.bodies.append(bodies)
            self.geoms.append(geoms)
            self.body_pos.append(model.body_pos[bodies].copy())
            self.geom_pos.append(model.geom_pos[geoms].copy())
            self.geom_size.append(model.geom_size[geoms].copy())
            self.mats.append(np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, f"p{i}_{part}")
                                       for part in ("shirt", "legs", "skin", "hair")]))


def write_people(crowd: Crowd, model, data, index: PeopleIndex) -> None:  # noqa: ANN001 (mujoco types)
    """Put every slot's pose into the model: mocap position/heading and limb qpos; absent ones hidden.
    A newly arrived person is first dressed: the template scaled to their height, their shades."""
    for p in crowd.people:
        i = p.slot
        if p.active and not p.dressed:
            k = p.height / PERSON_HEIGHT
            model.body_pos[index.bodies[i]] = index.body_pos[i] * k
            model.geom_pos[index.geoms[i]] = index.geom_pos[i] * k
            model.geom_size[index.geoms[i]] = index.geom_size[i] * k
            for m, shade in zip(index.mats[i], p.shades, strict=True):
                model.mat_rgba[m] = (shade, shade * 0.97, shade * 0.94, 1.0)
            p.dressed = True
        if p.active:
            data.mocap_pos[i] = (p.pos[0], p.pos[1], 0.0)
            h = p.heading / 2
            data.mocap_quat[i] = (math.cos(h), 0.0, 0.0, math.sin(h))
            data.qpos[index.qpos[i]] = p.joints
        else:
            data.mocap_pos[i] = (0.0, 0.0, HIDDEN_Z)
