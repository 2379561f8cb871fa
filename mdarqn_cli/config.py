"""The typed campaign config and the one typed builder: YAML in, `--set a.b=v` overrides, ablation flags,
validation. The bottom of the layering: it imports only `config_sim` (the world's schema) and `errors`.

Every constant of DESIGN.md section 4 has a key here, named after the paper's symbol where it has one.
`build` turns a plain mapping into any of these dataclasses (sweep specs use it too); a bad config gives
one clear line per problem (key, what was expected, the closest valid name for an unknown key) as a
`ConfigError`, which the CLI prints before exiting with code 2.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import LR_SCHEDULES, N_STEP_CUTS
from mdarqn_cli.errors import UserError

#: The built-in experiments shipped with the package: `--config paper`, `mdarqn sweep table1`.
BUILTIN_DIR = Path(__file__).resolve().parent / "experiments"

T = TypeVar("T")

PAPER_STEPS_PER_DAY = [2009, 2009, 620, 2009, 2009, 809, 583, 1105, 100, 422, 192, 46, 1009, 1009]


class ConfigError(UserError):
    """One or more problems in a config; `problems` holds one line each."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass
class AgentConfig:
    """The network (paper section IV; DESIGN section 4)."""

    model: Literal["mdarqn", "mdqn"] = "mdarqn"
    attention: bool = True
    streams: list[str] = field(default_factory=lambda: ["gray", "depth"])
    fusion: Literal["sum", "softmax", "minmax"] = "sum"
    #: "equal": the paper's fusion, each stream's normalised Q weighted 1/2. "handshake_auc": a named deviation
    #: (README "A blind stream's veto"): each stream weighted by how well its Q(s, handshake) told the memory's
    #: successful handshakes from the failed ones at the end of its learn day, max(0, 2 AUC - 1)
    #: (`agent.reliability`), so that a stream blind to the handshake cue does not veto the other's offers.
    #: A single-stream agent has nothing to weigh and ignores it.
    fusion_weights: Literal["equal", "handshake_auc"] = "equal"
    q_head_relu: bool = True
    loss_steps: Literal["all", "last"] = "all"
    #: False: the paper's network. True: a named deviation (issue 11, README "Does the agent learn?"): each
    #: trunk feature vector a_l is layer-normalised over its D = 256 channels before attention and the LSTM
    #: see it (MDARQN only).
    feature_norm: bool = False
    #: False: the paper's input, frames scaled to [0, 1]. True: a named deviation (README "Does the agent
    #: learn?"): each grey frame standardised by its own mean and spread (`networks.standardise_frames`);
    #: depth keeps the paper's input (its absolute values are the distance cue).
    input_norm: bool = False
    #: 1: the paper's network, the 198x198 crop at full resolution. 2 or 3: a named deviation (README "A smaller
    #: image"): the crop mean-pooled 2x2 or 3x3 before a trunk sized to give the same 7x7 grid
    #: (`networks.TRUNKS`): a third or a seventh of the trunk's multiply-adds, a learner update in about half or 0.3
    #: of the paper's time on these CPUs (MDARQN only).
    downsample: int = 1
    #: False: the paper's Q head, Linear(256, 4). True: a named deviation (README "A shared value level"): the
    #: dueling head Q = V + A - mean(A) (`networks.dueling_q`; Wang et al. 2016), so that each TD error moves the
    #: value level that all four actions share (MDARQN only).
    dueling: bool = False
    #: 0: the paper's, the robot acts (collects, is evaluated) with the online network. H > 0: a named deviation
    #: (README "Acting with averaged weights"): it acts with the average of the online weights over the updates,
    #: the mean while there have been at most H updates and an exponential average of horizon H after
    #: (`StreamLearner.weight_average`); learning and the target network stay the paper's.
    weight_average: int = 0
    #: 0: the paper's. k > 0: the same deviation over days (README "Acting with averaged weights"): the robot acts
    #: with the mean of the online weights at the end of the last k learn days (fewer on the first days;
    #: `StreamLearner.close_day`). Not with `weight_average`.
    average_days: int = 0


