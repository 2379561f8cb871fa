"""The task: the volunteers' oracle, the handshake outcome and the reward (paper V-C, V-H; issue 10).

**The oracle is what a person watching the eight frames would judge** (paper V-H: three volunteers watched
each test step's frames). It reads only `cues.observe`'s record of the people the network's view shows
at the step's last frame, judged at the moment of decision, before the world moves on. The rules, in
order (the first that applies decides), follow the cases of the paper's Fig. 3 and the cues its agent
learned (section VII-A: an ongoing activity, walking trajectory, body orientation and distance):

1. **Someone holds out a hand** within reach (<= `hs_reach_max_m`), facing the robot, standing, the hand
   itself inside the crop (`Cue.hand_in_view`): shake hands. Acceptable {handshake}; anything else leaves an
   offered hand hanging. A hand held out beside the crop is not seen: that person falls to rule 3.
2. **Someone is taking a photo** (camera held to the face): do not interrupt. Acceptable {wait, look},
   best wait. A wave or a hand would spoil the picture.
3. **Someone stands or comes closer, facing the robot, within `engage_range_m`**, hand not out: greet and
   invite. Acceptable {look, wave}, best wave.
4. **Someone walks by in view, not walking away**: acknowledge them. Acceptable {look, wave}, best look.
5. **Only people in a conversation** (standing, not facing the robot): acceptable {wait, look}, best wait.
6. **Otherwise** (nobody in view, or only people walking away): acceptable {wait}.

**The outcome follows the same cues.** A handshake reaches the person holding out a hand if there is one,
else the nearest person in view within reach. It succeeds with probability `hs_p_ready` when that person
visibly is ready (rule 1's cue) and `hs_p_other` otherwise: the only hidden randomness, bounded by those
two numbers. It is drawn before the action is chosen, so every action's reward at a state is known in
advance (info["rewards"]). History that matters shows: whoever shook hands walks away and never holds out
a hand again.
"""

from __future__ import annotations

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import HANDSHAKE, LOOK, N_ACTIONS, WAIT, WAVE
from mdarqn_cli.envs.sim.cues import Cue


def handshake_target(cues: list[Cue], cfg: SimConfig) -> Cue | None:
    """Whom an offered hand reaches: someone in view holding a hand out, else the nearest person in view
    within reach, else nobody (`cues` are nearest first)."""
    ready = [c for c in cues if c.ready(cfg)]
    if ready:
        return ready[0]
    near = [c for c in cues if c.distance <= cfg.hs_reach_max_m]
    return near[0] if near else None


def success_probability(cfg: SimConfig, target: Cue | None) -> float:
    """Probability that a handshake offered to `target` is accepted (0 without a target)."""
    if target is None:
        return 0.0
    return cfg.hs_p_ready if target.ready(cfg) else cfg.hs_p_other


def rewards(p_success: float, u: float, failure_penalty: float) -> list[float]:
    """Counterfactual reward of each action (paper V-C): +1 / -penalty for a handshake, 0 otherwise."""
    r = [0.0] * N_ACTIONS
    r[HANDSHAKE] = 1.0 if u < p_success else -float(failure_penalty)
    return r


def judge(cues: list[Cue], cfg: SimConfig) -> tuple[int, Cue | None]:
    """The number (1-6) of the module docstring's rule that decides this state, and the person it is about
    (None for rule 6)."""
    tests = (
        (1, lambda c: c.ready(cfg)),
        (2, lambda c: c.photo),
        (3, lambda c: (c.facing >= cfg.engage_facing_min and c.distance <= cfg.engage_range_m
                       and not c.leaving(cfg) and (not c.walking(cfg) or c.radial < -0.2))),
        (4, lambda c: c.walking(cfg) and not c.leaving(cfg)),
        (5, lambda c: not c.walking(cfg)),
    )
    for number, test in tests:
        for c in cues:
            if test(c):
                return number, c
    return 6, None


def rule(cues: list[Cue], cfg: SimConfig) -> int:
    """The number (1-6) of the rule that decides this state."""
    return judge(cues, cfg)[0]


RULES: dict[int, dict] = {
    1: {"acceptable": [HANDSHAKE], "best": HANDSHAKE},
    2: {"acceptable": [WAIT, LOOK], "best": WAIT},
    3: {"acceptable": [LOOK, WAVE], "best": WAVE},
    4: {"acceptable": [LOOK, WAVE], "best": LOOK},
    5: {"acceptable": [WAIT, LOOK], "best": WAIT},
    6: {"acceptable": [WAIT], "best": WAIT},
}

#: A few words per rule, for contact sheets and the probe's per-rule scores.
RULE_NAMES: dict[int, str] = {1: "hand held out", 2: "photo", 3: "facing, near", 4: "walking by", 5: "not facing",
                              6: "nobody to engage"}


def oracle(cues: list[Cue], cfg: SimConfig) -> dict:
    """Socially acceptable actions and the best one (the module docstring's rules)."""
    r = RULES[rule(cues, cfg)]
    return {"acceptable": list(r["acceptable"]), "best": r["best"]}
