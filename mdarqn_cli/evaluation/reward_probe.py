"""`mdarqn env reward-probe`: can this world's rewards teach its labels, to a learner that sees perfectly? (issue 11)

`env probe` asks whether the network can *see* the labels (supervised, on the oracle's answers). This asks
the other half of whether a campaign can reach Table I: whether the paper's reward (section V-C: +1 for a
handshake taken, -penalty for one refused, 0 otherwise), collected and learnt as the campaign's protocol
does (section V-D), makes the labelled action the one with the highest value. Where it fails, a network
that sees what the rules read fails too; the frames show more than the rule (`detail="cues"` adds some of
it), but where nothing the robot does changes the next frames (calibration's reward ties) no learner that
bootstraps from them can do better than a tie.

The learner perceives exactly what the volunteers' oracle reads (`envs/sim/task.py`): the number of the
rule that decides the state (1 a hand held out ... 6 nobody to engage), and with `detail="cues"` also
coarse cues of the person the rule is about (distance band, facing, coming closer, moving away). Its
Q-function is a table over those states, and each day it *fits its targets exactly*: the limit of a
network that learns the day's memory perfectly. Everything else is the campaign's protocol, from the
config:

- collect `collect.steps_per_day`, in scenes of `collect.episode_steps`, epsilon-greedy on the fused
  values with the campaign's linear anneal over all steps so far (`policy.*`; greedy ties broken at random,
  as the agent's `greedy_action` does; an exploratory action uniform, or with `policy.exploration` "cyclic"
  the day's step index mod 4, or "shuffled" that step's place in its turn's own order, as the campaign's
  `turn_action`); unrendered, so exploratory steps do not turn the head toward
  what moves as the campaign's stimulus steering does (paper V-B);
- keep the last `learn.replay_capacity` experiences;
- fitted Q iteration (eq. 1 with the target fixed between copies): Q(s, a) = the mean over the memory's
  experiences (s, a, r, s') of r + gamma * max_a' Q_target(s', a'), r less `learn.gesture_cost` for a look or a
  wave as the campaign's learner charges it (`agent.learner.learning_reward`); with `learn.n_step` n > 1 the
  n-step return of the network's learner instead (`n_step_entries`; with `learn.n_step_cut` "exploratory"
  cut before a later exploratory step, as the campaign's). One copy a day, the paper's
  update_target stage: one backup a day; with `learn.target_sync_every` N > 0 one backup per N of the day's
  `passes * mini_buffer / minibatch` updates;
- evaluate the greedy policy on a held-out test walk under the test set's uniform behaviour policy
  (calibration's held-out seeds) against the oracle's acceptable sets: Table I's accuracy, TPR and FPR, and
  live: the greedy policy's handshake ratio over `evaluate.live_steps` steps of other held-out worlds.

A state of this learner is a rule, and each rule has one acceptable set, so a learner whose greedy action is
acceptable in every rule scores 1: the ceiling here is 1 by construction, and whatever is lost is lost to
what the rewards say.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from types import SimpleNamespace
from typing import Any

import numpy as np

from mdarqn_cli.agent.policy import EpsilonSchedule, greedy_action, turn_action
from mdarqn_cli.constants import ACTIONS, GESTURES, HANDSHAKE, N_ACTIONS, WAIT
from mdarqn_cli.evaluation.metrics import table1_metrics

DETAILS: tuple[str, ...] = ("rule", "cues")
#: Training worlds of runs 0-2 start at TRAIN_BASE + 100_000 * run, later runs' at FAR_BASE + 100_000 * (run - 3):
#: clear of calibration's held-out blocks (900,000 + 1,000 * seed), where the test and live walks are.
TRAIN_BASE = 600_000
FAR_BASE = 10_000_000
#: Live worlds: calibration's held-out block for its run 7 (the test walk uses the probe's `seed`).
LIVE_SEED_SET = 7
#: The test walk's behaviour draws its actions from this generator seed (plus the probe's seed).
TEST_BEHAVIOUR_SEED = 5

State = tuple[int, ...]


def train_seeds(run: int, day: int) -> list[int]:
    """The world seeds of run `run`'s collection on `day` (a new scene every `collect.episode_steps`)."""
    base = TRAIN_BASE + 100_000 * run if run < 3 else FAR_BASE + 100_000 * (run - 3)
    return [base + 1000 * day + k for k in range(1000)]