@dataclass
class LearnConfig:
    """DQN as the authors ran it (Mnih 2015; DESIGN section 4)."""

    gamma: float = 0.99
    lr: float = 2.5e-4
    rms_decay: float = 0.95  # centred RMSProp: g = decay g + (1 - decay) dw, likewise g2
    rms_eps: float = 0.01  # inside the square root: w -= lr dw / sqrt(g2 - g^2 + eps)
    grad_clip: float = 5.0  # gradient entries clamped to [-grad_clip, grad_clip] (authors' MDARQN code)
    optimizer: Literal["rmsprop", "adam"] = "rmsprop"  # "adam": a named deviation (issue 11, README)
    replay_capacity: int = 3750
    mini_buffer: int = 2000
    passes: int = 10
    minibatch: int = 25
    checkpoint_every: int = 100  # updates between in-stage checkpoints
    #: 0: the paper's protocol, the target network is copied once a day (the update_target stage), so a day's
    #: targets bootstrap from yesterday's network and values look one step further ahead each day. N > 0: a
    #: named deviation (issue 11; the authors' offline learning code synced every 2,400 of 48,000 updates):
    #: also copy it every N updates within the day.
    target_sync_every: int = 0
    #: 0: the paper's reward (V-C: 0 for wait, look and wave). c > 0: a named deviation (issue 11, README "A gesture
    #: is not free"): the learner charges itself c for every look and wave it learns from, y = r - c + gamma max
    #: Q_target(s', a') (eq. 1); the world's reward, and every reward a report counts, stay the paper's. Where
    #: nothing the robot does changes the next frames (nobody to engage), the paper's reward ties waiting with a
    #: gesture and noise breaks the tie; the cost breaks it toward waiting, the label there.
    gesture_cost: float = 0.0
    #: 1: the paper's one-step target (eq. 1). n > 1: a named deviation (issue 11, README "n-step returns"):
    #: y = the next m <= n logged rewards, discounted, + gamma^m max Q_target(s_{i+m}) (m stops at the day's or
    #: episode's end), so a look or a wave is credited with the handshake it leads to within n steps rather than
    #: only through yesterday's value of the next frames, which stays flat while no hand pays.
    n_step: int = 1
    #: "none": an n-step return sums the next m <= n logged rewards whatever the actions were. "exploratory": a named
    #: deviation (issue 11, README "n-step returns cut at exploration"; Watkins's Q(lambda), Sutton and Barto
    #: 12.10): m also stops before the first later step whose action was exploratory, so the return is the greedy
    #: policy's, not the exploring one's (exploring in turn, an exploratory wave is followed by a handshake whenever
    #: the next step explores too).
    n_step_cut: str = "none"
    #: "constant": the paper's learning rate at every update. "cosine": a named deviation (issue 11, README "The
    #: day's last updates pick its gestures"): update k of a day's K runs at lr * (1 + cos(pi k / K)) / 2, from lr
    #: at the day's first update to nearly 0 at its last, restarting each day (`agent.day.lr_scale`). 80 more
    #: updates at the constant rate on the same memory changed day 7's greedy policy from never waiting to waiting
    #: at 310 of 560 test steps: the day's last updates, not its memory, chose the gestures.
    lr_schedule: str = "constant"



#: How an exploratory step picks its action (`policy.exploration`): "uniform", the paper's epsilon-greedy (V-D), or
#: "cyclic", a named deviation (issue 11): wait, look, wave, handshake in turn by the day's step index, as the
#: authors' released histories show their robot exploring on days 1-3 (FACTS.md: [503 502 502 502] of 2,009 steps
#: on days 1 and 2, [155 155 155 155] of 620 on day 3; handshake success 0.17-0.24 on days 1-2).
#: "shuffled", a second named deviation (issue 11; README "Exploring in shuffled turns"): every turn of four steps
#: (steps 4k..4k+3 of the day) explores the four actions once each, in an order drawn afresh for each turn, so no
#: action always follows another (in turn, an exploratory wave is followed by a handshake whenever the next step
#: explores too, and a wave's n-step return holds that handshake).
EXPLORATIONS: tuple[str, ...] = ("uniform", "cyclic", "shuffled")


