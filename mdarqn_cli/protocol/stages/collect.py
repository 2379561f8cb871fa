"""Stage `collect`: a day of interaction (paper V-D, DESIGN.md sections 4-5).

Epsilon-greedy over the fused Q-values of the network learned up to yesterday, with attention steering
(eq. 7-8) on greedy steps and stimulus steering otherwise; every step goes to the interaction log.

Exact resume: the day is cut into episodes of `collect.episode_steps` steps. Each episode resets the world
with a seed derived from (campaign seed, day, episode) and draws its actions from a generator derived the
same way, so an episode depends on nothing before it but the (fixed) network. An episode is the
checkpoint: the log is flushed and the count of finished episodes written; a resume rewrites the log up
to that count and goes on with the next episode.

Worker processes (`collect.workers` > 1): since episodes are independent, spawned workers (FACTS.md: a
fork after a GL context hangs) each build the environment and the agent from the frozen config and
yesterday's state file and run whole episodes; the parent writes them to the log in episode order with
the same checkpoint per episode, so the log is byte-identical for any worker count.

The policy runs on one torch thread (`COLLECT_THREADS`) in every path, restored afterwards: fp32 results
depend on the thread count in the last bits, so serial and worker runs must agree on it, and one thread
per worker process is what fills the cores. (`mdarqn bench` on this 2-core machine: 2 workers x 1 thread
37.8 steps/s; 1 process 17.1 with 2 threads, 9.9 with 1 when the machine is quiet, but 2.3 against 24
with other jobs running, where a spinning second OpenMP thread fights the software renderer.)
"""

from __future__ import annotations

import os
from collections import Counter, deque
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.constants import HANDSHAKE
from mdarqn_cli.errors import StageFailed
from mdarqn_cli.protocol.atomic import write_json
from mdarqn_cli.protocol.checkpoint import collect_resume_point
from mdarqn_cli.protocol.crashpoints import crash_point
from mdarqn_cli.protocol.stages.common import AGENT_STATE, agent_slice, load_agent, make_sim, steering_slice
from mdarqn_cli.seeding import episode_seed, rng_for

