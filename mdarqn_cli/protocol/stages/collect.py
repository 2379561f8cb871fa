"""Stage `collect`: a day of interaction (paper V-D, DESIGN.md sections 4-5).

Epsilon-greedy over the fused Q-values of the network learned up to yesterday, with attention steering
(eq. 7-8) on greedy steps and stimulus steering otherwise; every step goes to the interaction log.

Exact resume: the day is cut into episodes of `collect.episode_steps` steps. Each episode resets the world
with a seed derived from (campaign seed, day, episode) and draws its actions from a generator derived the
same way, so an episode depends on nothing before it but the (fixed) network. An episode is the
checkpoint: the log is flushed and the count of finished episodes written; a resume rewrites the log up
to that count and goes on with the next episode.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.protocol.atomic import write_json
from mdarqn_cli.protocol.crashpoints import crash_point
from mdarqn_cli.protocol.stages.common import AGENT_STATE, agent_slice, load_agent, make_sim
from mdarqn_cli.seeding import int_seed_for, rng_for

NAME = "collect"
FORMAT = 1
LOG = "interactions.mcap"
CHECKPOINT = "checkpoint.json"


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    from dataclasses import asdict

    return {**agent_slice(cfg), "policy": asdict(cfg.policy), "reward": asdict(cfg.reward),
            "steering": asdict(cfg.steering), "env": asdict(cfg.env), "episode_steps": cfg.collect.episode_steps,
            "steps": cfg.steps_on(day), "global_step": cfg.steps_before(day)}


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    return {"learn": (day - 1, "learn")} if day > 1 else {}


def episodes(cfg: CampaignConfig, day: int) -> list[tuple[int, int]]:
    """[start, stop) step ranges of the day's episodes."""
    n, e = cfg.steps_on(day), cfg.collect.episode_steps
    return [(a, min(a + e, n)) for a in range(0, n, e)]


def run(ctx) -> dict[str, Any]:
    from mdarqn_cli.agent.policy import EpsilonSchedule
    from mdarqn_cli.data.logs import InteractionLogWriter

    cfg, day, work = ctx.cfg, ctx.day, ctx.work
    agent = load_agent(cfg, ctx.input("learn") / AGENT_STATE if day > 1 else None)
    schedule = EpsilonSchedule(cfg.policy.epsilon_start, cfg.policy.epsilon_end, cfg.policy.anneal_steps)
    eps_ranges = episodes(cfg, day)
    metadata = {"campaign": ctx.run.root.name, "day": str(day), "stage": NAME, "env": cfg.env.kind,
                "seed": str(cfg.seed)}
    ckpt_path, log_path = work / CHECKPOINT, work / LOG
    done_eps = json.loads(ckpt_path.read_text())["episodes"] if ckpt_path.exists() else 0
    if done_eps:
        writer = InteractionLogWriter.resume(log_path, eps_ranges[done_eps - 1][1], metadata)
    else:
        writer = InteractionLogWriter(log_path, metadata)
    env = _make_env(cfg, day)
    t0 = cfg.steps_before(day)
    try:
        with ctx.progress(f"day {day} collect", total=cfg.steps_on(day),
                          completed=eps_ranges[done_eps - 1][1] if done_eps else 0) as bar:
            for ep in range(done_eps, len(eps_ranges)):
                _episode(cfg, day, ep, eps_ranges[ep], env, agent, schedule, writer, t0, bar)
                writer.flush()
                crash_point(NAME, day)
                write_json(ckpt_path, {"episodes": ep + 1})
    finally:
        env.close()
    writer.close()
    ckpt_path.unlink()
    summary = summarize(log_path)
    write_json(work / "summary.json", summary)
    return {k: summary[k] for k in ("steps", "actions", "handshake_success", "handshake_failure",
                                     "greedy_share", "reward_sum")}


def _make_env(cfg: CampaignConfig, day: int):
    if cfg.env.kind == "sim":
        return make_sim(cfg)
    from mdarqn_cli.envs.recorded import RecordedEnv

    return RecordedEnv([Path(p) for p in cfg.env.logs], day=day)


def _episode(cfg, day, ep, span, env, agent, schedule, writer, t0, bar) -> None:
    from mdarqn_cli.protocol.interact import interact

    rng = rng_for(cfg.seed, day, NAME, ep)
    if cfg.env.kind == "sim":
        obs, info = env.reset(seed=int_seed_for(cfg.seed, day, NAME, 1_000_000 + ep))
    else:  # a recorded world is positioned, not seeded
        obs, info = env.reset(options={"start": span[0]})
    for rec in interact(cfg, env, agent, rng, range(*span), lambda t: schedule(t0 + t), obs, info):
        frames = rec.pop("_obs")
        writer.write_step({"day": day, "episode": ep, **rec}, frames.get("gray"), frames.get("depth"))
        bar.advance(1)
        crash_point(NAME, day)


def summarize(log_path: Path) -> dict[str, Any]:
    """Per-day figures: steps, action counts, handshake successes / failures, exploration share."""
    from mdarqn_cli.data.logs import InteractionLogReader

    recs = InteractionLogReader(log_path).records()
    counts = Counter(int(r["action"]) for r in recs)
    n = len(recs)
    return {
        "steps": n,
        "actions": [counts.get(a, 0) for a in range(4)],
        "handshake_success": sum(1 for r in recs if r.get("handshake") == "success"),
        "handshake_failure": sum(1 for r in recs if r.get("handshake") == "failure"),
        "greedy_share": round(sum(1 for r in recs if r["greedy"]) / n, 6) if n else 0.0,
        "reward_sum": round(float(np.sum([r["reward"] for r in recs])), 6),
        "epsilon_first": recs[0].get("epsilon") if n else None,
        "epsilon_last": recs[-1].get("epsilon") if n else None,
        "logged_only": any(r.get("logged_only") for r in recs),
    }