@dataclass
class PolicyConfig:
    """Epsilon-greedy, annealed linearly over the campaign's interaction steps (paper V-D)."""

    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    anneal_steps: int = 28000
    #: "uniform": the paper's uniformly random exploratory action. "cyclic": a named deviation (issue 11), wait,
    #: look, wave, handshake in turn by the day's step index, as the authors' robot explored on days 1-3 of its
    #: released histories (`EXPLORATIONS`; README "Exploring in turn, with a still head"). "shuffled": each turn of
    #: four steps explores the four actions once, in a fresh order per turn (`EXPLORATIONS`).
    exploration: str = "uniform"


@dataclass
class AugmentConfig:
    """Paper V-E: a random crop and a mirrored random crop per experience."""

    enabled: bool = True
    #: False: a named deviation (issue 11), the second variant is not mirrored (two random crops). A simulated
    #: person holds out the right hand; its mirror image is a left hand no test step shows (README, probe).
    mirror: bool = True
    #: N: a named deviation (issue 11), every crop box within N pixels of the centre crop's on both axes; None:
    #: the paper's box anywhere in the 320x240 frame (up to 61 pixels from the centre crop). The labels and
    #: rewards are the centre crop's (what the agent acted on), so a far box can leave out whom they are about.
    max_shift: int | None = None


@dataclass
class RewardConfig:
    """Paper V-C: +1 successful handshake, -failure_penalty unsuccessful, 0 otherwise."""

    failure_penalty: float = 0.1


@dataclass
class SteeringConfig:
    """Attention steering (paper V-B, eq. 7-8): 4 cut points per axis in 198x198 input pixels."""

    x_thresholds: list[float] = field(default_factory=lambda: [39.6, 79.2, 118.8, 158.4])
    y_thresholds: list[float] = field(default_factory=lambda: [39.6, 79.2, 118.8, 158.4])
    stream: Literal["gray", "depth"] = "gray"
    #: False: a named deviation (issue 11), the attention steers nothing and greedy steps turn as exploratory
    #: steps do (below). An untrained network's near-uniform attention puts its mark in a random region, and each
    #: greedy step turns the robot by up to 60 degrees (eq. 8) until the scene ends.
    attention: bool = True
    #: False: a named deviation (issue 11), no step turns towards a stimulus (paper V-B's non-greedy steering); with
    #: `attention` false too the head never turns. On paper-sim's day 1 (cyclic exploration, 2.7 % of the steps
    #: greedy) a hand was in view at 199 of 2,009 steps with the paper's steering and at 306 with the head never
    #: turned, the share of the unrendered world (README "Exploring in turn, with a still head").
    stimulus: bool = True


@dataclass
class EnvConfig:
    """Where experience comes from: the simulated world or recorded interaction logs."""

    kind: Literal["sim", "recorded"] = "sim"
    logs: list[str] = field(default_factory=list)
    sim: dict[str, Any] = field(default_factory=dict)


@dataclass
class CollectConfig:
    """Interaction steps per day (a list of one entry per day, or one number for all days)."""

    steps_per_day: list[int] = field(default_factory=lambda: list(PAPER_STEPS_PER_DAY))
    episode_steps: int = 50  # a scene lasts this long; episodes are the collect stage's checkpoints
    workers: int = 1  # rendering processes; episodes are independent, so the log is the same for any count


@dataclass
class EvaluateConfig:
    """Paper VI, Table I: a held-out test set with oracle labels and live handshake trials."""

    test_steps: int = 560
    live_steps: int = 200
    overlays: int = 4
    batch: int = 16