def perceived_state(info: dict, detail: str = "rule") -> State:
    """What this learner sees of a decision: (rule,) or, with "cues", (rule, distance band 0-3 at 1 / 2 /
    3.5 m, facing the robot, coming closer, moving away) of the person the rule is about."""
    r = int(info["rule"])
    slot = info.get("rule_slot")
    if detail == "rule" or slot is None:
        return (r,)
    c = next(c for c in info["cues"] if c["slot"] == slot)
    d = float(c["distance"])
    return (r, int(d > 1.0) + int(d > 2.0) + int(d > 3.5), int(c["facing"] > 0.5), int(c["radial"] < -0.2),
            int(c["radial"] > 0.2))


def fitted_q(memory: list[tuple[State, int, float, State]], target: dict[State, np.ndarray],
             gamma: float) -> dict[State, np.ndarray]:
    """One backup of fitted Q iteration: Q(s, a) = mean over the memory's (s, a, r, s') of
    r + gamma * max_a' target(s', a') (0 for a state the target has never seen). Pairs (s, a) absent from
    the memory keep the target's value (0 for a new state)."""
    return fitted_q_with_se(memory, target, gamma)[0]


def fitted_q_with_se(memory: list[tuple[State, int, float, State]], target: dict[State, np.ndarray],
                     gamma: float) -> tuple[dict[State, np.ndarray], dict[State, np.ndarray]]:
    """`fitted_q`, and each value's standard error: the sample standard deviation of its targets y over the
    square root of their number (NaN where the memory holds fewer than two). A lead of one action over another
    smaller than about twice the root of their squared errors is a tie that the day's sample breaks."""
    sums: dict[tuple[State, int], list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    for s, a, r, s2, *discount in memory:  # an n-step entry carries its own discount gamma^m
        nxt = target.get(s2)
        y = r + (discount[0] if discount else gamma) * (float(nxt.max()) if nxt is not None else 0.0)
        acc = sums[(s, a)]
        acc[0] += y
        acc[1] += 1.0
        acc[2] += y * y
    q = {s: v.copy() for s, v in target.items()}
    se = {s: np.full(N_ACTIONS, np.nan) for s in target}
    for (s, a), (total, n, squares) in sums.items():
        mean = total / n
        q.setdefault(s, np.zeros(N_ACTIONS))[a] = mean
        if n > 1:  # the sample variance's n / (n - 1), then over n: the mean's squared error
            se.setdefault(s, np.full(N_ACTIONS, np.nan))[a] = math.sqrt(max(squares / n - mean * mean, 0.0) / (n - 1))
        else:
            se.setdefault(s, np.full(N_ACTIONS, np.nan))
    return q, se


def n_step_entries(steps: list[tuple[State, int, float, State, bool]], n: int, gamma: float,
                   greedy: list[bool] | None = None,
                   ) -> list[tuple[State, int, float, State] | tuple[State, int, float, State, float]]:
    """A day's (s, a, r, s', continues) steps as the memory's entries: (s, a, r, s') for n = 1 (eq. 1); for n > 1
    (`learn.n_step`, as the network's learner: `learner.n_step_return`) (s, a, G, s_{i+m}, gamma^m), G the next m
    <= n rewards discounted, m stopping where the scene does not continue or the day ends. With `greedy` (one
    flag per step; `learn.n_step_cut` "exploratory", as `ReplayMemory.n_step`) m also stops before a later step
    whose action was exploratory (Watkins's cut)."""
    if n <= 1:
        return [step[:4] for step in steps]
    out = []
    for i, (s, a, _, _, _) in enumerate(steps):
        g, m = 0.0, 0
        while True:
            g += gamma ** m * steps[i + m][2]
            m += 1
            if m >= n or not steps[i + m - 1][4] or i + m >= len(steps):
                break
            if greedy is not None and not greedy[i + m]:
                break
        out.append((s, a, g, steps[i + m - 1][3], gamma ** m))
    return out


def backups_per_day(cfg: Any) -> int:
    """Target copies, i.e. Bellman backups, in one day: 1 (the paper), or one per `target_sync_every` updates."""
    n = int(cfg.learn.target_sync_every)
    if n <= 0:
        return 1
    updates = cfg.learn.passes * cfg.learn.mini_buffer // cfg.learn.minibatch
    return max(1, math.ceil(updates / n))


def walk(env: Any, seeds: list[int], steps: int, episode: int,
         choose: Callable[[dict], int]) -> Iterator[tuple[dict, int, float, dict]]:
    """(info, action, reward, next info) for `steps` decisions, a fresh scene from the next seed every
    `episode` decisions (and whenever a scene ends within one)."""
    done, k = 0, 0
    while done < steps:
        _, info = env.reset(seed=int(seeds[k % len(seeds)]))
        k += 1
        for _ in range(min(episode, steps - done)):
            a = choose(info)
            _, r, _, truncated, nxt = env.step(a)
            yield info, a, float(r), nxt
            done += 1
            info = nxt
            if truncated:
                _, info = env.reset()


def score(chosen: list[int], acceptable: list[list[int]]) -> dict[str, float | None]:
    """Table I's accuracy, TPR and FPR (`metrics.table1_metrics`; handshake is positive)."""
    m = table1_metrics(chosen, acceptable)
    return {"accuracy": m["accuracy"], "tpr": m["tpr"], "fpr": m["fpr"]}


def run_once(cfg: Any, *, run: int = 0, seed: int = 0, detail: str = "rule", test_steps: int | None = None,
             advance: Callable[[int], Any] = lambda n=1: None) -> dict[str, Any]:
    """One campaign of the perfect-perception learner (module docstring); its per-day report."""
    from mdarqn_cli.config_sim import SimConfig
    from mdarqn_cli.envs.sim.calibrate import held_out_seeds
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    if detail not in DETAILS:
        raise ValueError(f"detail must be one of {DETAILS}, got {detail!r}")
    env = SocialInteractionEnv(SimConfig.from_dict(dict(cfg.env.sim)), cfg.reward.failure_penalty, render=False)
    episode = int(cfg.collect.episode_steps)
    rng = np.random.default_rng([TRAIN_BASE, run, seed])
    behaviour = np.random.default_rng([TEST_BEHAVIOUR_SEED, seed])
    n_test = int(test_steps or cfg.evaluate.test_steps)
    cost = float(cfg.learn.gesture_cost)
    try:
        test = [(perceived_state(i, detail), list(i["oracle"]["acceptable"]), int(i["rule"]))
                for i, _, _, _ in walk(env, held_out_seeds(16, seed), n_test, episode,
                                       lambda _: int(behaviour.integers(N_ACTIONS)))]
        advance(n_test)
        schedule = EpsilonSchedule(cfg.policy.epsilon_start, cfg.policy.epsilon_end, cfg.policy.anneal_steps)
        q: dict[State, np.ndarray] = {}
        memory: list[tuple[State, int, float, State]] = []
        clock = 0
        days = []
        for day in range(1, cfg.days + 1):
            frozen = {s: v.copy() for s, v in q.items()}

            day_step = 0
            flags: list[bool] = []  # whether each of the day's collected steps was greedy

            def choose(info: dict, frozen: dict = frozen, flags: list[bool] = flags, day: int = day) -> int:
                nonlocal clock, day_step
                eps = schedule(clock)
                clock += 1
                day_step += 1
                explored = rng.random() < eps
                flags.append(not explored)
                if explored:  # `policy.exploration` "cyclic" or "shuffled": the turn's action (`turn_action`)
                    turn = turn_action(cfg.policy.exploration, day_step - 1, (run, seed, day))
                    return int(rng.integers(N_ACTIONS)) if turn is None else turn
                return greedy_action(frozen.get(perceived_state(info, detail), np.zeros(N_ACTIONS)), rng)

            n = cfg.steps_on(day)
            seeds = train_seeds(run, day)
            hands = [0, 0]
            steps: list[tuple[State, int, float, State, bool]] = []
            previous = None
            for info, a, r, nxt in walk(env, seeds, n, episode, choose):
                if steps:  # the last step continues into this one unless the walk reset the scene in between
                    steps[-1] = (*steps[-1][:4], info is previous)
                steps.append((perceived_state(info, detail), a, r - cost * (a in GESTURES),
                              perceived_state(nxt, detail), False))
                previous = nxt
                if a == HANDSHAKE:
                    hands[0] += 1
                    hands[1] += r > 0
            memory.extend(n_step_entries(steps, int(cfg.learn.n_step), float(cfg.learn.gamma),
                                         flags if cfg.learn.n_step_cut == "exploratory" else None))
            memory = memory[-int(cfg.learn.replay_capacity):]
            for _ in range(backups_per_day(cfg)):
                q, se = fitted_q_with_se(memory, q, float(cfg.learn.gamma))
            greedy = {s: greedy_action(v, rng) for s, v in q.items()}
            chosen = [greedy.get(s, WAIT) for s, _, _ in test]
            live = [0, 0]
            for _, a, r, _ in walk(env, held_out_seeds(4, LIVE_SEED_SET + 10 * seed), int(cfg.evaluate.live_steps),
                                   episode, lambda i, greedy=greedy: greedy.get(perceived_state(i, detail), WAIT)):
                if a == HANDSHAKE:
                    live[0] += 1
                    live[1] += r > 0
            by_rule: dict[str, list[int]] = {}
            for c, (_, _, rule) in zip(chosen, test, strict=True):
                by_rule.setdefault(str(rule), [0] * N_ACTIONS)[c] += 1
            days.append({"day": day, **score(chosen, [a for _, a, _ in test]),
                         "greedy_actions": [chosen.count(k) for k in range(N_ACTIONS)],
                         "greedy_by_rule": dict(sorted(by_rule.items())),
                         "q_by_rule": {str(s[0]): [round(float(x), 4) for x in v] for s, v in sorted(q.items())
                                       if len(s) == 1},
                         "q_se_by_rule": {str(s[0]): [None if math.isnan(x) else round(float(x), 4) for x in v]
                                          for s, v in sorted(se.items()) if len(s) == 1},
                         "live_offered": live[0], "live_taken": live[1],
                         "live_ratio": live[1] / live[0] if live[0] else None,
                         "collected_offered": hands[0], "collected_taken": hands[1]})
            advance(n)
    finally:
        env.close()
    acceptable = [a for _, a, _ in test]
    constants = {k: score([k] * len(test), acceptable)["accuracy"] for k in range(N_ACTIONS)}
    return {"days": days, "constants": constants, "test_steps": len(test)}


def by_rule(last_days: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Where the accuracy of a day is lost, rule by rule, over runs: the test steps the rule decides (per run), the
    share where the greedy action is acceptable, the greedy actions summed over runs, and the mean over runs of
    the rewards' preference for the label: max Q over the rule's acceptable actions minus max Q over the others
    (> 0: the rewards teach the label; about 0: a tie the learner breaks by noise), and the mean over runs of
    that lead's standard error (`preference_se`: the root of the two values' squared errors, `fitted_q_with_se`;
    None where a value rests on fewer than two targets). The preference needs a state per rule (`detail="rule"`,
    whose `q_by_rule` it reads); with "cues" it is None wherever a rule has several."""
    from mdarqn_cli.envs.sim.task import RULE_NAMES, RULES

    out: dict[str, dict[str, Any]] = {}
    for rule, spec in RULES.items():
        key = str(rule)
        counts = np.zeros(N_ACTIONS, dtype=np.int64)
        prefs, errors = [], []
        for d in last_days:
            counts += np.asarray(d["greedy_by_rule"].get(key, [0] * N_ACTIONS))
            q = d["q_by_rule"].get(key)
            if q is not None:
                good = max(spec["acceptable"], key=lambda a: q[a])
                bad = max((a for a in range(N_ACTIONS) if a not in spec["acceptable"]), key=lambda a: q[a])
                prefs.append(q[good] - q[bad])
                se = d.get("q_se_by_rule", {}).get(key)
                if se is not None and se[good] is not None and se[bad] is not None:
                    errors.append(math.hypot(se[good], se[bad]))
        n = int(counts.sum())
        out[key] = {"name": RULE_NAMES[rule], "acceptable": list(spec["acceptable"]),
                    "test_steps": n // max(len(last_days), 1),
                    "right": float(counts[spec["acceptable"]].sum() / n) if n else None,
                    "greedy_actions": counts.tolist(),
                    "label_preference": float(np.mean(prefs)) if prefs else None,
                    "preference_se": float(np.mean(errors)) if errors and len(errors) == len(prefs) else None}
    return out


def reward_probe(cfg: Any, *, runs: int = 1, seed: int = 0, detail: str = "rule", test_steps: int | None = None,
                 workers: int = 1, progress: Callable[..., Any] | None = None) -> dict[str, Any]:
    """`runs` campaigns of the perfect-perception learner on different training worlds, one held-out test
    walk; the report of `mdarqn env reward-probe --json`: per day the mean and range over runs. With `workers`
    > 1 the runs go to that many processes (the same figures: each run draws from its own generators)."""
    if runs < 1 or workers < 1:
        raise ValueError(f"runs and workers must be >= 1, got {runs}, {workers}")
    t0 = time.monotonic()
    bar = progress or (lambda *a, **k: nullcontext(SimpleNamespace(advance=lambda n=1: None)))
    n_test = int(test_steps or cfg.evaluate.test_steps)
    per_run = n_test + sum(cfg.steps_on(d) for d in range(1, cfg.days + 1))
    with bar("reward-probe", total=runs * per_run) as b:
        if workers == 1 or runs == 1:
            reports = [run_once(cfg, run=k, seed=seed, detail=detail, test_steps=n_test, advance=b.advance)
                       for k in range(runs)]
        else:
            with ProcessPoolExecutor(min(workers, runs)) as pool:
                futures = [pool.submit(run_once, cfg, run=k, seed=seed, detail=detail, test_steps=n_test)
                           for k in range(runs)]
                reports = []
                for f in futures:
                    reports.append(f.result())
                    b.advance(per_run)
    days = []
    for d in range(cfg.days):
        at_day = [r["days"][d] for r in reports]
        row: dict[str, Any] = {"day": d + 1}
        for key in ("accuracy", "tpr", "fpr", "live_ratio"):
            vals = [p[key] for p in at_day if p[key] is not None]
            row[key] = float(np.mean(vals)) if vals else None
            row[f"{key}_range"] = [float(min(vals)), float(max(vals))] if vals else None
        row["per_run"] = at_day
        days.append(row)
    constants = reports[0]["constants"]
    return {"days": days, "last": {k: days[-1][k] for k in ("accuracy", "tpr", "fpr", "live_ratio")},
            "last_by_rule": by_rule([r["days"][-1] for r in reports]),
            "constant": {ACTIONS[k]: v for k, v in constants.items()},
            "best_constant_accuracy": max(constants.values()), "ceiling_accuracy": 1.0,
            "runs": runs, "detail": detail, "backups_per_day": backups_per_day(cfg),
            "failure_penalty": cfg.reward.failure_penalty, "gesture_cost": cfg.learn.gesture_cost,
            "gamma": cfg.learn.gamma,
            "replay_capacity": cfg.learn.replay_capacity, "days_run": cfg.days,
            "test_steps": reports[0]["test_steps"], "seconds": round(time.monotonic() - t0, 1)}
