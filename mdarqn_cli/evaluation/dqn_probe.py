"""`mdarqn env dqn-probe`: does a campaign's DQN learner start to tell states apart on day 1? (issue 11)

`env probe` asks whether the network can learn the labels when it is told them. This asks what a campaign's
first learn day asks of it: simulated steps are gathered under the uniform behaviour of day 1 (epsilon 1),
with the action taken and whether it was a successful handshake; one stream is then trained by the campaign's
own `StreamLearner` (its optimiser, learning rate, loss steps, gradient clamp and failure penalty from the
config) on minibatches of those experiences, with gamma 0. Gamma 0 isolates the reward's signal: on day 1
the target network is the untrained initial network, so the bootstrap term only adds a near-constant.

The experiences are augmented as the campaign's augment stage does it (paper V-E; `training_plan`): the
config's `augment.enabled` and `augment.mirror` decide whether each step becomes a random 198x198 crop and a
(mirrored) random crop of its whole frames, or one centre crop. Minibatches are drawn uniformly from those
rows (the campaign walks mini buffers of them; the same rows, drawn in another order). Without augmentation
a day's few successful handshakes are memorised within a few hundred updates (README, "Starved").

One initialisation is one draw of luck: the day-1 learner's held-out ranking varies by about 0.1 in AUC from one
initialisation to the next (README). `inits` K trains K of them on the same steps (initialisation k: the
campaign seed's + k, with its own minibatch draws and crops) and reports the mean and the range of each
figure.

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

from mdarqn_cli.constants import DEFAULT_DEPTH_MAX_MM, HANDSHAKE, HEIGHT, MODALITIES, N_ACTIONS, WIDTH
from mdarqn_cli.data.augment import AugmentationPlan, crop_batch, make_plan, to_network_input
from mdarqn_cli.evaluation.metrics import handshake_auc
from mdarqn_cli.evaluation.probe import TRAIN_BASE, ProbeData, gather, inputs, scores


def day_one_rewards(data: ProbeData, failure_penalty: float) -> np.ndarray:
    """Paper V-C: +1 for a successful handshake, -penalty for a failed one, 0 for every other action."""
    hs = data.action == HANDSHAKE
    return np.where(hs, np.where(data.success, 1.0, -float(failure_penalty)), 0.0).astype(np.float32)


def q_values(learner: Any, data: ProbeData, stream: str, batch: int = 50) -> np.ndarray:
    """Step 8's Q [N, 4] of the learner's online network for every step of `data` (centre crops)."""
    import torch

    out = []
    with torch.no_grad(), learner.autocast():
        for start in range(0, len(data.best), batch):
            idx = np.arange(start, min(start + batch, len(data.best)))
            out.append(learner.online(inputs(data.frames[stream], stream, idx)).q[:, -1].float())
    return torch.cat(out).numpy()


def day_one_data(sim: dict, train_steps: int, test_steps: int, *, seed: int = 0, episode: int = 25,
                 workers: int = 2, stream: str | None = None,
                 progress: Callable[..., Any] | None = None) -> tuple[ProbeData, ProbeData]:
    """Day-1 steps (uniform actions) on training seeds, as whole 240x320 frames for the campaign's random crops,
    and test steps (centre crops) on calibration's held-out seeds; of one modality's frames when `stream` names
    it, else of both."""
    from mdarqn_cli.envs.sim.calibrate import held_out_seeds

    bar = progress or (lambda *a, **k: nullcontext(SimpleNamespace(advance=lambda n=1: None)))
    n_train, n_test = -(-train_steps // episode), -(-test_steps // episode)
    modalities = (stream,) if stream else MODALITIES
    with bar("dqn-probe: gather", total=(n_train + n_test) * episode) as b:
        train = gather([TRAIN_BASE + 1000 * seed + k for k in range(n_train)], episode, oracle_share=0.0,
                       sim=sim, workers=workers, advance=b.advance, full=True, modalities=modalities)
        test = gather(held_out_seeds(n_test, seed), episode, sim=sim, workers=workers, advance=b.advance,
                      modalities=modalities)
    return train, test


def training_plan(cfg: Any, n: int, rng: np.random.Generator) -> AugmentationPlan:
    """The campaign's augmentation of `n` day-1 steps (paper V-E; `augment.enabled`, `augment.mirror`,
    `augment.max_shift`): two random crops per step, the second mirrored, or one centre crop per step without
    augmentation (`data.augment.make_plan`, as the augment stage calls it)."""
    return make_plan(np.arange(n), bool(cfg.augment.enabled), rng, mirror=bool(cfg.augment.mirror),
                     max_shift=cfg.augment.max_shift)


def plan_inputs(frames: np.ndarray, stream: str, plan: AugmentationPlan, rows: np.ndarray) -> Any:
    """Network input [B, 8, 198, 198] of plan rows: each row's box cut out of its step's whole frames, mirrored
    where the plan says, scaled as the campaign scales it."""
    import torch

    steps = plan.step[rows]
    crops = crop_batch(frames[steps], plan.x0[rows], plan.y0[rows], plan.mirror[rows])
    return torch.from_numpy(to_network_input(crops, stream, DEFAULT_DEPTH_MAX_MM))


def init_seeds(cfg_seed: int, seed: int, init: int,
               stream: str) -> tuple[int, np.random.Generator, np.random.Generator]:
    """Initialisation `init`'s torch seed for `stream`'s network, minibatch draws and augmentation plan.
    Initialisation k is the day-1 network of campaign seed `cfg_seed + k` (`build_agent`'s seeding: the same
    weights), with its own draws and crops; initialisation 0 draws minibatches as this probe always has."""
    from mdarqn_cli.seeding import int_seed_for

    torch_seed = int_seed_for(int_seed_for(cfg_seed + init, 0, "init"), 0, "init", MODALITIES.index(stream))
    draws = np.random.default_rng(seed) if init == 0 else np.random.default_rng([seed, init])
    return torch_seed, draws, np.random.default_rng([seed, init, 1])


def _learn(cfg: Any, train: ProbeData, test: ProbeData, rewards: np.ndarray, *, init: int, updates: int,
           every: int, stream: str, seed: int, precision: str, advance: Callable[[int], None]) -> list[dict]:
    """One initialisation's learning curve: `updates` minibatches drawn uniformly from the augmented steps,
    scored on the test steps every `every` updates."""
    import torch

    from mdarqn_cli.agent.learner import StreamLearner
    from mdarqn_cli.agent.networks import input_norm_for, make_stream

    torch_seed, draws, crops = init_seeds(cfg.seed, seed, init, stream)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(torch_seed)
        net = make_stream(cfg.agent.model, attention=cfg.agent.attention, q_head_relu=cfg.agent.q_head_relu,
                          feature_norm=cfg.agent.feature_norm, input_norm=input_norm_for(stream, cfg.agent.input_norm),
                          downsample=cfg.agent.downsample, dueling=cfg.agent.dueling)
    lc = cfg.learn
    learner = StreamLearner(net, lr=lc.lr, gamma=0.0, loss_steps=cfg.agent.loss_steps, grad_clip=lc.grad_clip,
                            precision=precision, rms_decay=lc.rms_decay, rms_eps=lc.rms_eps, optimizer=lc.optimizer,
                            gesture_cost=lc.gesture_cost)
    plan = training_plan(cfg, len(train.best), crops)
    curve: list[dict[str, Any]] = []
    for k in range(1, updates + 1):
        rows = np.sort(draws.choice(len(plan), lc.minibatch, replace=False))
        steps = plan.step[rows]
        learner.update({"s": plan_inputs(train.frames[stream], stream, plan, rows),
                        "a": torch.from_numpy(train.action[steps]), "r": torch.from_numpy(rewards[steps])})
        advance(1)
        if k % every == 0 or k == updates:
            q = q_values(learner, test, stream)
            chosen = q.argmax(1)
            curve.append({"updates": k, "handshake_auc": handshake_auc(q, test.acceptable),
                          **scores(chosen, test.acceptable),
                          "greedy_actions": np.bincount(chosen, minlength=N_ACTIONS).tolist()})
    return curve


#: The figures of a curve point that `dqn_probe` averages over initialisations.
AVERAGED = ("handshake_auc", "accuracy", "tpr", "fpr")


def mean_curve(curves: list[list[dict]]) -> list[dict]:
    """Point by point over initialisations: the mean of each `AVERAGED` figure (None where any is None), its
    range as `<name>_range` [min, max], and every initialisation's point under "per_init"."""
    out = []
    for points in zip(*curves, strict=True):
        entry: dict[str, Any] = {"updates": points[0]["updates"]}
        for name in AVERAGED:
            vals = [p[name] for p in points]
            ok = all(v is not None for v in vals)
            entry[name] = float(np.mean(vals)) if ok else None
            entry[f"{name}_range"] = [float(min(vals)), float(max(vals))] if ok else None
        entry["per_init"] = list(points)
        out.append(entry)
    return out


