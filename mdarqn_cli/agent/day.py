"""A day of learning (paper V-D; DESIGN.md section 4; Mnih et al. 2015 as the authors ran it): `LearningDay`.

`passes` times, draw a mini buffer of `mini_buffer` samples uniformly from the replay memory and walk it
in minibatches of `minibatch`: 10 x 2000 / 25 = 800 updates per stream per day at paper scale. Each
stream learns from its own modality with the same sampled experiences. Each update is eq. 1:

    y_t = r + gamma * max_a' Q_target,t(s', a')           (at each LSTM step t; `loss_steps`)
    L   = sum over batch and t of Huber(Q_t(s, a) - y_t)   (TD error clipped to [-1, 1])

(`StreamLearner.update`). The bootstrap term max_a' Q_target,t(s', a') of an experience is computed the first
time it is drawn and kept (`TargetCache`): the target network is fixed between copies (in the paper's
protocol the whole day: it changes only in update_target), so this is the same y as recomputing it every
time, while a paper-scale day (20,000 draws over about 7,500 memory rows) runs about a third of the target
forward passes and decodes s' only for those (issue 6). The cache is filled for a whole mini buffer when it
is drawn; one thread decodes the next minibatch's s while the current update computes.

`target_sync_every` N > 0 is a named deviation from the paper's protocol (issue 11): every N updates the
online network is also copied into the target within the day (as the authors' offline learning code did
every 2,400 updates), and the cache starts again, filled for the rest of the current mini buffer. With
the paper's once-a-day copy a day's targets bootstrap from yesterday's network, so the Q-values can only
look one step further ahead per day (fitted Q iteration with one iteration a day); with N they look
`total / N` steps further.

`n_step` n > 1 is a named deviation (issue 11): y is an n-step return (`learner.n_step_return`): the rewards of
the experience's next m <= n logged steps, discounted, plus gamma^m max_a' Q_target(s_{i+m}); the cache holds the
bootstrap values of s_{i+m}, one per row as before. With `n_step_cut` "exploratory" (a named deviation) m also
stops before the first later step whose logged action was exploratory (`ReplayMemory.n_step`).

`lr_schedule` "cosine" is a named deviation (issue 11): update k of the day's K runs at lr * `lr_scale(k, K)`,
half a cosine from 1 to nearly 0, restarting each day (SGDR's warm restarts, Loshchilov and Hutter 2017), so the
day's greedy policy is that of a settled network rather than of wherever the last updates at the full rate left it.
The factor is a function of the update count alone, so a resume needs no more state.

`state()` / `load_state()` hold everything a bit-exact resume needs: the agent's own `state()` (online,
target, optimizer) beside the day's update counter, current mini buffer, generator and target cache.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch

from mdarqn_cli.constants import LR_SCHEDULES, N_STEP_CUTS


def lr_scale(k: int, total: int, schedule: str = "constant") -> float:
    """The factor on the learning rate of update k (0-based) of a day's `total`: 1 for "constant"; for
    "cosine" (1 + cos(pi k / total)) / 2, 1 at k = 0 and (1 + cos(pi (total - 1) / total)) / 2 > 0 at the last."""
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {schedule!r}")
    if schedule == "constant":
        return 1.0
    if not 0 <= k < total:
        raise ValueError(f"lr_scale: update {k} outside the day's {total}")
    return 0.5 * (1.0 + math.cos(math.pi * k / total))


class TargetCache:
    """max_a' Q_target,t(s', a') [T] per replay-memory row and stream, filled as rows are first sampled.

    Valid for one day: the memory's rows and the target weights do not change within it.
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

    def tensors(self) -> dict[str, torch.Tensor]:
        out = {"target.known": torch.from_numpy(self.known.astype(np.uint8))}
        out.update({f"target.{m}": torch.from_numpy(v) for m, v in self.values.items() if v is not None})
        return out

    def load(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore `tensors()`; ValueError when they do not fit this memory (the state is not this day's)."""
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
                 batch: int = 25, n_step: int = 1, n_step_cut: str = "none") -> int:
    """Compute max_a' Q_target(s') for the rows among `rows` the cache lacks: their s' decoded in memory
    order (neighbouring rows share the log's chunks) and run through each stream's target network in
    minibatches of `batch`. Returns how many rows were added."""
    need = cache.missing(rows)  # ascending row ids: log by log, step by step
    for lo in range(0, need.size, batch):
        part = need[lo:lo + batch]
        nxt = memory.batch(part, tuple(streams), parts=("s_next",), depth_max_mm=depth_max_mm, n_step=n_step,
                           n_step_cut=n_step_cut)
        for m in streams:
            cache.fill(part, m, agent.target_max_q(m, torch.from_numpy(nxt[f"s_next_{m}"])).cpu().numpy())
        cache.mark(part)
    return int(need.size)


def decode(memory, rows: np.ndarray, streams: list[str], depth_max_mm: int, n_step: int = 1,
           n_step_cut: str = "none") -> dict[str, np.ndarray]:
    """s of every row as float32 network input, with a and r (and, for n > 1, the next n steps' rewards and
    actions). Touches the memory only (prefetch thread)."""
    return memory.batch(rows, tuple(streams), parts=("s",), depth_max_mm=depth_max_mm, n_step=n_step,
                        n_step_cut=n_step_cut)


def assemble(agent, cache: TargetCache, rows: np.ndarray, raw: dict[str, np.ndarray],
             streams: list[str]) -> dict[str, dict]:
    """The update's batch per stream: s, a, r and (when y bootstraps) the cached max_a' Q_target(s')."""
    a, r = torch.from_numpy(raw["a"]), torch.from_numpy(raw["r"])
    out = {m: {"s": torch.from_numpy(raw[f"s_{m}"]), "a": a, "r": r} for m in streams}
    if "r_seq" in raw:
        seq = {k: torch.from_numpy(raw[k]) for k in ("r_seq", "a_seq", "n_steps")}
        for m in streams:
            out[m].update(seq)
    if agent.gamma > 0:
        for m in streams:
            out[m]["q_next_max"] = torch.from_numpy(cache.get(m, rows))
    return out


def minibatch(memory, agent, cache: TargetCache, rows: np.ndarray, streams: list[str],
              depth_max_mm: int, n_step: int = 1, n_step_cut: str = "none") -> dict[str, dict]:
    """The update's batch for `rows` on its own: the cache first filled for them, then s decoded."""
    if agent.gamma > 0:
        fill_targets(agent, memory, cache, rows, streams, depth_max_mm, n_step=n_step, n_step_cut=n_step_cut)
    return assemble(agent, cache, rows, decode(memory, rows, streams, depth_max_mm, n_step, n_step_cut), streams)


class LearningDay:
    """One day's learn phase of `agent` over `memory` (the module docstring), resumable at any update.

    `run()` yields, after each update, the update count and each stream's metrics (`StreamLearner.update`).
    """

    def __init__(self, agent, memory, *, passes: int, mini_buffer: int, minibatch: int,
                 rng: np.random.Generator, depth_max_mm: int, prefetch: bool = True,
                 target_sync_every: int = 0, n_step: int = 1, n_step_cut: str = "none",
                 lr_schedule: str = "constant") -> None:
        if target_sync_every < 0:
            raise ValueError(f"target_sync_every must be >= 0, got {target_sync_every}")
        if n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {n_step}")
        if n_step_cut not in N_STEP_CUTS:
            raise ValueError(f"n_step_cut must be one of {N_STEP_CUTS}, got {n_step_cut!r}")
        if lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {lr_schedule!r}")
        self.n_step, self.n_step_cut, self.lr_schedule = int(n_step), n_step_cut, lr_schedule
        self.agent, self.memory = agent, memory
        self.streams = list(agent.streams)
        self.mini_buffer, self.batch, self.depth_max_mm = mini_buffer, minibatch, depth_max_mm
        self.per_pass = max(1, mini_buffer // minibatch)
        self.total = passes * self.per_pass
        self.updates = 0
        self.rows = np.zeros(0, np.int64)
        self.rng = rng
        self.cache = TargetCache(len(memory), self.streams)
        self.prefetch = prefetch
        self.target_sync_every = int(target_sync_every)

    def due_for_sync(self) -> bool:
        """Whether the target is copied before the next update: after every `target_sync_every`-th update
        (never before the first; the day's start is the update_target stage's copy)."""
        n = self.target_sync_every
        return n > 0 and 0 < self.updates < self.total and self.updates % n == 0

    def run(self) -> Iterator[dict[str, Any]]:
        """Update until the day's `total` updates are done, from wherever the day stands.

        At each pass's first update the mini buffer is drawn and the target cache filled for all its rows
        at once (full minibatches, s' decoded in memory order), so within the pass every update decodes only
        s. With `prefetch`, one thread decodes the next minibatch's s while the current update computes
        (numpy and zstd release the GIL); the results are those of the serial loop.
        """
        from concurrent.futures import ThreadPoolExecutor

        agent, memory, cache, streams, b = self.agent, self.memory, self.cache, self.streams, self.batch
        pool = ThreadPoolExecutor(1, thread_name_prefix="learn-prefetch") if self.prefetch else None
        ahead = None
        try:
            while self.updates < self.total:
                k = self.updates % self.per_pass
                if k == 0:
                    self.rows = memory.sample(self.mini_buffer, self.rng)
                rows = self.rows
                fill_from = 0
                if self.due_for_sync():
                    # Idempotent at a given update count (the copy of the same online weights), so a resume
                    # from the checkpoint written just before it repeats it exactly.
                    agent.sync_target()
                    cache = self.cache = TargetCache(len(memory), streams)
                    fill_from = k * b
                if agent.gamma > 0 and (k == 0 or not cache.known[rows[fill_from:self.per_pass * b]].all()):
                    # a new mini buffer, a resume inside a pass, or a copied target
                    fill_targets(agent, memory, cache, rows[fill_from:self.per_pass * b], streams,
                                 self.depth_max_mm, b, n_step=self.n_step, n_step_cut=self.n_step_cut)
                mb_rows = rows[k * b:(k + 1) * b]
                raw = (ahead.result() if ahead is not None
                       else decode(memory, mb_rows, streams, self.depth_max_mm, self.n_step, self.n_step_cut))
                ahead = None
                if pool is not None and k + 1 < self.per_pass and self.updates + 1 < self.total:
                    ahead = pool.submit(decode, memory, rows[(k + 1) * b:(k + 2) * b], streams, self.depth_max_mm,
                                        self.n_step, self.n_step_cut)
                agent.set_lr_scale(lr_scale(self.updates, self.total, self.lr_schedule))  # 1 at the paper's rate
                out = agent.update(assemble(agent, cache, mb_rows, raw, streams))
                self.updates += 1
                yield {"update": self.updates, **out}
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)

    def state(self) -> dict[str, torch.Tensor]:
        """Everything a bit-exact resume needs, as flat tensors (safetensors-ready): the agent's `state()`
        under "agent.", the day's progress (updates, mini buffer, generator, target cache) under "progress."."""
        tensors = {f"agent.{k}": v for k, v in self.agent.state().items()}
        rng_bytes = np.frombuffer(json.dumps(self.rng.bit_generator.state).encode(), dtype=np.uint8).copy()
        tensors.update({
            "progress.updates": torch.tensor([self.updates], dtype=torch.int64),
            "progress.rows": torch.from_numpy(self.rows.astype(np.int64)),
            "progress.rng": torch.from_numpy(rng_bytes),
            **{f"progress.{k}": v for k, v in self.cache.tensors().items()},
        })
        return tensors

    def load_state(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore `state()`; ValueError when it does not belong to this day (another memory, other streams)."""
        self.agent.load_state({k[len("agent."):]: v for k, v in tensors.items() if k.startswith("agent.")})
        self.cache.load({k[len("progress."):]: v for k, v in tensors.items() if k.startswith("progress.target.")})
        bg = np.random.PCG64()
        bg.state = json.loads(bytes(tensors["progress.rng"].numpy()).decode())
        self.rng = np.random.Generator(bg)
        self.updates = int(tensors["progress.updates"][0])
        self.rows = tensors["progress.rows"].numpy().copy()
        if not 0 <= self.updates <= self.total:
            raise ValueError(f"{self.updates} updates done, but the day has {self.total}")
