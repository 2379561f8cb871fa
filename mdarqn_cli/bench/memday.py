"""A learn day as the learn stage runs it, in a fresh process: wall time and peak resident memory (issue 6).

`python -m mdarqn_cli.bench.memday LOG UPDATES MINIBATCH [THREADS [PREFETCH]]` builds the paper config's two-stream
agent and a replay memory over LOG (capped at the paper's 3,750 experiences, both augmentation variants),
then runs UPDATES updates of both streams with the learn stage's own loop (`agent.day.LearningDay`): a mini buffer of
`learn.mini_buffer` rows drawn per pass, walked in minibatches, s decoded for every row, max_a' Q_target(s')
computed once per row (`TargetCache`), the next minibatch decoded in a thread unless PREFETCH is 0.
Prints {"peak_rss_mb", "seconds", "updates", ...} as JSON.

With a log of 3,751 steps and 800 updates of 25 this is a paper-scale learn day (`mdarqn bench --learn-day`);
the default bench runs a shortened one for its memory figure.
"""

from __future__ import annotations

import json
import resource
import sys
import time


def main(argv: list[str]) -> None:
    import numpy as np
    import torch

    from mdarqn_cli.agent.day import LearningDay
    from mdarqn_cli.allocator import tune_allocator
    from mdarqn_cli.config import resolve
    from mdarqn_cli.data.augment import make_plan
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.data.replay import ReplayMemory, experience_steps
    from mdarqn_cli.protocol.stages.common import build_agent, resolved_precision

    log, updates, mb = argv[0], int(argv[1]), int(argv[2])
    torch.set_num_threads(int(argv[3]) if len(argv) > 3 else torch.get_num_threads())
    prefetch = (argv[4] != "0") if len(argv) > 4 else True
    tuned = tune_allocator()
    cfg = resolve(None, overrides=["precision=auto"])
    agent = build_agent(cfg)
    with InteractionLogReader(log) as r:
        steps = experience_steps(r.records())
    rng = np.random.default_rng(0)
    memory = ReplayMemory(capacity=cfg.learn.replay_capacity)
    memory.add_day(log, make_plan(steps, True, rng))
    streams = list(cfg.agent.streams)
    per_pass = max(1, cfg.learn.mini_buffer // mb)
    day = LearningDay(agent, memory, passes=-(-updates // per_pass), mini_buffer=cfg.learn.mini_buffer,
                      minibatch=mb, rng=rng, depth_max_mm=cfg.depth_max_mm, prefetch=prefetch)
    cache = day.cache
    t0 = time.perf_counter()
    done = 0
    for out in day.run():
        done = out["update"]
        if done == updates:
            break
    sec = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"peak_rss_mb": peak_kb / 1024, "updates": done, "minibatch": mb, "streams": streams,
                      "seconds": sec, "seconds_per_update": sec / max(done, 1),
                      "experiences": int(memory.n_experiences), "memory_rows": len(memory),
                      "target_rows_evaluated": int(cache.known.sum()), "precision": resolved_precision(cfg),
                      "allocator_tuned": tuned, "prefetch": prefetch, "torch_threads": torch.get_num_threads()}))


if __name__ == "__main__":
    main(sys.argv[1:])
