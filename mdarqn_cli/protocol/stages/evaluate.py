"""Stage `evaluate`: the day's network on the held-out test set and in live trials (paper VI, Table I).

Accuracy, TPR and FPR of the greedy fused action and of each stream alone on the test set; the handshake
ratio of the greedy policy acting live (epsilon 0, attention steering) in held-out simulated scenes,
the same scenes every day so that days compare; a few Fig. 3-style attention overlays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.constants import HANDSHAKE
from mdarqn_cli.evaluation.metrics import handshake_ratio, table1_metrics
from mdarqn_cli.protocol.stages.common import AGENT_STATE, agent_slice, load_agent, make_sim
from mdarqn_cli.seeding import int_seed_for, rng_for

NAME = "evaluate"
FORMAT = 1


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    from dataclasses import asdict

    return {**agent_slice(cfg), "evaluate": asdict(cfg.evaluate), "env_sim": dict(cfg.env.sim),
            "steering": asdict(cfg.steering), "episode_steps": cfg.collect.episode_steps,
            "reward": asdict(cfg.reward)}


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    return {"learn": (day, "learn"), "testset": (0, "testset")}


def test_set_metrics(ctx, agent) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.evaluation.overlays import overlay_png
    from mdarqn_cli.protocol.stages.testset import LOG

    cfg = ctx.cfg
    reader = InteractionLogReader(ctx.input("testset") / LOG)
    n, bs = len(reader), cfg.evaluate.batch
    chosen: dict[str, list[int]] = {"fused": []}
    acceptable: list[list[int]] = []
    (ctx.work / "attention").mkdir(exist_ok=True)
    panels = []
    with ctx.progress(f"day {ctx.day} evaluate", total=n) as bar:
        for start in range(0, n, bs):
            steps = [reader.step(i) for i in range(start, min(start + bs, n))]
            obs = {m: np.stack([getattr(s, m) for s in steps]) for m in cfg.agent.streams}
            fused, per, att = agent.q_values(obs, depth_max_mm=cfg.depth_max_mm)
            fused = np.asarray(fused)
            chosen["fused"].extend(int(a) for a in fused.argmax(1))
            for m, q in per.items():
                chosen.setdefault(m, []).extend(int(a) for a in np.asarray(q).argmax(1))
            for i, s in enumerate(steps):
                acceptable.append(list(s.record["oracle"]["acceptable"]))
                idx = start + i
                if idx < cfg.evaluate.overlays:
                    a_map = None
                    if att:
                        a_map = np.asarray((att.get(cfg.steering.stream) or next(iter(att.values())))[i][-1])
                    name = f"attention/test_{idx:04d}.png"
                    gray = s.gray if s.gray is not None else (s.depth // 16).clip(0, 255).astype(np.uint8)
                    overlay_png(ctx.work / name, gray, a_map, fused[i], int(fused[i].argmax()),
                                s.record["oracle"]["best"], acceptable[-1])
                    panels.append({"file": name, "step": idx, "chosen": int(fused[i].argmax()),
                                   "oracle": s.record["oracle"]["best"], "q_fused": [float(v) for v in fused[i]]})
            bar.advance(len(steps))
    return {k: table1_metrics(v, acceptable) for k, v in chosen.items()}, panels


def live_trials(ctx, agent) -> dict[str, Any]:
    """The greedy policy acting in held-out scenes: successful handshakes / attempts."""
    from mdarqn_cli.protocol.interact import interact

    cfg = ctx.cfg
    n, e = cfg.evaluate.live_steps, cfg.collect.episode_steps
    env = make_sim(cfg)
    success = attempts = steps = 0
    counts = [0, 0, 0, 0]
    try:
        for ep, start in enumerate(range(0, n, e)):
            obs, info = env.reset(seed=int_seed_for(cfg.seed, 0, "live", 1_000_000 + ep))
            for rec in interact(cfg, env, agent, rng_for(cfg.seed, 0, "live", ep), range(start, min(start + e, n)),
                                lambda t: 0.0, obs, info):
                steps += 1
                counts[rec["action"]] += 1
                if rec["action"] == HANDSHAKE:
                    attempts += 1
                    success += rec["handshake"] == "success"
    finally:
        env.close()
    return {"steps": steps, "actions": counts, "handshake_attempts": attempts, "handshake_success": success,
            "handshake_ratio": handshake_ratio(success, attempts)}


def run(ctx) -> dict[str, Any]:
    from mdarqn_cli.protocol.atomic import write_json

    agent = load_agent(ctx.cfg, ctx.input("learn") / AGENT_STATE)
    test, panels = test_set_metrics(ctx, agent)
    live = live_trials(ctx, agent)
    metrics = {"day": ctx.day, "test": test, "live": live, "overlays": panels}
    write_json(ctx.work / "metrics.json", metrics)
    f = test["fused"]
    return {"accuracy": f["accuracy"], "tpr": f["tpr"], "fpr": f["fpr"], "handshake_ratio": live["handshake_ratio"]}
