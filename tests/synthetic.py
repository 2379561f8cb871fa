"""The synthetic visual task shared by the learning tests: a bright blob whose side decides which action pays."""

from __future__ import annotations

import numpy as np
import torch

from mdarqn_cli.data.augment import centre_box, crop_batch, to_network_input

PAYS = np.array([3, 1])  # left -> handshake, right -> look


def scenes(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n uint8 [8, 240, 320] states, alternating left / right blobs inside the centre crop; and the sides."""
    frames = rng.integers(0, 26, size=(n, 8, 240, 320), dtype=np.uint8)
    side = np.arange(n) % 2
    cx, cy = centre_box()
    for i in range(n):
        y = cy + int(rng.integers(0, 198 - 40))
        x = cx + int(rng.integers(0, 60)) if side[i] == 0 else cx + int(rng.integers(98, 158))
        frames[i, :, y:y + 40, x:x + 40] = 255
    return frames, side


def minibatch(frames: np.ndarray, side: np.ndarray) -> dict[str, torch.Tensor]:
    n = frames.shape[0]
    cx, cy = centre_box()
    s = to_network_input(crop_batch(frames, np.full(n, cx), np.full(n, cy), np.zeros(n, bool)), "gray", 4000)
    s = torch.from_numpy(s).repeat_interleave(len(PAYS), dim=0)
    a = np.tile(PAYS, n)
    r = (a == PAYS[np.repeat(side, len(PAYS))]).astype(np.float32)
    return {"s": s, "a": torch.from_numpy(a), "r": torch.from_numpy(r), "s_next": s}
