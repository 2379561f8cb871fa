"""Calibration: is the simulated world fair and learnable? (issue 3, issue 10; FACTS.md, released histories)

Everything runs on held-out world seeds (`held_out_seeds`), never the seeds campaigns collect or test on.

- **Fixed policies** and their handshake ratio (successes / attempts): `cyclic` (wait, look, wave, handshake
  in turn, as the real robot did on days 1-3, which measured 0.17 and 0.24: the world should give it
  0.15-0.30), `oracle` (the volunteers' best action: 0.8 or more), `always_handshake` (far below: timing
  matters).
- **Labels** under the test set's uniform behaviour policy: the share of steps where a handshake is
  acceptable, the share where only waiting is, and the accuracy of each constant action.
- **Ceiling**: an observer with perfect perception of the rendered picture (who is in the crop is read
  from a segmentation pass, so occlusion by furniture and limbs counts; the cues of those seen are exact)
  applying the volunteers' rules, scored against the oracle, whose notion of "in view" is geometric.
  On the same walk, **what the reward leaves to chance** (`NextFrames`, `reward_ties`): where only waiting
  is right, how often a wave or a look leaves the next decision's frames exactly as waiting does (same
  reward 0, same next state: a learner that bootstraps from the frames gets the same target for both), and
  the ceiling observer's accuracy if it chose at random among those tied actions.
- **Consistency** of reward and labels: the mean handshake reward where the label is handshake and where it
  is not, the mean 30-step return gain of the labelled action over waiting in look/wave states, and, in
  states whose best action is waiting (a photo, a conversation, nobody to engage), the gain of waiting over
  waving and over looking. Each continuation is played by the oracle policy from the same snapshot of the
  world. A return-maximising learner can only learn to wait where waiting pays: where that gain is about 0,
  a gesture is free and "always wave" is as good in return as the labels. The same gains again with the
  robot's later actions drawn at random (the test set's and day 1's uniform behaviour, common random numbers
  for both branches; `uniform_behaviour`): what a learner can see in returns before its own policy is good.
  Where the oracle's gain is large and this one about 0, the label pays only to a robot that already
  behaves well later (README "Where the accuracy is lost").
- **A blind stream's handshake** (`blind_handshake`, in `consistency`): how often a hand offered at a random
  state of the walk succeeds, and the failure penalty at which a stream that does not yet tell states apart
  values a handshake as much as waiting: the penalty above which such a stream votes against every hand.
- **Margin**: how many labels sit on a rule's threshold? The same observer as the ceiling's, but reading each
  continuous cue with a random error (`PERCEPTION_NOISE`: distance and gait speed relative, facing, radial
  velocity and how far the hand is out absolute), applies the rules; its accuracy against the exact labels.
  Near 1 at a small error, the labels are what a person sees at a glance, not knife-edge geometry: a
  learner that stays far below the ceiling is held back by what it has learnt to see, not by the labels.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from dataclasses import fields as dataclass_fields

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import HANDSHAKE, LOOK, N_ACTIONS, WAIT, WAVE
from mdarqn_cli.envs.sim.cues import Cue

POLICIES: tuple[str, ...] = ("cyclic", "oracle", "always_handshake")
#: Standard deviations of the margin observer's reading errors (module docstring): distance and speed as a
#: fraction of the value, facing (a cosine), radial velocity (m/s) and hand out (0..1) absolute.
PERCEPTION_NOISE: dict[str, dict[str, float]] = {
    "small": {"distance": 0.05, "facing": 0.1, "speed": 0.2, "radial": 0.1, "hand_out": 0.1},
    "medium": {"distance": 0.10, "facing": 0.2, "speed": 0.35, "radial": 0.2, "hand_out": 0.2},
}
#: The random continuations of `ReturnGains(uniform=True)` draw from this seed and the state's count.
UNIFORM_CONTINUATION_SEED = 77_001
#: Held-out world seeds start here, far from the small seeds that tests and campaigns use.
HELD_OUT_BASE = 900_000


@dataclass(frozen=True)
class PolicyResult:
    """How one fixed policy fared."""

    policy: str
    steps: int
    attempts: int
    successes: int

    @property
    def ratio(self) -> float:
        """Handshake ratio: successful handshakes / handshake attempts (0 without attempts)."""
        return self.successes / self.attempts if self.attempts else 0.0

    def to_dict(self) -> dict:
        """Plain dict for --json output."""
        return {**asdict(self), "ratio": self.ratio}


def _chooser(policy: str) -> Callable[[int, dict], int]:
    if policy == "cyclic":
        return lambda t, info: t % N_ACTIONS
    if policy == "oracle":
        return lambda t, info: int(info["oracle"]["best"])
    if policy == "always_handshake":
        return lambda t, info: HANDSHAKE
    raise ValueError(f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")


def held_out_seeds(n: int, seed: int = 0) -> list[int]:
    """The n held-out world seeds of calibration run `seed`."""
    return [HELD_OUT_BASE + 1000 * int(seed) + k for k in range(n)]


def _quotas(steps: int, seeds: Sequence[int]) -> list[int]:
    return [steps // len(seeds) + (1 if k < steps % len(seeds) else 0) for k in range(len(seeds))]


def handshake_ratio(policy: str, steps: int, seeds: Sequence[int], config: SimConfig | None = None,
                    failure_penalty: float = 0.1, render: bool = False) -> PolicyResult:
    """Run `policy` for `steps` decisions in all, split evenly over `seeds` (each world reset with its
    seed, then redrawn whenever a scene ends). Rendering is off by default: outcomes do not depend on it."""
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    if steps < 1 or not seeds:
        raise ValueError("handshake_ratio needs at least one step and one seed")
    choose = _chooser(policy)
    env = SocialInteractionEnv(config, failure_penalty, render=render)
    attempts = successes = done = 0
    try:
        for seed, quota in zip(seeds, _quotas(steps, seeds), strict=True):
            _, info = env.reset(seed=int(seed))
            for t in range(quota):
                _, _, _, truncated, info = env.step(choose(t, info))
                outcome = info["outcome"]["handshake"]
                attempts += outcome is not None
                successes += outcome == "success"
                done += 1
                if truncated:
                    _, info = env.reset()
    finally:
        env.close()
    return PolicyResult(policy=policy, steps=done, attempts=attempts, successes=successes)


def calibrate(steps: int, seed: int = 0, n_seeds: int = 8, config: SimConfig | None = None,
              policies: Sequence[str] = POLICIES) -> list[PolicyResult]:
    """Each policy on the same held-out seeds."""
    seeds = held_out_seeds(n_seeds, seed)
    return [handshake_ratio(p, steps, seeds, config) for p in policies]


def uniform_states(steps: int, seeds: Sequence[int], config: SimConfig | None = None, *, render: bool = False,
                   failure_penalty: float = 0.1, visit: Callable | None = None) -> list[dict]:
    """Walk the held-out worlds under the test set's uniform behaviour policy; return each decision's info
    (oracle, rewards, rule, and with `render` the ceiling observer's judgement). `visit(env, info)` is
    called at every state before acting (the return-gain branches use it)."""
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    env = SocialInteractionEnv(config, failure_penalty, render=render)
    env.ceiling_observer = render
    out: list[dict] = []
    try:
        for seed, quota in zip(seeds, _quotas(steps, seeds), strict=True):
            rng = np.random.default_rng(int(seed))
            _, info = env.reset(seed=int(seed))
            for _ in range(quota):
                out.append(info)
                if visit is not None:
                    visit(env, info)
                _, _, _, truncated, info = env.step(int(rng.integers(N_ACTIONS)))
                if truncated:
                    _, info = env.reset()
    finally:
        env.close()
    return out


def label_stats(infos: Sequence[dict]) -> dict:
    """Label shares and constant-action accuracies of a list of decision infos."""
    acc = [set(i["oracle"]["acceptable"]) for i in infos]
    n = max(len(acc), 1)
    names = ("wait", "look", "wave", "handshake")
    return {"steps": len(acc),
            "handshake_acceptable": sum(HANDSHAKE in a for a in acc) / n,
            "wait_only": sum(a == {WAIT} for a in acc) / n,
            "constant": {names[k]: sum(k in a for a in acc) / n for k in range(N_ACTIONS)}}


def ceiling(infos: Sequence[dict]) -> dict:
    """Table I metrics of the ceiling observer's best action against the oracle's acceptable sets."""
    from mdarqn_cli.evaluation.metrics import table1_metrics

    m = table1_metrics([int(i["ceiling"]["best"]) for i in infos], [list(i["oracle"]["acceptable"]) for i in infos])
    return {"accuracy": m["accuracy"], "tpr": m["tpr"], "fpr": m["fpr"], "steps": m["steps"]}


def misread(cue: Cue, noise: dict[str, float], rng: np.random.Generator) -> Cue:
    """`cue` as read by an observer with the reading errors `noise` (standard deviations; see
    `PERCEPTION_NOISE`): distance and speed off by a relative error, facing, radial velocity and hand out by
    an absolute one, each clipped to its range. Which cue is the photo, and who is in view, are read exactly."""
    e = {k: float(rng.normal(0.0, noise.get(k, 0.0))) for k in ("distance", "facing", "speed", "radial", "hand_out")}
    return replace(cue, distance=cue.distance * (1.0 + e["distance"]),
                   facing=float(np.clip(cue.facing + e["facing"], -1.0, 1.0)),
                   speed=max(0.0, cue.speed * (1.0 + e["speed"])), radial=cue.radial + e["radial"],
                   hand_out=float(np.clip(cue.hand_out + e["hand_out"], 0.0, 1.0)))


def margin(infos: Sequence[dict], config: SimConfig | None = None, seed: int = 0,
           levels: dict[str, dict[str, float]] | None = None) -> dict:
    """The margin observer's accuracy at each level of reading error (module docstring): the rules applied
    to the misread cues of every state of `infos`, scored against its exact acceptable set."""
    from mdarqn_cli.envs.sim.task import oracle

    cfg = config or SimConfig()
    fields = {f.name for f in dataclass_fields(Cue)}
    states = [([Cue(**{k: v for k, v in c.items() if k in fields}) for c in info["cues"]],
               info["oracle"]["acceptable"]) for info in infos]
    out: dict = {"steps": len(states)}
    for k, (name, noise) in enumerate((levels or PERCEPTION_NOISE).items()):
        rng = np.random.default_rng([int(seed), k])
        hits = sum(oracle([misread(c, noise, rng) for c in cues], cfg)["best"] in acc for cues, acc in states)
        out[name] = {"accuracy": hits / len(states) if states else None, "noise": dict(noise)}
    return out


def _continuation_return(env, first: int, horizon: int,  # noqa: ANN001 (SocialInteractionEnv)
                         rng: np.random.Generator | None = None) -> float:
    """The `horizon`-step return of playing `first`, then the oracle's best action (or, with `rng`, uniformly
    random actions drawn from it)."""
    total = 0.0
    action = first
    for _ in range(horizon):
        _, r, _, truncated, info = env.step(action)
        total += r
        if truncated:
            break
        action = int(info["oracle"]["best"]) if rng is None else int(rng.integers(N_ACTIONS))
    return total


class ReturnGains:
    """A `uniform_states` visitor, every continuation played by the oracle from one snapshot:
    - at every `every`-th look/wave state, the `horizon`-step return of the labelled action minus that of
      waiting (`gains`);
    - at every `wait_every`-th state whose best action is waiting, the return of waiting minus that of waving
      (`wait_over_wave`) and minus that of looking (`wait_over_look`); in those whose label is wait alone
      (nobody to engage: look is not acceptable either), the same two differences again (`wait_only_over_wave`,
      `wait_only_over_look`): there both must be above 0, else a gesture is free where only waiting is right;
    - with `uniform`, in the same look/wave and wait-only states, the same differences with the continuation's
      actions drawn uniformly at random, one draw shared by the branches of a state (`uniform_gains`,
      `uniform_wait_only_over_wave`, `uniform_wait_only_over_look`)."""

    def __init__(self, horizon: int = 30, every: int = 3, wait_every: int = 3, uniform: bool = False) -> None:
        self.horizon, self.every, self.wait_every, self.uniform = horizon, every, wait_every, uniform
        self.gains: list[float] = []
        self.wait_over_wave: list[float] = []
        self.wait_over_look: list[float] = []
        self.wait_only_over_wave: list[float] = []
        self.wait_only_over_look: list[float] = []
        self.uniform_gains: list[float] = []
        self.uniform_wait_only_over_wave: list[float] = []
        self.uniform_wait_only_over_look: list[float] = []
        self._seen = {LOOK: 0, WAIT: 0}
        self._branched = 0  # states branched with a random continuation: each one's draws are its own

    def _returns(self, env, actions: tuple[int, ...],  # noqa: ANN001 (SocialInteractionEnv)
                 random_continuation: bool = False) -> list[float]:
        snap = env.snapshot()
        out = []
        key = self._branched
        self._branched += random_continuation
        for a in actions:
            rng = np.random.default_rng([UNIFORM_CONTINUATION_SEED, key]) if random_continuation else None
            out.append(_continuation_return(env, a, self.horizon, rng))
            env.restore(snap)
        return out

    def __call__(self, env, info: dict) -> None:  # noqa: ANN001 (SocialInteractionEnv)
        best = int(info["oracle"]["best"])
        kind = LOOK if best in (LOOK, WAVE) else WAIT if best == WAIT else None
        if kind is None:
            return
        self._seen[kind] += 1
        if self._seen[kind] % (self.every if kind == LOOK else self.wait_every):
            return
        if kind == LOOK:
            labelled, waited = self._returns(env, (best, WAIT))
            self.gains.append(labelled - waited)
            if self.uniform:
                labelled, waited = self._returns(env, (best, WAIT), random_continuation=True)
                self.uniform_gains.append(labelled - waited)
        else:
            waited, waved, looked = self._returns(env, (WAIT, WAVE, LOOK))
            self.wait_over_wave.append(waited - waved)
            self.wait_over_look.append(waited - looked)
            if list(info["oracle"]["acceptable"]) == [WAIT]:
                self.wait_only_over_wave.append(waited - waved)
                self.wait_only_over_look.append(waited - looked)
                if self.uniform:
                    waited, waved, looked = self._returns(env, (WAIT, WAVE, LOOK), random_continuation=True)
                    self.uniform_wait_only_over_wave.append(waited - waved)
                    self.uniform_wait_only_over_look.append(waited - looked)


def tied_with_waiting(env) -> tuple[int, ...]:  # noqa: ANN001 (a rendering SocialInteractionEnv)
    """The actions among (wait, look, wave) whose next decision's frames, each played from the current state
    (one snapshot, restored after each), are byte-identical to those after waiting: the centre crop the network
    acts on, grey and depth. Wait is always among them; the world is left as it was."""
    from mdarqn_cli.constants import CROP, MODALITIES
    from mdarqn_cli.data.augment import centre_box

    x0, y0 = centre_box()
    snap = env.snapshot()
    seen: dict[int, list[np.ndarray]] = {}
    for a in (WAIT, LOOK, WAVE):
        obs = env.step(a)[0]
        seen[a] = [obs[m][:, y0:y0 + CROP, x0:x0 + CROP].copy() for m in MODALITIES]
        env.restore(snap)
    return tuple(a for a in (WAIT, LOOK, WAVE)
                 if all(np.array_equal(x, y) for x, y in zip(seen[a], seen[WAIT], strict=True)))


class NextFrames:
    """A rendered `uniform_states` visitor: per visited state, `tied_with_waiting` where the label is wait
    alone, None elsewhere (`tied`, in the walk's order).

    There the three rewards are 0 (paper V-C) and a tied gesture's next state looks as waiting's does, so a
    learner that bootstraps from the frames (y = r + gamma max_a' Q(s', a'), eq. 1) gets the same target for it
    as for waiting: the label is right or wrong, but the reward cannot say which (README "Where the accuracy is
    lost")."""

    def __init__(self) -> None:
        self.tied: list[tuple[int, ...] | None] = []

    def __call__(self, env, info: dict) -> None:  # noqa: ANN001 (SocialInteractionEnv)
        self.tied.append(tied_with_waiting(env) if list(info["oracle"]["acceptable"]) == [WAIT] else None)


def reward_ties(acceptable: Sequence[Sequence[int]], observer: Sequence[int],
                tied: Sequence[Sequence[int] | None]) -> dict:
    """What the reward leaves to chance: of the steps where only waiting is right, how many there are, the share
    whose next frames after a wave (after a look) are those after waiting (`tied`: per step the tied actions,
    None elsewhere), and the accuracy of `observer`'s choices (the ceiling observer's) if it chose uniformly
    among the tied actions there (right with probability 1 / the number tied, where it chose wait) and as
    before everywhere else: the accuracy a learner that sees perfectly can expect when these rewards are all it
    has to break those ties."""
    if not len(acceptable) == len(observer) == len(tied):
        raise ValueError("acceptable, observer and tied differ in length")
    hits, ties = 0.0, []
    for acc, choice, t in zip(acceptable, observer, tied, strict=True):
        right = int(choice) in acc
        if list(acc) == [WAIT]:
            if not t or WAIT not in t:
                raise ValueError("a step where only waiting is right needs its tied actions, wait among them")
            ties.append(t)
            hits += right / len(t)
        else:
            hits += right
    share = lambda a: sum(a in t for t in ties) / len(ties) if ties else None  # noqa: E731
    return {"wait_only_states": len(ties), "wave_as_wait": share(WAVE), "look_as_wait": share(LOOK),
            "accuracy": hits / len(acceptable) if len(acceptable) else None}


def _se(v: list[float]) -> float | None:
    """Standard error of the mean."""
    return float(np.std(v) / np.sqrt(len(v))) if v else None


def consistency(infos: Sequence[dict], gains: ReturnGains) -> dict:
    """Do the rewards prefer the labels? The handshake reward where labelled and where not, the mean return
    gain of the labelled action over waiting in look/wave states, and of waiting over waving and over
    looking in states whose best action is waiting, and in those whose only acceptable action is waiting."""
    hs = [i["rewards"][HANDSHAKE] for i in infos if HANDSHAKE in i["oracle"]["acceptable"]]
    other = [i["rewards"][HANDSHAKE] for i in infos if HANDSHAKE not in i["oracle"]["acceptable"]]
    mean = lambda v: float(np.mean(v)) if v else None  # noqa: E731
    return {"handshake_reward_when_labelled": mean(hs), "handshake_reward_otherwise": mean(other),
            "look_wave_return_gain": mean(gains.gains), "look_wave_return_gain_se": _se(gains.gains),
            "look_wave_states": len(gains.gains),
            "wait_gain_over_wave": mean(gains.wait_over_wave), "wait_gain_over_wave_se": _se(gains.wait_over_wave),
            "wait_gain_over_look": mean(gains.wait_over_look), "wait_gain_over_look_se": _se(gains.wait_over_look),
            "wait_states": len(gains.wait_over_wave),
            "wait_only_gain_over_wave": mean(gains.wait_only_over_wave),
            "wait_only_gain_over_wave_se": _se(gains.wait_only_over_wave),
            "wait_only_gain_over_look": mean(gains.wait_only_over_look),
            "wait_only_gain_over_look_se": _se(gains.wait_only_over_look),
            "wait_only_states": len(gains.wait_only_over_wave),
            "uniform_behaviour": {
                "look_wave_return_gain": mean(gains.uniform_gains),
                "look_wave_return_gain_se": _se(gains.uniform_gains),
                "wait_only_gain_over_wave": mean(gains.uniform_wait_only_over_wave),
                "wait_only_gain_over_wave_se": _se(gains.uniform_wait_only_over_wave),
                "wait_only_gain_over_look": mean(gains.uniform_wait_only_over_look),
                "wait_only_gain_over_look_se": _se(gains.uniform_wait_only_over_look),
            } if gains.uniform else None,
            "horizon": gains.horizon,
            "blind_handshake": blind_handshake(infos)}


def blind_handshake(infos: Sequence[dict]) -> dict:
    """What a stream that cannot yet tell states apart learns of the handshake (issue 11): under the uniform
    behaviour of day 1 and the test set, a hand offered at a random state succeeds with probability s, the mean
    of the walk's `handshake_p`, so such a stream's Q(s, handshake) tends to s * 1 - (1 - s) * penalty while
    waiting's tends to 0 (paper V-C's rewards, eq. 1 on day 1 when the target network adds a constant).

    - `success`: s; `reward`: the mean handshake reward drawn on the walk at its penalty (s (1 + p) - p);
    - `indifference_penalty`: s / (1 - s), the failure penalty at which that value is 0. Below it a blind
      stream offers a hand everywhere (the paper's 0.1 against the real robot's 28 % exploring success,
      FACTS.md); above it, nowhere, and under the `sum` fusion its lowest handshake value is a vote against
      every hand the other stream offers (README "A blind stream's veto"). At it, the stream's handshake
      value follows only what it has learnt to rank.
    """
    p = [float(i["handshake_p"]) for i in infos]
    r = [float(i["rewards"][HANDSHAKE]) for i in infos]
    s = float(np.mean(p)) if p else None
    return {"success": s, "reward": float(np.mean(r)) if r else None, "states": len(p),
            "indifference_penalty": None if s is None or s >= 1 else s / (1 - s)}


def world_report(steps: int = 2000, seed: int = 0, n_seeds: int = 16, config: SimConfig | None = None,
                 ceiling_steps: int = 400, failure_penalty: float = 0.1, progress: Callable | None = None) -> dict:
    """Everything `mdarqn env calibrate` prints: fixed policies, labels, ceiling, consistency, margin."""
    seeds = held_out_seeds(n_seeds, seed)
    tick = progress or (lambda name: None)
    report: dict = {}
    for p in POLICIES:
        tick(p)
        report[p] = handshake_ratio(p, steps, seeds, config, failure_penalty).to_dict()
    tick("labels and consistency")
    gains = ReturnGains(every=1, uniform=True)
    infos = uniform_states(steps, seeds, config, failure_penalty=failure_penalty, visit=gains)
    report["labels"] = label_stats(infos)
    report["consistency"] = consistency(infos, gains)
    report["margin"] = margin(infos, config, seed)
    tick("ceiling")
    report["ceiling"] = None
    if ceiling_steps:
        frames = NextFrames()
        infos = uniform_states(ceiling_steps, seeds, config, render=True, failure_penalty=failure_penalty,
                               visit=frames)
        report["ceiling"] = {**ceiling(infos), "reward_ties": reward_ties(
            [i["oracle"]["acceptable"] for i in infos], [i["ceiling"]["best"] for i in infos], frames.tied)}
    return report
