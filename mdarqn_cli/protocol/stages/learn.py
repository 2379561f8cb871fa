"""Stage `learn`: a day of DQN updates per stream (DESIGN.md section 4), run by the agent's `LearningDay`.

The stage builds the replay memory from the days it covers (the `replay_capacity` most recent experiences
across days, with their augmentation plans), hands it and the day's agent to `agent.day.LearningDay`, and
owns the files: metrics.jsonl (one line per update: each stream's TD loss, mean max Q, the spread of Q
across states and across actions, attention entropy, per-layer update/weight ratios) and an in-stage
checkpoint every `learn.checkpoint_every` updates (`save_checkpoint`: the day's `state()` plus the length of
metrics.jsonl), so a resume continues bit-exactly. Its outputs: the agent's `state()` (`AGENT_STATE`) and
the online weights files. With `agent.fusion_weights: handshake_auc` (a named deviation) it then scores each
stream on the memory's handshakes (`agent.reliability`) and stores the fusion weights in the agent's state;
its metrics name each stream's AUC and weight.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.errors import DataError
from mdarqn_cli.protocol.atomic import read_tensors, write_tensors
from mdarqn_cli.protocol.checkpoint import safetensors_checkpoint
from mdarqn_cli.protocol.crashpoints import crash_point
from mdarqn_cli.protocol.stages.common import AGENT_STATE, agent_slice, load_agent, save_agent
from mdarqn_cli.seeding import rng_for

NAME = "learn"
FORMAT = 2
CHECKPOINT = "checkpoint.safetensors"
METRICS = "metrics.jsonl"
#: Decode the next minibatch in a thread during the update (same results either way; MDARQN_LEARN_PREFETCH=0
#: turns it off, e.g. to compare speeds).
PREFETCH = os.environ.get("MDARQN_LEARN_PREFETCH", "1") != "0"
#: Per-update figures of each stream written to metrics.jsonl.
LOGGED = ("td_loss", "mean_max_q", "q_state_spread", "q_action_spread", "attention_entropy", "lstm_saturation",
          "feature_scale", "update_ratio")


def memory_days(cfg: CampaignConfig, day: int) -> list[int]:
    """The days whose experiences can be in the replay memory on `day` (most recent `replay_capacity`)."""
    days, steps = [], 0
    for d in range(day, 0, -1):
        days.append(d)
        steps += cfg.steps_on(d)
        if steps >= cfg.learn.replay_capacity + 1:
            break
    return sorted(days)


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    learn = asdict(cfg.learn)
    if learn["optimizer"] == "rmsprop":  # the paper's: fingerprints from before the key existed still hold
        del learn["optimizer"]
    if learn["target_sync_every"] == 0:  # likewise the paper's once-a-day sync
        del learn["target_sync_every"]
    if learn["gesture_cost"] == 0:  # and the paper's reward
        del learn["gesture_cost"]
    if learn["n_step"] == 1:  # and the paper's one-step target
        del learn["n_step"]
    if learn["n_step_cut"] == "none":  # and n-step returns as they were before the key
        del learn["n_step_cut"]
    if learn["lr_schedule"] == "constant":  # and the paper's fixed learning rate
        del learn["lr_schedule"]
    return {**agent_slice(cfg), "learn": learn, "memory_days": memory_days(cfg, day)}


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    out: dict[str, tuple[int, str]] = {}
    for d in memory_days(cfg, day):
        out[f"collect_{d}"] = (d, "collect")
        out[f"augment_{d}"] = (d, "augment")
    if day > 1:
        out["update_target"] = (day - 1, "update_target")
    return out


def save_checkpoint(path: Path, day, metrics_len: int) -> None:
    """The in-stage checkpoint: the day's `state()` (the agent's `state()` under "agent.") plus the length of
    metrics.jsonl it covers, one safetensors file replaced atomically."""
    import torch

    write_tensors(path, {**day.state(), "progress.metrics_len": torch.tensor([metrics_len], dtype=torch.int64)})


def restore_checkpoint(path: Path, day) -> int:
    """Load the day's state from a checkpoint; returns the length of metrics.jsonl it covers."""
    t = read_tensors(path)
    try:
        day.load_state(t)
    except ValueError as e:
        raise DataError(f"{path}: {e}: this checkpoint is not this day's; delete {path.parent} to learn the "
                        f"day from its start") from None
    return int(t["progress.metrics_len"][0])