def dqn_probe(cfg: Any, *, train_steps: int = 1500, test_steps: int = 300, updates: int = 300, every: int = 100,
              stream: str = "depth", seed: int = 0, inits: int = 1, episode: int = 25, workers: int = 2,
              data: tuple[ProbeData, ProbeData] | None = None,
              progress: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Gather (or take `data` = (train, test), from `day_one_data`), train `inits` initialisations, score every
    `every` updates; the report of `mdarqn env dqn-probe --json`. With one initialisation each curve point is
    its scores; with several, their means and ranges (`mean_curve`)."""
    from mdarqn_cli.protocol.stages.common import resolved_precision

    if inits < 1:
        raise ValueError(f"inits must be >= 1, got {inits}")
    t0 = time.monotonic()
    train, test = data if data is not None else day_one_data(dict(cfg.env.sim), train_steps, test_steps, seed=seed,
                                                              episode=episode, workers=workers, stream=stream,
                                                              progress=progress)
    if train.frames[stream].shape[-2:] != (HEIGHT, WIDTH):
        raise ValueError("dqn_probe: the training steps must hold whole frames (day_one_data), not crops")
    bar = progress or (lambda *a, **k: nullcontext(SimpleNamespace(advance=lambda n=1: None)))
    rewards = day_one_rewards(train, cfg.reward.failure_penalty)
    precision = resolved_precision(cfg)
    constants = {a: scores(np.full(len(test.best), a), test.acceptable)["accuracy"] for a in range(N_ACTIONS)}
    with bar("dqn-probe: learn", total=updates * inits) as b:
        curves = [_learn(cfg, train, test, rewards, init=i, updates=updates, every=every, stream=stream, seed=seed,
                         precision=precision, advance=b.advance) for i in range(inits)]
    curve = curves[0] if inits == 1 else mean_curve(curves)
    return {**curve[-1], "curve": curve, "inits": inits, "best_constant_accuracy": max(constants.values()),
            "stream": stream, "optimizer": cfg.learn.optimizer, "lr": cfg.learn.lr,
            "loss_steps": cfg.agent.loss_steps, "failure_penalty": cfg.reward.failure_penalty,
            "augment": bool(cfg.augment.enabled), "mirror": bool(cfg.augment.enabled and cfg.augment.mirror),
            "max_shift": cfg.augment.max_shift if cfg.augment.enabled else None,
            "minibatch": cfg.learn.minibatch, "precision": precision, "train_steps": len(train.best),
            "train_handshake_successes": int((rewards > 0).sum()), "test_steps": len(test.best),
            "seconds": round(time.monotonic() - t0, 1)}
