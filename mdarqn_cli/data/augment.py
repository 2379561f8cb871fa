"""The augmentation plan (paper V-E, fixing the authors' pairing bug; DESIGN.md section 4).

Each experience (s, a, r, s') becomes two: a random 198x198 crop, and a mirrored random 198x198 crop.
One crop box and one mirror flag per experience apply to all 8 frames of s *and* of s'. Without
augmentation each experience is used once, with the centre crop. Acting and evaluation use the centre
crop. The plan stores only (source step, box, mirror); crops are cut when the frames are read.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mdarqn_cli.constants import CROP, HEIGHT, WIDTH

PLAN_FORMAT = 1


@dataclass(frozen=True)
class AugmentationPlan:
    """Variants of a day's experiences: row i says which step, which crop box, mirrored or not."""

    step: np.ndarray  # int64 [N] index of the source experience in the day's log
    x0: np.ndarray  # int64 [N] left column of the crop box
    y0: np.ndarray  # int64 [N] top row of the crop box
    mirror: np.ndarray  # bool [N] flip left-right after cropping

    def __len__(self) -> int:
        return int(self.step.shape[0])

    def save(self, path: str | Path) -> None:
        """Write the plan as an uncompressed npz (deterministic bytes: no timestamps in the archive)."""
        with open(path, "wb") as f:
            np.savez(f, step=self.step, x0=self.x0, y0=self.y0, mirror=self.mirror,
                     format=np.int64(PLAN_FORMAT))

    @classmethod
    def load(cls, path: str | Path) -> AugmentationPlan:
        """Read and validate a plan written by `save` (no pickles: `allow_pickle=False`)."""
        with np.load(path, allow_pickle=False) as z:
            if int(z["format"]) != PLAN_FORMAT:
                raise ValueError(f"{path}: plan format {int(z['format'])}, expected {PLAN_FORMAT}")
            plan = cls(step=z["step"].astype(np.int64), x0=z["x0"].astype(np.int64),
                       y0=z["y0"].astype(np.int64), mirror=z["mirror"].astype(bool))
        plan.validate()
        return plan

    def validate(self, n_steps: int | None = None) -> None:
        """Boxes inside the 320x240 frame; steps inside the day's log when its length is known."""
        n = len(self)
        if not (self.x0.shape == self.y0.shape == self.mirror.shape == (n,)):
            raise ValueError("augmentation plan: arrays of different lengths")
        if n and (self.x0.min() < 0 or self.x0.max() > WIDTH - CROP or self.y0.min() < 0
                  or self.y0.max() > HEIGHT - CROP):
            raise ValueError("augmentation plan: a crop box leaves the 320x240 frame")
        if n and n_steps is not None and (self.step.min() < 0 or self.step.max() >= n_steps):
            raise ValueError(f"augmentation plan: a step outside the day's {n_steps} steps")


def centre_box() -> tuple[int, int]:
    """The centre crop's top-left corner (x0, y0): (61, 21) for 198 out of 320x240."""
    return (WIDTH - CROP) // 2, (HEIGHT - CROP) // 2


def make_plan(steps: np.ndarray | list[int], augment: bool, rng: np.random.Generator,
              mirror: bool = True, max_shift: int | None = None) -> AugmentationPlan:
    """The plan for the given source experiences (paper V-E).

    With `augment`, each step yields two rows, in this order: a random crop, then a mirrored random crop
    (each with its own uniformly drawn box). Without, one centre-cropped row per step. `mirror=False` (a
    named deviation, `augment.mirror`) leaves the second crop unmirrored: the same boxes, drawn alike.

    `max_shift` N (a named deviation, `augment.max_shift`; None: the paper's box anywhere in the frame, up to
    61 pixels left or right of the centre crop and 21 up or down) draws each box within N pixels of the
    centre crop's on both axes (and inside the frame). The labels and rewards are those of the centre crop the
    agent acted on; a box far from it can leave out the person they are about, or show one it did not see.
    """
    steps = np.asarray(steps, dtype=np.int64)
    n = steps.shape[0]
    if not augment:
        cx, cy = centre_box()
        return AugmentationPlan(step=steps.copy(), x0=np.full(n, cx, np.int64), y0=np.full(n, cy, np.int64),
                                mirror=np.zeros(n, bool))
    if max_shift is None:
        x0 = rng.integers(0, WIDTH - CROP + 1, size=(n, 2), dtype=np.int64)
        y0 = rng.integers(0, HEIGHT - CROP + 1, size=(n, 2), dtype=np.int64)
    else:
        if max_shift < 0:
            raise ValueError(f"max_shift must be >= 0, got {max_shift}")
        cx, cy = centre_box()
        x0 = rng.integers(max(0, cx - max_shift), min(WIDTH - CROP, cx + max_shift) + 1, size=(n, 2), dtype=np.int64)
        y0 = rng.integers(max(0, cy - max_shift), min(HEIGHT - CROP, cy + max_shift) + 1, size=(n, 2),
                          dtype=np.int64)
    flags = np.tile(np.array([False, bool(mirror)]), (n, 1))
    return AugmentationPlan(step=np.repeat(steps, 2), x0=x0.reshape(-1), y0=y0.reshape(-1),
                            mirror=flags.reshape(-1))


def apply_crop(frames: np.ndarray, x0: int, y0: int, mirror: bool) -> np.ndarray:
    """Cut one box out of every frame of `frames` [..., 240, 320] and mirror it if asked.

    Returns a [..., 198, 198] view where possible (a copy when mirrored is made by the caller's stack).
    """
    out = frames[..., y0:y0 + CROP, x0:x0 + CROP]
    return out[..., ::-1] if mirror else out


def crop_batch(frames: np.ndarray, x0: np.ndarray, y0: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """Crop a batch [B, 8, 240, 320] with one box per sample into a new contiguous [B, 8, 198, 198]."""
    b = frames.shape[0]
    out = np.empty(frames.shape[:-2] + (CROP, CROP), dtype=frames.dtype)
    for i in range(b):
        out[i] = apply_crop(frames[i], int(x0[i]), int(y0[i]), bool(mirror[i]))
    return out


def to_network_input(frames: np.ndarray, modality: str, depth_max_mm: int) -> np.ndarray:
    """Scale cropped frames to float32 in [0, 1] (DESIGN section 4), as a new array (see `scale_into`).

    Grey: v / 255. Depth (uint16 millimetres, 0 = no reading): min(d, depth_max_mm) / depth_max_mm.
    """
    out = np.empty(np.shape(frames), dtype=np.float32)
    scale_into(out, frames, modality, depth_max_mm)
    return out


def scale_into(out: np.ndarray, frames: np.ndarray, modality: str, depth_max_mm: int) -> None:
    """Write the network input of `frames` into `out` (float32, frames' shape) in one pass, without
    temporaries; the one place the scaling is defined. Grey: v * (1/255); depth: min(d, max) * (1/max)."""
    if modality == "gray":
        np.multiply(frames, np.float32(1.0 / 255.0), out=out, dtype=np.float32)
    elif modality == "depth":
        np.multiply(np.minimum(frames, depth_max_mm), np.float32(1.0 / depth_max_mm), out=out, dtype=np.float32)
    else:
        raise ValueError(f"unknown modality {modality!r}")
