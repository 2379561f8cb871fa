"""Learner throughput: updates/s, samples/s and model FLOPs utilisation (issue 6).

MFU = (FLOPs per update / seconds per update) / the matrix-product peak of the same precision measured in
the same run. FLOPs are counted by torch's FlopCounterMode on one real update (forward, backward and the
target forward; convolutions and matrix products only), so nothing is estimated by hand.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode

from mdarqn_cli.agent.learner import StreamLearner
from mdarqn_cli.agent.networks import make_stream
from mdarqn_cli.bench.peak import timed
from mdarqn_cli.bench.reference import ReferenceLearner
from mdarqn_cli.constants import CROP, FRAMES


def synthetic_batch(b: int, seed: int = 0, device: str = "cpu") -> dict[str, torch.Tensor]:
    """A minibatch of b random (s, a, r, s') with the network's input shapes."""
    g = torch.Generator().manual_seed(seed)
    batch = {"s": torch.rand(b, FRAMES, CROP, CROP, generator=g),
             "s_next": torch.rand(b, FRAMES, CROP, CROP, generator=g),
             "a": torch.randint(0, 4, (b,), generator=g), "r": torch.rand(b, generator=g)}
    return {k: v.to(device) for k, v in batch.items()}


def count_flops(update, batch) -> int:
    """FLOPs of one call of update(batch), as torch counts them."""
    with FlopCounterMode(display=False) as fc:
        update(batch)
    return int(fc.get_total_flops())


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def learner_rate(model: str, precision: str, batch_size: int, repeats: int, peak_gflops: float,
                 device: str = "cpu", reference: bool = False, downsample: int = 1) -> dict[str, Any]:
    """Time one stream's update (best of `repeats`) and derive updates/s, samples/s, GFLOP/s, MFU. `downsample`:
    MDARQN with the crop pooled k x k before its smaller trunk (`agent.downsample`; 1 the paper's)."""
    torch.manual_seed(0)
    net = make_stream(model, downsample=downsample)
    batch = synthetic_batch(batch_size, device=device)
    if reference:
        learner = ReferenceLearner(copy.deepcopy(net).to(device))
    else:
        learner = StreamLearner(net, precision=precision, device=device)
    flops = count_flops(learner.update, batch)

    def one() -> None:
        learner.update(batch)
        _sync(device)

    sec = timed(one, repeats)
    gflops = flops / sec / 1e9
    out = {"model": model, "precision": precision, "device": device, "reference": reference,
           "downsample": downsample, "batch": batch_size, "seconds_per_update": sec, "updates_per_s": 1 / sec,
           "samples_per_s": batch_size / sec, "gflop_per_update": flops / 1e9, "gflops": gflops,
           "mfu": gflops / peak_gflops if peak_gflops > 0 else None}
    if not reference:
        out.update(_as_learn_stage_runs(learner, batch, repeats, device))
    return out


def _as_learn_stage_runs(learner: StreamLearner, batch: dict[str, torch.Tensor], repeats: int,
                         device: str) -> dict[str, float]:
    """The two halves the learn stage runs separately: the update with max_a' Q_target(s') given (from
    its per-row cache), and the target forward pass per newly drawn row."""
    q_next_max = learner.target_max_q(batch["s_next"])
    cached = {k: v for k, v in batch.items() if k != "s_next"} | {"q_next_max": q_next_max}

    def update() -> None:
        learner.update(cached)
        _sync(device)

    def target() -> None:
        learner.target_max_q(batch["s_next"])
        _sync(device)

    b = batch["s"].shape[0]
    return {"seconds_per_update_cached_target": timed(update, repeats),
            "target_seconds_per_row": timed(target, repeats) / b}
