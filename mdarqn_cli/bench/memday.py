"""Peak resident memory of a learn day, measured in a fresh process (issue 6).

`python -m mdarqn_cli.bench.memday LOG UPDATES MINIBATCH` builds the paper config's two-stream agent and a
replay memory over LOG, runs UPDATES updates of both streams on minibatches sampled as the learn stage
does, and prints {"peak_rss_mb", "updates", ...} as JSON. A shortened day (fewer updates, one log) reaches
the same steady state: the memory holds an index and a bounded frame cache, not the frames.
"""

from __future__ import annotations

import json
import resource
import sys
import time


def main(argv: list[str]) -> None:
    import numpy as np
    import torch

    from mdarqn_cli.config import resolve
    from mdarqn_cli.data.augment import make_plan
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.data.replay import ReplayMemory, experience_steps
    from mdarqn_cli.protocol.stages.common import build_agent
    from mdarqn_cli.protocol.stages.learn import to_stream_batches

    log, updates, mb = argv[0], int(argv[1]), int(argv[2])
    torch.set_num_threads(int(argv[3]) if len(argv) > 3 else torch.get_num_threads())
    cfg = resolve(None, overrides=["precision=auto"])
    agent = build_agent(cfg)
    with InteractionLogReader(log) as r:
        steps = experience_steps(r.records())
    rng = np.random.default_rng(0)
    memory = ReplayMemory(capacity=cfg.learn.replay_capacity)
    memory.add_day(log, make_plan(steps, True, rng))
    streams = list(cfg.agent.streams)
    t0 = time.perf_counter()
    for _ in range(updates):
        rows = memory.sample(mb, rng)
        agent.update(to_stream_batches(memory.batch(rows, tuple(streams)), streams, cfg.depth_max_mm))
    sec = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"peak_rss_mb": peak_kb / 1024, "updates": updates, "minibatch": mb,
                      "streams": streams, "seconds": sec, "experiences": int(len(steps))}))


if __name__ == "__main__":
    main(sys.argv[1:])
