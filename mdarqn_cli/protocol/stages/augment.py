"""Stage `augment`: the day's augmentation plan (paper V-E; DESIGN.md section 4).

Two variants per experience (random crop; mirrored random crop; with `augment.mirror: false`, a named
deviation, two random crops) or, with `augment.enabled: false`, one centre crop. `augment.max_shift: N` (a
named deviation) keeps every box within N pixels of the centre crop's. Only the plan is stored;
the replay memory cuts the crops when it reads the frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.data.augment import make_plan
from mdarqn_cli.seeding import rng_for

NAME = "augment"
FORMAT = 1
PLAN = "plan.npz"


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    out = {"augment": cfg.augment.enabled, "seed": cfg.seed}
    if not cfg.augment.mirror:  # the paper's mirror leaves fingerprints from before the key as they were
        out["mirror"] = False
    if cfg.augment.max_shift is not None:  # likewise the paper's boxes anywhere in the frame
        out["max_shift"] = cfg.augment.max_shift
    return out


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    return {"collect": (day, "collect")}


def run(ctx) -> dict[str, Any]:
    from mdarqn_cli.data.logs import InteractionLogReader
    from mdarqn_cli.protocol.stages.collect import LOG

    n = len(InteractionLogReader(ctx.input("collect") / LOG))
    plan = make_plan(np.arange(n), ctx.cfg.augment.enabled, rng_for(ctx.cfg.seed, ctx.day, NAME),
                     mirror=ctx.cfg.augment.mirror, max_shift=ctx.cfg.augment.max_shift)
    plan.validate(n_steps=n)
    plan.save(ctx.work / PLAN)
    return {"experiences": n, "variants": len(plan), "mirrored": int(plan.mirror.sum())}