@dataclass
class CampaignConfig:
    """A whole 14-day campaign (DESIGN sections 3-6)."""

    days: int = 14
    seed: int = 0
    device: str = "cpu"
    precision: Literal["fp32", "bf16", "auto"] = "fp32"
    depth_max_mm: int = 4000
    agent: AgentConfig = field(default_factory=AgentConfig)
    learn: LearnConfig = field(default_factory=LearnConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    steering: SteeringConfig = field(default_factory=SteeringConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)

    def steps_on(self, day: int) -> int:
        """Interaction steps of `day` (1-based)."""
        spd = self.collect.steps_per_day
        return int(spd[0] if len(spd) == 1 else spd[day - 1])

    def steps_before(self, day: int) -> int:
        """Campaign-wide interaction steps before `day`: the epsilon schedule's clock."""
        return sum(self.steps_on(d) for d in range(1, day))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------------- parsing

def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin is list:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    if origin is dict:
        return "a mapping"
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(tp, str(tp))


def _coerce(value: Any, tp: Any, key: str, problems: list[str]) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        if value not in typing.get_args(tp):
            problems.append(f"{key}: expected {_type_name(tp)}, got {value!r}")
        return value
    if origin is list:
        (inner,) = typing.get_args(tp)
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            value = [v.strip() for v in value.split(",") if v.strip()] if isinstance(value, str) else [value]
        if not isinstance(value, list):
            problems.append(f"{key}: expected {_type_name(tp)}, got {value!r}")
            return value
        return [_coerce(v, inner, f"{key}[{i}]", problems) for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            problems.append(f"{key}: expected a mapping, got {value!r}")
        return value
    if isinstance(tp, types.UnionType):  # `X | None`: None, or an X
        arms = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None and len(arms) < len(typing.get_args(tp)):
            return None
        return _coerce(value, arms[0], key, problems) if len(arms) == 1 else value
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "1", "0"):
            return value.lower() in ("true", "yes", "1")
        problems.append(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            problems.append(f"{key}: expected an integer, got {value!r}")
            return value
        try:
            return int(value)
        except ValueError:
            problems.append(f"{key}: expected an integer, got {value!r}")
            return value
    if tp is float:
        if isinstance(value, bool):
            problems.append(f"{key}: expected a number, got {value!r}")
            return value
        try:
            return float(value)
        except (TypeError, ValueError):
            problems.append(f"{key}: expected a number, got {value!r}")
            return value
    if tp is str:
        if not isinstance(value, str):
            problems.append(f"{key}: expected a string, got {value!r}")
        return str(value)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, key, problems)
    return value


def build(cls: type[T], data: Any, prefix: str, problems: list[str]) -> T:
    """The typed builder: an instance of the dataclass `cls` from a plain mapping (YAML), every value
    coerced to its field's type; each problem (an unknown key with the closest valid name, a value of the
    wrong type) is appended to `problems` as one line "<prefix.key>: ...", and the default is kept."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        problems.append(f"{prefix or 'config'}: expected a mapping, got {data!r}")
        return cls()
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f" (did you mean {(prefix + '.' if prefix else '') + close[0]!r}?)" if close else ""
            problems.append(f"{full}: unknown key{hint}")
            continue
        kwargs[key] = _coerce(value, hints[key], full, problems)
    return cls(**kwargs)


def _check(cfg: CampaignConfig, problems: list[str]) -> None:
    def need(cond: bool, msg: str) -> None:
        if not cond:
            problems.append(msg)

    need(1 <= cfg.days <= 365, f"days: expected 1..365, got {cfg.days}")
    spd = cfg.collect.steps_per_day
    need(len(spd) in (1, cfg.days) if isinstance(spd, list) else False,
         f"collect.steps_per_day: expected 1 or {cfg.days} entries (one per day), got {len(spd)}")
    need(all(isinstance(s, int) and s >= 2 for s in spd), "collect.steps_per_day: every day needs >= 2 steps")
    need(1 <= cfg.collect.workers <= 64, f"collect.workers: expected 1..64, got {cfg.collect.workers}")
    need(cfg.collect.episode_steps >= 2, f"collect.episode_steps: expected >= 2, got {cfg.collect.episode_steps}")
    streams = cfg.agent.streams
    need(len(streams) >= 1 and len(set(streams)) == len(streams) and set(streams) <= {"gray", "depth"},
         f"agent.streams: expected 'gray', 'depth' or both, got {streams!r}")
    need(0.0 <= cfg.learn.gamma < 1.0, f"learn.gamma: expected 0 <= gamma < 1, got {cfg.learn.gamma}")
    need(cfg.learn.lr > 0, f"learn.lr: expected > 0, got {cfg.learn.lr}")
    need(0 <= cfg.learn.rms_decay < 1, f"learn.rms_decay: expected 0 <= decay < 1, got {cfg.learn.rms_decay}")
    need(cfg.learn.rms_eps > 0, f"learn.rms_eps: expected > 0, got {cfg.learn.rms_eps}")
    need(cfg.learn.grad_clip > 0, f"learn.grad_clip: expected > 0, got {cfg.learn.grad_clip}")
    need(not cfg.agent.feature_norm or cfg.agent.model == "mdarqn",
         "agent.feature_norm: only for model mdarqn (the MDQN stream has no per-location feature vectors)")
    need(isinstance(cfg.agent.downsample, int) and not isinstance(cfg.agent.downsample, bool)
         and cfg.agent.downsample in (1, 2, 3),
         f"agent.downsample: expected 1 (the paper's full crop), 2 or 3, got {cfg.agent.downsample!r}")
    need(isinstance(cfg.agent.weight_average, int) and not isinstance(cfg.agent.weight_average, bool)
         and cfg.agent.weight_average >= 0,
         f"agent.weight_average: expected 0 (act with the online network, the paper's) or a horizon in updates "
         f">= 1, got {cfg.agent.weight_average!r}")
    need(isinstance(cfg.agent.average_days, int) and not isinstance(cfg.agent.average_days, bool)
         and cfg.agent.average_days >= 0,
         f"agent.average_days: expected 0 (act with the online network, the paper's) or a number of days >= 1, "
         f"got {cfg.agent.average_days!r}")
    need(not (cfg.agent.weight_average and cfg.agent.average_days),
         "agent.weight_average and agent.average_days: choose one way of averaging the acting weights")
    need(not cfg.agent.dueling or cfg.agent.model == "mdarqn",
         "agent.dueling: only for model mdarqn (the MDQN baseline keeps the authors' head)")
    need(cfg.agent.downsample == 1 or cfg.agent.model == "mdarqn",
         "agent.downsample: only for model mdarqn (the MDQN baseline keeps the authors' full-resolution layers)")
    need(cfg.augment.max_shift is None or cfg.augment.max_shift >= 0,
         f"augment.max_shift: expected >= 0 pixels (or null: anywhere in the frame), got {cfg.augment.max_shift}")
    need(cfg.learn.n_step >= 1, f"learn.n_step: expected >= 1 (1: the paper's one-step target), got {cfg.learn.n_step}")
    need(cfg.learn.lr_schedule in LR_SCHEDULES,
         f"learn.lr_schedule: expected one of {', '.join(LR_SCHEDULES)}, got {cfg.learn.lr_schedule!r}")
    need(cfg.learn.n_step_cut in N_STEP_CUTS,
         f"learn.n_step_cut: expected one of {', '.join(N_STEP_CUTS)}, got {cfg.learn.n_step_cut!r}")
    need(cfg.learn.target_sync_every >= 0,
         f"learn.target_sync_every: expected >= 0 (0: once a day), got {cfg.learn.target_sync_every}")
    for k in ("replay_capacity", "mini_buffer", "passes", "minibatch", "checkpoint_every"):
        need(getattr(cfg.learn, k) >= 1, f"learn.{k}: expected >= 1, got {getattr(cfg.learn, k)}")
    need(0 <= cfg.policy.epsilon_end <= cfg.policy.epsilon_start <= 1,
         "policy: expected 0 <= epsilon_end <= epsilon_start <= 1")
    need(cfg.policy.anneal_steps >= 1, "policy.anneal_steps: expected >= 1")
    need(cfg.policy.exploration in EXPLORATIONS,
         f"policy.exploration: expected one of {', '.join(EXPLORATIONS)}, got {cfg.policy.exploration!r}")
    need(cfg.reward.failure_penalty >= 0, "reward.failure_penalty: expected >= 0")
    need(0 <= cfg.learn.gesture_cost <= 1, "learn.gesture_cost: expected 0 to 1")
    for axis in ("x_thresholds", "y_thresholds"):
        t = getattr(cfg.steering, axis)
        need(len(t) == 4 and all(a < b for a, b in zip([0.0, *t], [*t, 198.0], strict=True)),
             f"steering.{axis}: expected 4 increasing cut points inside (0, 198), got {t}")
    need(cfg.depth_max_mm > 0, "depth_max_mm: expected > 0")
    need(cfg.device == "cpu" or cfg.device.startswith("cuda"),
         f"device: expected 'cpu' or 'cuda[:N]', got {cfg.device!r}")
    if cfg.env.kind == "recorded":
        need(len(cfg.env.logs) >= 1, "env.logs: a recorded environment needs at least one log (--logs)")
    for k in ("test_steps", "live_steps", "batch"):
        need(getattr(cfg.evaluate, k) >= 1, f"evaluate.{k}: expected >= 1")


def from_dict(data: dict[str, Any]) -> CampaignConfig:
    """Build and validate a config; raises ConfigError listing every problem."""
    problems: list[str] = []
    cfg = build(CampaignConfig, data, "", problems)
    if not problems:
        _check(cfg, problems)
    if problems:
        raise ConfigError(problems)
    try:  # env.sim is validated by the world's own schema
        sim = SimConfig.from_dict(cfg.env.sim) if cfg.env.sim else SimConfig()
    except UserError as e:
        raise ConfigError([f"env.sim: {e}"]) from None
    if cfg.env.kind == "sim" and cfg.collect.episode_steps > sim.scene_steps:
        # an episode is one scene: the replay memory never pairs s with an s' from another scene
        raise ConfigError([f"collect.episode_steps: expected <= env.sim.scene_steps ({sim.scene_steps}), "
                           f"got {cfg.collect.episode_steps}"])
    return cfg


def set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Apply one `a.b.c=value` override to nested dicts (value parsed as YAML)."""
    keys = dotted.split(".")
    node = data
    for k in keys[:-1]:
        nxt = node.setdefault(k, {})
        if not isinstance(nxt, dict):
            raise ConfigError([f"--set {dotted}: {k} is not a section"])
        node = nxt
    node[keys[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    """`a.b=v` -> ("a.b", v) with v parsed as YAML (so 0.5, true, [1, 2] work)."""
    if "=" not in text:
        raise ConfigError([f"--set {text!r}: expected KEY=VALUE, e.g. --set learn.lr=0.0001"])
    key, _, raw = text.partition("=")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.strip(), value


def builtin_names(kind: Literal["config", "sweep"] = "config") -> list[str]:
    """Names of the built-in experiments (`paper`, `ablations/mdqn`) or sweeps (`table1`)."""
    if kind == "sweep":
        return sorted(p.stem for p in (BUILTIN_DIR / "sweeps").glob("*.yaml"))
    return sorted([p.stem for p in BUILTIN_DIR.glob("*.yaml")]
                  + [f"{p.parent.name}/{p.stem}" for p in BUILTIN_DIR.glob("ablations/*.yaml")])


def find_config(name: str | Path, kind: Literal["config", "sweep"] = "config") -> Path:
    """A config (or sweep spec) file: `name` as a path when that file exists, else the built-in of that
    name (`paper`, `quick`, `ablations/mdqn`; sweeps: `table1`), so the defaults work from any folder. The
    repository's spelling `experiments/paper.yaml` names the same built-in file from anywhere."""
    p = Path(name)
    if p.is_file():
        return p
    what = "sweep spec" if kind == "sweep" else "config file"
    if p.is_absolute() or ".." in p.parts or not p.parts:
        raise ConfigError([f"{name}: no such {what}"])
    rel = Path(*p.parts[1:]) if p.parts[0] == "experiments" and len(p.parts) > 1 else None
    stem = str(rel if rel is not None else p).removesuffix(".yaml")
    builtin = (BUILTIN_DIR if rel is not None or kind == "config" else BUILTIN_DIR / "sweeps") / f"{stem}.yaml"
    if builtin.is_file():
        return builtin
    names = builtin_names(kind)
    close = difflib.get_close_matches(stem.removeprefix("sweeps/"), names, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    top = [n for n in names if "/" not in n]
    sub = [n.split("/", 1)[1] for n in names if "/" in n]
    listing = ", ".join(top) + (f"; ablations/: {', '.join(sub)}" if sub else "")
    raise ConfigError([f"{name}: no such {what} nor built-in {kind} ({hint}built-in: {listing})"])


def read_mapping(path: Path) -> dict[str, Any]:
    """The YAML mapping of one file as written (an empty file: {}), or a one-line ConfigError naming it."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as e:
        raise ConfigError([f"{path}: not valid YAML ({str(e).splitlines()[0]})"]) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError([f"{path}: expected a mapping at the top level"])
    return data


def read_yaml(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A YAML mapping from disk (its `base:` files merged under it), or a ConfigError naming the file;
    a `base:` chain that comes back to a file already in it is refused, naming the files."""
    p = Path(path)
    here = p.resolve()
    if here in _chain:
        loop = [*_chain[_chain.index(here):], here]
        raise ConfigError([f"{_chain[-1]}: base: cycle {' -> '.join(str(f) for f in loop)}"])
    if not p.is_file():
        raise ConfigError([f"{p}: no such config file"])
    data = read_mapping(p)
    base = data.pop("base", None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError([f"{p}: base: expected a file name, got {base!r}"])
        merged = read_yaml(p.parent / base, (*_chain, here))
        _deep_update(merged, data)
        data = merged
    return data


def _deep_update(dst: dict[str, Any], src: dict[str, Any]) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict) and k != "sim":
            _deep_update(dst[k], v)
        elif isinstance(v, dict) and isinstance(dst.get(k), dict):
            dst[k] = {**dst[k], **v}
        else:
            dst[k] = v


@dataclass
class Ablation:
    """The ablation flags of the CLI; None leaves the config's value."""

    augment: bool | None = None
    attention: bool | None = None
    model: str | None = None
    streams: str | None = None
    penalty: float | None = None
    env: str | None = None
    logs: list[str] | None = None
    seed: int | None = None
    device: str | None = None
    precision: str | None = None


def apply_ablation(data: dict[str, Any], a: Ablation) -> dict[str, Any]:
    """Set the keys the ablation flags name (flags win over the file and --set)."""
    flags = {"augment.enabled": a.augment, "agent.attention": a.attention, "agent.model": a.model,
             "agent.streams": a.streams, "reward.failure_penalty": a.penalty, "env.kind": a.env,
             "env.logs": a.logs, "seed": a.seed, "device": a.device, "precision": a.precision}
    for key, value in flags.items():
        if value is not None:
            set_dotted(data, key, value)
    return data


def resolve(config_path: str | Path | None = None, overrides: list[str] | None = None,
            ablation: Ablation | None = None) -> CampaignConfig:
    """YAML file or built-in name (or the defaults), then `--set` overrides, then the ablation flags; validated."""
    data = read_yaml(find_config(config_path)) if config_path else {}
    for text in overrides or []:
        set_dotted(data, *parse_override(text))
    apply_ablation(data, ablation or Ablation())
    return from_dict(data)


def to_yaml(cfg: CampaignConfig) -> str:
    return yaml.safe_dump(cfg.to_dict(), sort_keys=True)
