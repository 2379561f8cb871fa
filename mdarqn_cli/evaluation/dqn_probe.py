"""`mdarqn env dqn-probe`: does a campaign's DQN learner start to tell states apart on day 1? (issue 11)

`env probe` asks whether the network can learn the labels when it is told them. This asks what a campaign's
first learn day asks of it: simulated steps are gathered under the uniform behaviour of day 1 (epsilon 1),
with the action taken and whether it was a successful handshake; one stream is then trained by the campaign's
own `StreamLearner` (its optimiser, learning rate, loss steps, gradient clamp and failure penalty from the
config) on minibatches of those experiences, with gamma 0. Gamma 0 isolates the reward's signal: on day 1
the target network is the untrained initial network, so the bootstrap term only adds a near-constant.

Every `every` updates it scores the greedy action on held-out seeds (Table I's accuracy, TPR, FPR, beside the
best constant action) and how well the handshake values rank the handshake-acceptable steps first:
`handshake_auc`, the probability that a random acceptable step gets a larger Q(s, handshake) - max of the other
Q-values than a random other step (0.5: blind; 1: perfectly separated). The AUC shows discrimination before the
greedy policy changes; the failure penalty decides where the greedy threshold lies (a handshake is chosen
where the network's success estimate p satisfies p > penalty / (1 + penalty)).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import nullcontext
from types import SimpleNamespace
from typing import Any

import numpy as np

from mdarqn_cli.constants import HANDSHAKE, N_ACTIONS
from mdarqn_cli.evaluation.metrics import handshake_auc
from mdarqn_cli.evaluation.probe import TRAIN_BASE, ProbeData, gather, inputs, scores


def day_one_rewards(data: ProbeData, failure_penalty: float) -> np.ndarray:
    """Paper V-C: +1 for a successful handshake, -penalty for a failed one, 0 for every other action."""
    hs = data.action == HANDSHAKE
    return np.where(hs, np.where(data.success, 1.0, -float(failure_penalty)), 0.0).astype(np.float32)


def q_values(learner: Any, data: ProbeData, stream: str, batch: int = 50) -> np.ndarray:
    """Step 8's Q [N, 4] of the learner's online network for every step of `data`."""
    import torch

    out = []
    with torch.no_grad(), learner.autocast():
        for start in range(0, len(data.best), batch):
            idx = np.arange(start, min(start + batch, len(data.best)))
            out.append(learner.online(inputs(data.frames[stream], stream, idx)).q[:, -1].float())
    return torch.cat(out).numpy()


def day_one_data(sim: dict, train_steps: int, test_steps: int, *, seed: int = 0, episode: int = 25,
                 workers: int = 2, progress: Callable[..., Any] | None = None) -> tuple[ProbeData, ProbeData]:
    """Day-1 steps (uniform actions) on training seeds, and test steps on calibration's held-out seeds."""
    from mdarqn_cli.envs.sim.calibrate import held_out_seeds

    bar = progress or (lambda *a, **k: nullcontext(SimpleNamespace(advance=lambda n=1: None)))
    n_train, n_test = -(-train_steps // episode), -(-test_steps // episode)
    with bar("dqn-probe: gather", total=(n_train + n_test) * episode) as b:
        train = gather([TRAIN_BASE + 1000 * seed + k for k in range(n_train)], episode, oracle_share=0.0,
                       sim=sim, workers=workers, advance=b.advance)
        test = gather(held_out_seeds(n_test, seed), episode, sim=sim, workers=workers, advance=b.advance)
    return train, test


def dqn_probe(cfg: Any, *, train_steps: int = 1500, test_steps: int = 300, updates: int = 300, every: int = 100,
              stream: str = "depth", seed: int = 0, episode: int = 25, workers: int = 2,
              data: tuple[ProbeData, ProbeData] | None = None,
              progress: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Gather (or take `data` = (train, test)), train, score every `every` updates; the report of
    `mdarqn env dqn-probe --json`."""
    import torch

    from mdarqn_cli.agent.learner import StreamLearner
    from mdarqn_cli.agent.networks import input_norm_for, make_stream
    from mdarqn_cli.protocol.stages.common import resolved_precision
    from mdarqn_cli.seeding import int_seed_for

    t0 = time.monotonic()
    train, test = data if data is not None else day_one_data(dict(cfg.env.sim), train_steps, test_steps, seed=seed,
                                                              episode=episode, workers=workers, progress=progress)
    bar = progress or (lambda *a, **k: nullcontext(SimpleNamespace(advance=lambda n=1: None)))
    rewards = day_one_rewards(train, cfg.reward.failure_penalty)
    precision = resolved_precision(cfg)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int_seed_for(cfg.seed, 0, "init", 0))
        net = make_stream(cfg.agent.model, attention=cfg.agent.attention, q_head_relu=cfg.agent.q_head_relu,
                          feature_norm=cfg.agent.feature_norm, input_norm=input_norm_for(stream, cfg.agent.input_norm))
    lc = cfg.learn
    learner = StreamLearner(net, lr=lc.lr, gamma=0.0, loss_steps=cfg.agent.loss_steps, grad_clip=lc.grad_clip,
                            precision=precision, rms_decay=lc.rms_decay, rms_eps=lc.rms_eps, optimizer=lc.optimizer)
    rng = np.random.default_rng(seed)
    n = len(train.best)
    constants = {a: scores(np.full(len(test.best), a), test.acceptable)["accuracy"] for a in range(N_ACTIONS)}
    curve: list[dict[str, Any]] = []
    with bar("dqn-probe: learn", total=updates) as b:
        for k in range(1, updates + 1):
            idx = np.sort(rng.choice(n, lc.minibatch, replace=False))
            learner.update({"s": inputs(train.frames[stream], stream, idx), "a": torch.from_numpy(train.action[idx]),
                            "r": torch.from_numpy(rewards[idx])})
            b.advance(1)
            if k % every == 0 or k == updates:
                q = q_values(learner, test, stream)
                chosen = q.argmax(1)
                curve.append({"updates": k, "handshake_auc": handshake_auc(q, test.acceptable),
                              **scores(chosen, test.acceptable),
                              "greedy_actions": np.bincount(chosen, minlength=N_ACTIONS).tolist()})
    return {**curve[-1], "curve": curve, "best_constant_accuracy": max(constants.values()), "stream": stream,
            "optimizer": lc.optimizer, "lr": lc.lr, "loss_steps": cfg.agent.loss_steps,
            "failure_penalty": cfg.reward.failure_penalty, "minibatch": lc.minibatch, "precision": precision,
            "train_steps": n, "train_handshake_successes": int((rewards > 0).sum()),
            "test_steps": len(test.best), "seconds": round(time.monotonic() - t0, 1)}
