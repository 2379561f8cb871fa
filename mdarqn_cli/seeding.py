"""Every random stream derives from (campaign seed, day, stage, worker) (DESIGN.md section 3)."""

from __future__ import annotations

import hashlib

import numpy as np
import torch

_STAGE_IDS = {"collect": 1, "augment": 2, "learn": 3, "update_target": 4, "evaluate": 5,
              "testset": 6, "init": 7, "live": 8}


def stage_id(stage: str) -> int:
    """A stable small integer for a stage name (unknown names are hashed, never random)."""
    if stage in _STAGE_IDS:
        return _STAGE_IDS[stage]
    return 1000 + int.from_bytes(hashlib.sha256(stage.encode()).digest()[:4], "little")


def seed_sequence(seed: int, day: int, stage: str, worker: int = 0) -> np.random.SeedSequence:
    """The seed sequence of one random stream."""
    return np.random.SeedSequence([int(seed), int(day), stage_id(stage), int(worker)])


def rng_for(seed: int, day: int, stage: str, worker: int = 0) -> np.random.Generator:
    """A numpy generator (PCG64) for one stream; its state is picklable-free via `bit_generator.state`."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, day, stage, worker)))


def int_seed_for(seed: int, day: int, stage: str, worker: int = 0) -> int:
    """A 63-bit integer seed for libraries that take one (torch, the simulator's reset)."""
    return int(seed_sequence(seed, day, stage, worker).generate_state(2, np.uint64)[0] >> np.uint64(1))


#: Episode seeds are drawn from worker indices above every real worker's (DESIGN section 3: streams never share).
EPISODE_BASE = 1_000_000


def episode_seed(seed: int, day: int, stage: str, episode: int) -> int:
    """The simulator's reset seed for `episode` of a stage (collect, the test set, live evaluation)."""
    return int_seed_for(seed, day, stage, EPISODE_BASE + episode)


def torch_generator_for(seed: int, day: int, stage: str, worker: int = 0) -> torch.Generator:
    """A CPU torch generator for one stream."""
    g = torch.Generator()
    g.manual_seed(int_seed_for(seed, day, stage, worker))
    return g