def build_memory(ctx):
    from mdarqn_cli.data.augment import AugmentationPlan
    from mdarqn_cli.data.replay import ReplayMemory
    from mdarqn_cli.protocol.stages.augment import PLAN
    from mdarqn_cli.protocol.stages.collect import LOG

    memory = ReplayMemory(capacity=ctx.cfg.learn.replay_capacity)
    for d in memory_days(ctx.cfg, ctx.day):
        memory.add_day(ctx.input(f"collect_{d}") / LOG, AugmentationPlan.load(ctx.input(f"augment_{d}") / PLAN))
    return memory


def _line(out: dict[str, Any], streams: list[str]) -> dict[str, Any]:
    return {"update": out["update"], **{m: {k: out[m][k] for k in LOGGED if k in out[m]} for m in streams}}


def run(ctx) -> dict[str, Any]:
    from mdarqn_cli.agent.day import LearningDay
    from mdarqn_cli.allocator import tune_allocator

    tune_allocator()
    cfg, work = ctx.cfg, ctx.work
    lc = cfg.learn
    streams = list(cfg.agent.streams)
    agent = load_agent(cfg, ctx.input("update_target") / AGENT_STATE if ctx.day > 1 else None)
    day = LearningDay(agent, build_memory(ctx), passes=lc.passes, mini_buffer=lc.mini_buffer,
                      minibatch=lc.minibatch, rng=rng_for(cfg.seed, ctx.day, NAME), depth_max_mm=cfg.depth_max_mm,
                      prefetch=PREFETCH, target_sync_every=lc.target_sync_every, n_step=lc.n_step,
                      n_step_cut=lc.n_step_cut, lr_schedule=lc.lr_schedule)
    ckpt, metrics_path = work / CHECKPOINT, work / METRICS
    if safetensors_checkpoint(ctx, ckpt, ("progress.updates", "progress.rng"), {"progress.metrics_len": metrics_path}):
        metrics_len = restore_checkpoint(ckpt, day)
        with open(metrics_path, "r+b") as f:
            f.truncate(metrics_len)
    else:
        metrics_path.write_bytes(b"")
    with open(metrics_path, "ab") as mf, ctx.progress(f"day {ctx.day} learn", total=day.total,
                                                      completed=day.updates) as bar:
        for out in day.run():
            mf.write((json.dumps(_line(out, streams), sort_keys=True) + "\n").encode())
            bar.advance(1)
            crash_point(NAME, ctx.day)
            if day.updates % lc.checkpoint_every == 0 and day.updates < day.total:
                mf.flush()
                os.fsync(mf.fileno())
                save_checkpoint(ckpt, day, mf.tell())
                crash_point(NAME, ctx.day)
    agent.close_day()  # under agent.average_days: the acting weights become the mean of the last day ends
    reliability = {}
    if cfg.agent.fusion_weights == "handshake_auc" and len(streams) > 1:
        from mdarqn_cli.agent.reliability import stream_reliability

        reliability = stream_reliability(agent, day.memory, cfg.depth_max_mm)
        agent.set_stream_weights({m: r["weight"] for m, r in reliability.items()})
    save_agent(agent, work)
    agent.save_weights(str(work / "online"))
    if cfg.agent.weight_average or cfg.agent.average_days:  # the weights the robot acts with
        agent.save_weights(str(work / "average"), which="average")
    if ckpt.exists():
        ckpt.unlink()
    ok, failed = day.memory.handshake_outcomes()
    return {**{f"{m}_fusion_{k}": r[k] for m, r in reliability.items() for k in ("auc", "weight")},
            "updates": day.total, "experiences": len(day.memory), "memory_experiences": day.memory.n_experiences,
            "memory_handshakes_ok": ok, "memory_handshakes_failed": failed,
            "draws_per_row": round(day.total * lc.minibatch / max(len(day.memory), 1), 3),
            "target_rows_evaluated": int(day.cache.known.sum()),
            **summarise([json.loads(x) for x in metrics_path.read_text().splitlines()], streams)}


def summarise(lines: list[dict[str, Any]], streams: list[str]) -> dict[str, float]:
    """Day means of each stream's logged figures (update ratios: per layer, then the median layer)."""
    out: dict[str, float] = {}
    for m in streams:
        for k in LOGGED:
            vals = [x[m][k] for x in lines if k in x[m]]
            if not vals:
                continue
            if k == "update_ratio":
                out[f"{m}_update_ratio_median_layer"] = round(float(np.median(
                    [np.mean([v[layer] for v in vals]) for layer in vals[0]])), 9)
            else:
                out[f"{m}_{k}"] = round(float(np.mean(vals)), 6)
    return out