NAME = "collect"
COLLECT_THREADS = 1
FORMAT = 1
LOG = "interactions.mcap"
CHECKPOINT = "checkpoint.json"


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    from dataclasses import asdict

    policy = asdict(cfg.policy)
    if policy["exploration"] == "uniform":  # the paper's: fingerprints from before the key existed still hold
        del policy["exploration"]
    return {**agent_slice(cfg), "policy": policy, "reward": asdict(cfg.reward), "steering": steering_slice(cfg),
            "env": asdict(cfg.env), "episode_steps": cfg.collect.episode_steps,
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
    done_eps = collect_resume_point(ctx, ckpt_path, log_path, [stop for _, stop in eps_ranges])
    if done_eps:
        writer = InteractionLogWriter.resume(log_path, eps_ranges[done_eps - 1][1], metadata)
    else:
        writer = InteractionLogWriter(log_path, metadata)
    t0 = cfg.steps_before(day)
    with _torch_threads(COLLECT_THREADS), ctx.progress(f"day {day} collect", total=cfg.steps_on(day),
                      completed=eps_ranges[done_eps - 1][1] if done_eps else 0) as bar:
        if cfg.collect.workers > 1 and len(eps_ranges) - done_eps > 1:
            state = ctx.input("learn") / AGENT_STATE if day > 1 else None
            episodes_out = _parallel_episodes(cfg, day, state, eps_ranges, done_eps)
        else:
            episodes_out = _serial_episodes(cfg, day, agent, schedule, eps_ranges, done_eps, t0)
        for ep, steps in episodes_out:
            for rec, gray, depth in steps:
                writer.write_step(rec, gray, depth)
                bar.advance(1)
                crash_point(NAME, day)
            writer.flush()
            crash_point(NAME, day)
            write_json(ckpt_path, {"episodes": ep + 1})
    writer.close()
    ckpt_path.unlink()
    summary = summarize(log_path)
    write_json(work / "summary.json", summary)
    return {k: summary[k] for k in ("steps", "actions", "handshake_success", "handshake_failure",
                                     "greedy_share", "reward_sum", "hands_in_view")}


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _make_env(cfg: CampaignConfig, day: int):
    if cfg.env.kind == "sim":
        return make_sim(cfg)
    from mdarqn_cli.envs.recorded import RecordedEnv

    return RecordedEnv([Path(p) for p in cfg.env.logs], day=day)


def _episode(cfg, day, ep, span, env, agent, schedule, t0) -> Iterator[tuple[dict, Any, Any]]:
    """(record, gray frames, depth frames) for each step of episode `ep` (its own seeds: see the module)."""
    from mdarqn_cli.protocol.interact import interact

    rng = rng_for(cfg.seed, day, NAME, ep)
    if cfg.env.kind == "sim":
        obs, info = env.reset(seed=episode_seed(cfg.seed, day, NAME, ep))
    else:  # a recorded world is positioned, not seeded
        obs, info = env.reset(options={"start": span[0]})
    for rec in interact(cfg, env, agent, rng, range(*span), lambda t: schedule(t0 + t), obs, info, day=day):
        frames = rec.pop("_obs")
        yield {"day": day, "episode": ep, **rec}, frames.get("gray"), frames.get("depth")


def _serial_episodes(cfg, day, agent, schedule, eps_ranges, done_eps, t0):
    """Episodes in this process, streamed step by step (a crash point fires after every step)."""
    env = _make_env(cfg, day)
    try:
        for ep in range(done_eps, len(eps_ranges)):
            yield ep, _episode(cfg, day, ep, eps_ranges[ep], env, agent, schedule, t0)
    finally:
        env.close()


_WORKER: dict[str, Any] = {}


def _exit_with_parent(parent: int) -> None:
    """End this worker as soon as its parent is gone (a SIGKILLed campaign must not leave workers behind:
    they would hold its terminal and pipes open, waiting for episodes that never come)."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _worker_init(cfg_data: dict, day: int, state: str | None, threads: int, parent: int | None = None) -> None:
    """Build this worker's environment and agent once (spawned process)."""
    import torch

    if parent is not None:
        _exit_with_parent(parent)
    from mdarqn_cli.agent.policy import EpsilonSchedule
    from mdarqn_cli.config import from_dict

    torch.set_num_threads(threads)
    try:
        cfg = from_dict(cfg_data)
        _WORKER.update(cfg=cfg, day=day, env=_make_env(cfg, day),
                       agent=load_agent(cfg, Path(state) if state else None),
                       schedule=EpsilonSchedule(cfg.policy.epsilon_start, cfg.policy.epsilon_end,
                                                cfg.policy.anneal_steps))
    except Exception as e:  # noqa: BLE001 - raised with the first episode, as the real error (not a broken pool)
        _WORKER["error"] = e


def _worker_episode(ep: int, span: tuple[int, int]) -> list[tuple[dict, Any, Any]]:
    w = _WORKER
    if "error" in w:
        raise w["error"]
    cfg = w["cfg"]
    return list(_episode(cfg, w["day"], ep, span, w["env"], w["agent"], w["schedule"],
                         cfg.steps_before(w["day"])))


class WorkerDied(StageFailed):
    """A collect worker process ended without finishing its episode (killed, out of memory, crashed)."""


def _parallel_episodes(cfg, day, state: Path | None, eps_ranges, done_eps):
    """Episodes run by `collect.workers` spawned processes, yielded in episode order.

    At most two episodes per worker are in flight, so the parent holds a bounded number of frames. A
    worker that dies (SIGKILL, the OOM killer) fails the stage with `WorkerDied` instead of waiting
    forever (multiprocessing.Pool loses the task of a dead worker and never answers); the episodes
    already logged are kept, and a resume continues after them.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    n = cfg.collect.workers
    # Passive OpenMP waiting: threads that spin compete with the renderer's for the cores.
    old = os.environ.get("OMP_WAIT_POLICY")
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        pool = ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                                   initargs=(cfg.to_dict(), day, str(state) if state else None, COLLECT_THREADS,
                                             os.getpid()))
        pending: deque = deque()
        todo = iter(range(done_eps, len(eps_ranges)))
        for ep in todo:  # workers start (and read OMP_WAIT_POLICY) as the first tasks are submitted
            pending.append((ep, pool.submit(_worker_episode, ep, eps_ranges[ep])))
            if len(pending) >= 2 * n:
                break
    finally:
        if old is None:
            os.environ.pop("OMP_WAIT_POLICY", None)
        else:
            os.environ["OMP_WAIT_POLICY"] = old
    try:
        while pending:
            ep, fut = pending.popleft()
            try:
                steps = fut.result()
            except BrokenProcessPool:
                raise WorkerDied(f"day {day} collect: a worker process died during episode {ep} (killed or out "
                                 f"of memory); the {ep} episodes before it are in the log: run `mdarqn campaign "
                                 f"resume` to go on from there") from None
            nxt = next(todo, None)
            if nxt is not None:
                pending.append((nxt, pool.submit(_worker_episode, nxt, eps_ranges[nxt])))
            yield ep, steps
    finally:
        for _, fut in pending:
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def hands_in_view(recs: list[dict]) -> dict[str, int] | None:
    """Of a day's steps, those whose volunteers' label is "hand held out" (the oracle's acceptable set is
    {handshake} alone: task.py's rule 1, a hand the crop shows): how many there were, at how many a hand was
    offered, at how many it was taken. The experiences a learner can tell a ready person from; None where the
    log holds no labels (a recorded environment without the oracle)."""
    labelled = [r for r in recs if isinstance(r.get("oracle"), dict)]
    if not labelled:
        return None
    ready = [r for r in labelled if list(r["oracle"].get("acceptable", [])) == [HANDSHAKE]]
    offered = [r for r in ready if int(r["action"]) == HANDSHAKE]
    return {"steps": len(ready), "offered": len(offered),
            "taken": sum(1 for r in offered if r.get("handshake") == "success")}


def summarize(log_path: Path) -> dict[str, Any]:
    """Per-day figures: steps, action counts, handshake successes / failures, exploration share, and the
    steps where a hand was held out in view (`hands_in_view`)."""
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
        "hands_in_view": hands_in_view(recs),
    }
