"""Collection throughput: simulated steps/s, policy included, with 1 and N worker processes (issue 6).

Each worker builds the paper config's simulator and agent (fresh day-1 weights, the campaign's precision),
runs one warm-up step, then `steps` timed steps of the real interaction loop (`protocol.interact`).
Throughput with N workers is all timed steps over the span from the first start to the last end.
Workers are spawned (FACTS.md: forked workers hang once the parent has a GL context). `passive` sets
OMP_WAIT_POLICY=PASSIVE in the workers, as the collect stage does for its workers: OpenMP threads that
spin while waiting compete with the software renderer's threads for the two cores.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from typing import Any


def _worker(steps: int, seed: int, threads: int, keep: bool, out) -> None:
    import numpy as np
    import torch

    torch.set_num_threads(threads)
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.interact import interact
    from mdarqn_cli.protocol.stages.common import build_agent, make_sim

    cfg = resolve(None, overrides=["precision=auto"])
    env, agent = make_sim(cfg), build_agent(cfg)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    loop = interact(cfg, env, agent, rng, range(steps + 1), lambda t: 0.5, obs, info)
    kept = [next(loop)]
    t0 = time.time()
    n = 0
    for rec in loop:
        n += 1
        if keep:
            kept.append(rec)
    t1 = time.time()
    env.close()
    out.put({"start": t0, "end": t1, "steps": n, "records": kept if keep else None})


def collect_rate(workers: int, steps: int, threads: int = 1, keep: bool = False,
                 passive: bool = False) -> dict[str, Any]:
    """Steps/s of `workers` spawned processes, each running `steps` timed steps; optionally the records."""
    ctx = mp.get_context("spawn")
    old = os.environ.get("OMP_WAIT_POLICY")
    if passive:
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    q = ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(steps, 1000 + w, threads, keep and w == 0, q))
             for w in range(workers)]
    try:
        for p in procs:
            p.start()
    finally:
        if old is None:
            os.environ.pop("OMP_WAIT_POLICY", None)
        else:
            os.environ["OMP_WAIT_POLICY"] = old
    results = [q.get() for _ in procs]
    for p in procs:
        p.join()
    span = max(r["end"] for r in results) - min(r["start"] for r in results)
    total = sum(r["steps"] for r in results)
    records = next((r["records"] for r in results if r["records"] is not None), None)
    return {"workers": workers, "steps": total, "seconds": span, "steps_per_s": total / span,
            "threads_per_worker": threads, "omp_passive": passive, "_records": records}
