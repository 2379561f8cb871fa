"""Interaction-log and replay throughput (issue 6): MCAP write and read MB/s, replay samples/s.

The log is written from real simulated steps (the frames the collection benchmark rendered), repeated
with fresh step numbers up to the requested length, so compression sees real images. MB/s counts the
raw frame bytes (uint8 grey + uint16 depth) moved per second; the file size is reported beside it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np


def write_log(path: Path, records: list[dict], n_steps: int, episode_steps: int = 50) -> dict[str, Any]:
    """Write n_steps steps cycling through `records` (each with its "_obs"); returns MB/s figures."""
    from mdarqn_cli.data.logs import InteractionLogWriter

    raw = 0
    t0 = time.perf_counter()
    with InteractionLogWriter(path, {"campaign": "bench", "day": "1"}) as w:
        for i in range(n_steps):
            src = dict(records[i % len(records)])
            frames = src.pop("_obs")
            w.write_step({**src, "day": 1, "step": i, "episode": i // episode_steps},
                         frames.get("gray"), frames.get("depth"))
            raw += frames["gray"].nbytes + frames["depth"].nbytes
    sec = time.perf_counter() - t0
    size = path.stat().st_size
    return {"steps": n_steps, "raw_mb": raw / 1e6, "file_mb": size / 1e6, "seconds": sec,
            "mb_per_s": raw / 1e6 / sec, "steps_per_s": n_steps / sec}


def read_log(path: Path) -> dict[str, Any]:
    """Open the log and decode every frame of every step, in order."""
    from mdarqn_cli.data.logs import InteractionLogReader

    t0 = time.perf_counter()
    raw = 0
    with InteractionLogReader(path) as r:
        for i in range(len(r)):
            for m in ("gray", "depth"):
                f = r.frames(i, m)
                raw += 0 if f is None else f.nbytes
        n = len(r)
    sec = time.perf_counter() - t0
    return {"steps": n, "seconds": sec, "mb_per_s": raw / 1e6 / sec, "steps_per_s": n / sec}


def replay_rate(path: Path, samples: int, minibatch: int, depth_max_mm: int = 4000) -> dict[str, Any]:
    """Rows/s of the learn stage's input path (uniform rows, frames decoded, cut, scaled to float32):
    s and s' together (`samples_per_s`), s alone (what every update decodes) and s' alone (what the stage
    decodes once per row, for its target cache)."""
    from mdarqn_cli.data.augment import make_plan
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.data.replay import ReplayMemory, experience_steps

    with InteractionLogReader(path) as r:
        steps = experience_steps(r.records())
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {"samples": samples, "minibatch": minibatch, "experiences": int(len(steps))}
    for key, parts in (("samples_per_s", ("s", "s_next")), ("s_rows_per_s", ("s",)),
                       ("s_next_rows_per_s", ("s_next",))):
        memory = ReplayMemory()  # a fresh memory (cold caches) for each figure
        memory.add_day(path, make_plan(steps, True, rng))
        rows = memory.sample(samples, rng)
        t0 = time.perf_counter()
        for lo in range(0, samples, minibatch):
            memory.batch(rows[lo:lo + minibatch], ("gray", "depth"), parts=parts, depth_max_mm=depth_max_mm)
        sec = time.perf_counter() - t0
        memory.close()
        out[key] = samples / sec
        if key == "samples_per_s":
            out["seconds"] = sec
    return out
