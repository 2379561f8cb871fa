"""The campaign's held-out test set (paper VI: 560 steps, 4480 frames per modality), made once.

Scenes come from seeds of their own stream (stage `testset`), so none is seen while collecting. The
behaviour policy is uniform over the four actions, so the scenes' people are met in every state of
engagement; each step stores the observation and the oracle's acceptable set and best action. The stage's
metrics carry the baselines every accuracy is shown beside: each constant action's accuracy (always-wait
among them) and the world's visible-state ceiling on these very steps (calibration's ceiling observer, who
reads who is in the crop off a segmentation pass of the same frames; issue 10), and what of it the reward
leaves to chance: at each step where only waiting is right, the gestures whose next frames are those after
waiting (played from the same state and undone; `extra.reward_ties` of the step's record, null elsewhere) get
the target of waiting from any learner that bootstraps from frames, and the ceiling observer choosing at random
among them scores `ceiling.reward_ties.accuracy` (calibration's `reward_ties`; README "Where the accuracy is lost").
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.constants import ACTIONS, HANDSHAKE, N_ACTIONS
from mdarqn_cli.protocol.stages.common import make_sim
from mdarqn_cli.seeding import episode_seed, rng_for

NAME = "testset"
FORMAT = 3
LOG = "testset.mcap"


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    return {"seed": cfg.seed, "env_sim": dict(cfg.env.sim), "test_steps": cfg.evaluate.test_steps,
            "episode_steps": cfg.collect.episode_steps, "reward": asdict(cfg.reward)}


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    return {}


def run(ctx) -> dict[str, Any]:
    from mdarqn_cli.constants import WAIT
    from mdarqn_cli.data.logs import InteractionLogWriter
    from mdarqn_cli.envs.sim.calibrate import tied_with_waiting

    cfg = ctx.cfg
    n, e = cfg.evaluate.test_steps, cfg.collect.episode_steps
    env = make_sim(cfg)
    env.ceiling_observer = True
    acceptable: list[list[int]] = []
    ceiling_best: list[int] = []
    tied: list[tuple[int, ...] | None] = []
    try:
        with InteractionLogWriter(ctx.work / LOG, {"campaign": ctx.run.root.name, "stage": NAME}) as w, \
                ctx.progress("test set", total=n) as bar:
            for ep, start in enumerate(range(0, n, e)):
                rng = rng_for(cfg.seed, 0, NAME, ep)
                obs, info = env.reset(seed=episode_seed(cfg.seed, 0, NAME, ep))
                for t in range(start, min(start + e, n)):
                    action = int(rng.integers(0, 4))
                    wait_only = list(info["oracle"]["acceptable"]) == [WAIT]
                    tied.append(tied_with_waiting(env) if wait_only else None)
                    nxt, reward, _, _, nxt_info = env.step(action)
                    acceptable.append(list(info["oracle"]["acceptable"]))
                    ceiling_best.append(int(info["ceiling"]["best"]))
                    w.write_step({"day": 0, "step": t, "episode": ep, "action": action, "greedy": False,
                                  "reward": float(reward), "epsilon": 1.0, "q_fused": None, "q": None,
                                  "attention_mark": None, "robot_pose": info.get("robot_pose"),
                                  "oracle": info["oracle"], "rewards": [float(r) for r in info["rewards"]],
                                  "handshake": (nxt_info.get("outcome") or {}).get("handshake"),
                                  "logged_only": False,
                                  "extra": {"reward_ties": list(tied[-1]) if wait_only else None}},
                                 obs["gray"], obs["depth"])
                    bar.advance(1)
                    obs, info = nxt, nxt_info
    finally:
        env.close()
    return {"steps": n, "handshake_acceptable": sum(HANDSHAKE in a for a in acceptable),
            **baselines(acceptable, ceiling_best, tied)}


def baselines(acceptable: list[list[int]], ceiling_best: list[int],
              tied: list[tuple[int, ...] | None] | None = None) -> dict[str, Any]:
    """Accuracy of each constant action and of the ceiling observer on the test steps (Table I's metrics), and
    with `tied` (per step the gestures tied with waiting, None where more than waiting is right) what of the
    ceiling the reward leaves to chance."""
    from mdarqn_cli.envs.sim.calibrate import reward_ties
    from mdarqn_cli.evaluation.metrics import table1_metrics

    constant = {ACTIONS[a]: sum(a in acc for acc in acceptable) / max(len(acceptable), 1) for a in range(N_ACTIONS)}
    c = table1_metrics(ceiling_best, acceptable)
    ceiling = {"accuracy": c["accuracy"], "tpr": c["tpr"], "fpr": c["fpr"]}
    if tied is not None:
        ceiling["reward_ties"] = reward_ties(acceptable, ceiling_best, tied)
    return {"constant": constant, "best_constant": max(constant.values()), "ceiling": ceiling}
