"""Stage `learn`: a day of DQN updates per stream (DESIGN.md section 4; Mnih et al. 2015 as the authors ran it).

`passes` times, draw a mini buffer of `mini_buffer` samples uniformly from the replay memory (the
`replay_capacity` most recent experiences across days) and walk it in minibatches of `minibatch`:
10 x 2000 / 25 = 800 updates per stream per day at paper scale. Each stream learns from its own modality
with the same sampled experiences.

The bootstrap term max_a' Q_target,t(s', a') of a sampled experience is computed the first time that
experience is drawn and kept (`TargetCache`): the target network is fixed for the whole stage (it changes
only in update_target), so this is the same y as recomputing it every time, while a paper-scale day
(20,000 draws over about 7,500 memory rows) runs about a third of the target forward passes and decodes s'
only for those (issue 6). The cache is filled for a whole mini buffer when it is drawn.

In-stage checkpoint every `learn.checkpoint_every` updates: one safetensors file holding the agent (online,
target, optimizer), the update counter, the current mini buffer, the generator state, the target cache and
the length of metrics.jsonl, replaced atomically, so a resume continues bit-exactly.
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
from mdarqn_cli.protocol.checkpoint import safetensors_checkpoint
from mdarqn_cli.protocol.crashpoints import crash_point
from mdarqn_cli.protocol.stages.common import AGENT_STATE, agent_slice, load_agent
from mdarqn_cli.seeding import rng_for

NAME = "learn"
FORMAT = 1
CHECKPOINT = "checkpoint.safetensors"
METRICS = "metrics.jsonl"
#: Decode the next minibatch in a thread during the update (same results either way; MDARQN_LEARN_PREFETCH=0
#: turns it off, e.g. to compare speeds).
PREFETCH = os.environ.get("MDARQN_LEARN_PREFETCH", "1") != "0"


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
    return {**agent_slice(cfg), "learn": asdict(cfg.learn), "memory_days": memory_days(cfg, day)}


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    out: dict[str, tuple[int, str]] = {}
    for d in memory_days(cfg, day):
        out[f"collect_{d}"] = (d, "collect")
        out[f"augment_{d}"] = (d, "augment")
    if day > 1:
        out["update_target"] = (day - 1, "update_target")
    return out


class TargetCache:
    """max_a' Q_target,t(s', a') [T] per replay-memory row and stream, filled as rows are first sampled.

    Valid for one learn stage: the memory's rows and the target weights do not change within it.
    """

    def __init__(self, n_rows: int, streams: list[str]) -> None:
        self.known = np.zeros(int(n_rows), dtype=bool)
        self.values: dict[str, np.ndarray | None] = {m: None for m in streams}

    def missing(self, rows: np.ndarray) -> np.ndarray:
        """The distinct rows among `rows` with no values yet, ascending."""
        rows = np.unique(np.asarray(rows, dtype=np.int64))
        return rows[~self.known[rows]]

    def fill(self, rows: np.ndarray, stream: str, values: np.ndarray) -> None:
        if self.values[stream] is None:
            self.values[stream] = np.zeros((self.known.shape[0], values.shape[1]), dtype=np.float32)
        self.values[stream][rows] = values

    def mark(self, rows: np.ndarray) -> None:
        self.known[rows] = True

    def get(self, stream: str, rows: np.ndarray) -> np.ndarray:
        values = self.values[stream]
        if values is None or not self.known[rows].all():
            raise RuntimeError("target cache: rows without values")  # a programming error, never the user's
        return values[rows]

    def tensors(self) -> dict[str, Any]:
        import torch

        out = {"target.known": torch.from_numpy(self.known.astype(np.uint8))}
        out.update({f"target.{m}": torch.from_numpy(v) for m, v in self.values.items() if v is not None})
        return out

    def load(self, tensors: dict[str, Any]) -> None:
        """Restore `tensors()`; ValueError when they do not fit this memory (the checkpoint is not this day's)."""
        known = tensors.get("target.known")
        if known is None:  # a checkpoint from before the cache: start empty (the same y, computed again)
            return
        if tuple(known.shape) != self.known.shape:
            raise ValueError("target cache does not match the replay memory")
        self.known = known.numpy().astype(bool)
        for m in self.values:
            v = tensors.get(f"target.{m}")
            self.values[m] = None if v is None else v.numpy().copy()
            if self.known.any() and self.values[m] is None:
                raise ValueError(f"target cache holds no values for stream {m!r}")


def fill_targets(agent, memory, cache: TargetCache, rows: np.ndarray, streams: list[str], depth_max_mm: int,
                 batch: int = 25) -> int:
    """Compute max_a' Q_target(s') for the rows among `rows` the cache lacks: their s' decoded in memory
    order (neighbouring rows share the log's chunks) and run through each stream's target network in
    minibatches of `batch`. Returns how many rows were added."""
    import torch

    need = cache.missing(rows)  # ascending row ids: log by log, step by step
    for lo in range(0, need.size, batch):
        part = need[lo:lo + batch]
        nxt = memory.batch(part, tuple(streams), parts=("s_next",), depth_max_mm=depth_max_mm)
        for m in streams:
            cache.fill(part, m, agent.target_max_q(m, torch.from_numpy(nxt[f"s_next_{m}"])).cpu().numpy())
        cache.mark(part)
    return int(need.size)


def decode(memory, rows: np.ndarray, streams: list[str], depth_max_mm: int) -> dict[str, np.ndarray]:
    """s of every row as float32 network input, with a and r. Touches the memory only (prefetch thread)."""
    return memory.batch(rows, tuple(streams), parts=("s",), depth_max_mm=depth_max_mm)


def assemble(agent, cache: TargetCache, rows: np.ndarray, raw: dict[str, np.ndarray],
             streams: list[str]) -> dict[str, dict]:
    """The update's batch per stream: s, a, r and (when y bootstraps) the cached max_a' Q_target(s')."""
    import torch

    a, r = torch.from_numpy(raw["a"]), torch.from_numpy(raw["r"])
    out = {m: {"s": torch.from_numpy(raw[f"s_{m}"]), "a": a, "r": r} for m in streams}
    if agent.gamma > 0:
        for m in streams:
            out[m]["q_next_max"] = torch.from_numpy(cache.get(m, rows))
    return out


def minibatch(memory, agent, cache: TargetCache, rows: np.ndarray, streams: list[str],
              depth_max_mm: int) -> dict[str, dict]:
    """The update's batch for `rows` on its own: the cache first filled for them, then s decoded."""
    if agent.gamma > 0:
        fill_targets(agent, memory, cache, rows, streams, depth_max_mm)
    return assemble(agent, cache, rows, decode(memory, rows, streams, depth_max_mm), streams)


def updates_of_the_day(agent, memory, cache: TargetCache, rng: np.random.Generator, rows: np.ndarray,
                       updates: int, lc, streams: list[str], depth_max_mm: int, prefetch: bool = True):
    """The stage's update loop as a generator: yields (updates done, metrics, current mini buffer) after
    each update, from `updates` on, until lc.passes mini buffers of lc.mini_buffer rows are walked.

    At each pass's first update the mini buffer is drawn and the target cache filled for all its rows at
    once (full minibatches, s' decoded in memory order), so within the pass every update decodes only s.
    With `prefetch`, one thread decodes the next minibatch's s while the current update computes (numpy
    and zstd release the GIL). The results, and checkpoints, are those of the serial loop.
    """
    from concurrent.futures import ThreadPoolExecutor

    per_pass = max(1, lc.mini_buffer // lc.minibatch)
    total = lc.passes * per_pass
    pool = ThreadPoolExecutor(1, thread_name_prefix="learn-prefetch") if prefetch else None
    ahead = None
    try:
        while updates < total:
            k = updates % per_pass
            if k == 0:
                rows = memory.sample(lc.mini_buffer, rng)
            if agent.gamma > 0 and (k == 0 or not cache.known[rows].all()):  # (a resume inside a pass)
                fill_targets(agent, memory, cache, rows[:per_pass * lc.minibatch], streams, depth_max_mm,
                             lc.minibatch)
            mb_rows = rows[k * lc.minibatch:(k + 1) * lc.minibatch]
            raw = ahead.result() if ahead is not None else decode(memory, mb_rows, streams, depth_max_mm)
            ahead = None
            if pool is not None and k + 1 < per_pass and updates + 1 < total:
                ahead = pool.submit(decode, memory, rows[(k + 1) * lc.minibatch:(k + 2) * lc.minibatch], streams,
                                    depth_max_mm)
            out = agent.update(assemble(agent, cache, mb_rows, raw, streams))
            updates += 1
            yield updates, out, rows
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def _checkpoint(path: Path, agent, updates: int, rows: np.ndarray, rng: np.random.Generator,
                metrics_len: int, cache: TargetCache) -> None:
    import torch
    from safetensors.torch import save_file

    tensors = {f"agent.{k}": v.detach().contiguous().cpu() for k, v in agent.full_state().items()}
    rng_bytes = np.frombuffer(json.dumps(rng.bit_generator.state).encode(), dtype=np.uint8).copy()
    tensors.update({
        "progress.updates": torch.tensor([updates], dtype=torch.int64),
        "progress.rows": torch.from_numpy(rows.astype(np.int64)),
        "progress.rng": torch.from_numpy(rng_bytes),
        "progress.metrics_len": torch.tensor([metrics_len], dtype=torch.int64),
        **{f"progress.{k}": v for k, v in cache.tensors().items()},
    })
    tmp = path.with_name("." + path.name + ".tmp")
    save_file(tensors, str(tmp))
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _restore(path: Path, agent, cache: TargetCache) -> tuple[int, np.ndarray, np.random.Generator, int]:
    from safetensors.torch import load_file

    t = load_file(str(path))
    agent.load_full_state({k[len("agent."):]: v for k, v in t.items() if k.startswith("agent.")})
    try:
        cache.load({k[len("progress."):]: v for k, v in t.items() if k.startswith("progress.target.")})
    except ValueError as e:
        raise DataError(f"{path}: {e}: this checkpoint is not this day's; delete {path.parent} to learn the "
                        f"day from its start") from None
    bg = np.random.PCG64()
    bg.state = json.loads(bytes(t["progress.rng"].numpy()).decode())
    return (int(t["progress.updates"][0]), t["progress.rows"].numpy().copy(), np.random.Generator(bg),
            int(t["progress.metrics_len"][0]))


def build_memory(ctx):
    from mdarqn_cli.data.augment import AugmentationPlan
    from mdarqn_cli.data.replay import ReplayMemory
    from mdarqn_cli.protocol.stages.augment import PLAN
    from mdarqn_cli.protocol.stages.collect import LOG

    memory = ReplayMemory(capacity=ctx.cfg.learn.replay_capacity)
    for d in memory_days(ctx.cfg, ctx.day):
        memory.add_day(ctx.input(f"collect_{d}") / LOG, AugmentationPlan.load(ctx.input(f"augment_{d}") / PLAN))
    return memory


def run(ctx) -> dict[str, Any]:
    from mdarqn_cli.allocator import tune_allocator

    tune_allocator()
    cfg, work = ctx.cfg, ctx.work
    lc = cfg.learn
    streams = list(cfg.agent.streams)
    agent = load_agent(cfg, ctx.input("update_target") / AGENT_STATE if ctx.day > 1 else None)
    memory = build_memory(ctx)
    per_pass = max(1, lc.mini_buffer // lc.minibatch)
    total = lc.passes * per_pass
    ckpt, metrics_path = work / CHECKPOINT, work / METRICS
    cache = TargetCache(len(memory), streams)
    if safetensors_checkpoint(ctx, ckpt, ("progress.updates", "progress.rng"), {"progress.metrics_len": metrics_path}):
        updates, rows, rng, metrics_len = _restore(ckpt, agent, cache)
        with open(metrics_path, "r+b") as f:
            f.truncate(metrics_len)
    else:
        updates, rows, rng, metrics_len = 0, np.zeros(0, np.int64), rng_for(cfg.seed, ctx.day, NAME), 0
        metrics_path.write_bytes(b"")
    sums: dict[str, list[float]] = {m: [0.0, 0.0] for m in streams}
    with open(metrics_path, "ab") as mf, ctx.progress(f"day {ctx.day} learn", total=total,
                                                      completed=updates) as bar:
        loop = updates_of_the_day(agent, memory, cache, rng, rows, updates, lc, streams, cfg.depth_max_mm,
                                  prefetch=PREFETCH)
        for updates, out, rows in loop:  # noqa: B020 - the loop hands back the counter and buffer it advanced
            line = {"update": updates, **{m: {"td_loss": float(out[m]["td_loss"]),
                                              "mean_max_q": float(out[m]["mean_max_q"])} for m in streams}}
            mf.write((json.dumps(line, sort_keys=True) + "\n").encode())
            bar.advance(1)
            crash_point(NAME, ctx.day)
            if updates % lc.checkpoint_every == 0 and updates < total:
                mf.flush()
                os.fsync(mf.fileno())
                _checkpoint(ckpt, agent, updates, rows, rng, mf.tell(), cache)
                crash_point(NAME, ctx.day)
    from mdarqn_cli.protocol.stages.common import save_agent_state

    save_agent_state(agent, work / AGENT_STATE)
    agent.save_weights(str(work / "online"))
    if ckpt.exists():
        ckpt.unlink()
    for line in metrics_path.read_text().splitlines():
        rec = json.loads(line)
        for m in streams:
            sums[m][0] += rec[m]["td_loss"]
            sums[m][1] += rec[m]["mean_max_q"]
    return {"updates": total, "experiences": len(memory), "target_rows_evaluated": int(cache.known.sum()),
            **{f"{m}_td_loss": round(sums[m][0] / total, 6) for m in streams},
            **{f"{m}_mean_max_q": round(sums[m][1] / total, 6) for m in streams}}
