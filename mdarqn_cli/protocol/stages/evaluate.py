"""Stage `evaluate`: the day's network on the held-out test set and in live trials (paper VI, Table I).

Accuracy, TPR and FPR of the greedy fused action and of each stream alone on the test set, with how well each
one's handshake values rank the handshake-acceptable steps (`handshake_ranking`: AUC and median margins), whether
its look and wave values lead waiting's where a gesture is right (`gesture_ranking`), and its
accuracy on each kind of label (`per_label`: which labels hold the accuracy down) and its wrong choices that
the reward cannot tell from waiting (`reward_ties`, where the test set recorded them); the handshake
ratio of the greedy policy acting live (epsilon 0, attention steering) in held-out simulated scenes,
the same scenes every day so that days compare; a few Fig. 3-style attention overlays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.constants import HANDSHAKE
from mdarqn_cli.evaluation.metrics import (
    gesture_ranking,
    handshake_ranking,
    handshake_ratio,
    per_label,
    table1_metrics,
    tied_choices,
)
from mdarqn_cli.protocol.stages.common import (
    AGENT_STATE,
    agent_slice,
    load_agent,
    make_sim,
    steering_maps,
    steering_slice,
)
from mdarqn_cli.seeding import episode_seed, rng_for

NAME = "evaluate"
FORMAT = 1


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    from dataclasses import asdict

    return {**agent_slice(cfg), "evaluate": asdict(cfg.evaluate), "env_sim": dict(cfg.env.sim),
            "steering": steering_slice(cfg), "episode_steps": cfg.collect.episode_steps,
            "reward": asdict(cfg.reward)}


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    return {"learn": (day, "learn"), "testset": (0, "testset")}


def test_set_metrics(ctx, agent) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Greedy decisions on every test step; Table I metrics per stream and fused; overlay panels of the
    first correct and the first wrong decisions (half each where both exist, Fig. 3 and 4)."""
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.errors import DataError
    from mdarqn_cli.protocol.stages.testset import LOG

    cfg = ctx.cfg
    reader = InteractionLogReader(ctx.input("testset") / LOG)
    n, bs = len(reader), cfg.evaluate.batch
    q_by: dict[str, list[np.ndarray]] = {"fused": []}
    att_last = []
    with ctx.progress(f"day {ctx.day} evaluate", total=n) as bar:
        for start in range(0, n, bs):
            idx = range(start, min(start + bs, n))
            obs = {m: np.stack([reader.frames(i, m) for i in idx]) for m in cfg.agent.streams}
            fused, per, att = agent.q_values(obs, depth_max_mm=cfg.depth_max_mm)
            fused = np.asarray(fused)
            q_by["fused"].append(fused)
            for m, q in per.items():
                q_by.setdefault(m, []).append(np.asarray(q))
            a = steering_maps(att, cfg.steering.stream)
            if a is not None:
                att_last.extend(np.asarray(a)[:, -1])
            bar.advance(len(idx))
    records = reader.records()
    acceptable = [list(r["oracle"]["acceptable"]) for r in records]
    best = [int(r["oracle"]["best"]) for r in records]
    q_all = {k: np.concatenate(qs) if qs else np.zeros((0, 4)) for k, qs in q_by.items()}
    chosen = {k: [int(a) for a in q.argmax(1)] for k, q in q_all.items()}
    metrics = {k: {**table1_metrics(chosen[k], acceptable), "handshake_ranking": handshake_ranking(q, acceptable),
                   "gesture_ranking": gesture_ranking(q, acceptable),
                   "per_label": per_label(chosen[k], acceptable, best)} for k, q in q_all.items()}
    if all("reward_ties" in (r.get("extra") or {}) for r in records):  # test sets made before FORMAT 3 lack them
        ties = [r["extra"]["reward_ties"] for r in records]
        for t in ties:
            if t is not None and not (isinstance(t, list) and t[:1] == [0] and set(t) <= {0, 1, 2}):
                raise DataError(f"{ctx.input('testset') / LOG}: a step's extra.reward_ties is {t!r}, not wait "
                                "followed by look and/or wave")
        for k in metrics:
            metrics[k]["reward_ties"] = tied_choices(chosen[k], acceptable, ties)
    q = q_all["fused"]
    panels = _overlays(ctx, reader, records, chosen["fused"], acceptable, q, att_last)
    return metrics, panels


def _overlays(ctx, reader, records, chosen, acceptable, q, att_last) -> list[dict[str, Any]]:
    from mdarqn_cli.evaluation.overlays import overlay_png

    k = ctx.cfg.evaluate.overlays
    correct = [i for i, c in enumerate(chosen) if c in acceptable[i]]
    wrong = [i for i, c in enumerate(chosen) if c not in acceptable[i]]
    take_wrong = wrong[:max(k // 2, k - len(correct))]
    pick = sorted(correct[:k - len(take_wrong)] + take_wrong)
    if not pick:
        return []
    (ctx.work / "attention").mkdir(exist_ok=True)
    panels = []
    for i in pick:
        gray = reader.frames(i, "gray")
        if gray is None:
            depth = reader.frames(i, "depth")
            gray = (np.minimum(depth, ctx.cfg.depth_max_mm) * (255.0 / ctx.cfg.depth_max_mm)).astype(np.uint8)
        name = f"attention/test_{i:04d}.png"
        best = records[i]["oracle"]["best"]
        overlay_png(ctx.work / name, gray, att_last[i] if att_last else None, q[i], chosen[i], best, acceptable[i])
        panels.append({"file": name, "step": i, "chosen": chosen[i], "oracle": best, "acceptable": acceptable[i],
                       "correct": chosen[i] in acceptable[i], "q_fused": [float(v) for v in q[i]]})
    return panels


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
            obs, info = env.reset(seed=episode_seed(cfg.seed, 0, "live", ep))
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
