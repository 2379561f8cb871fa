"""Attention steering of the robot's gaze (paper V-B, eq. 7-8; DESIGN.md section 4). Pure functions.

Coordinates are continuous pixel coordinates of the 198x198 network input: x to the right (columns),
y downwards (rows), the image spanning [0, 198] on each axis. Indicators are -2 (left / top) .. +2
(right / bottom); omega's signs follow the same image axes (positive yaw turns towards the image's
right, positive pitch towards its bottom); the robot maps them onto its joints.

Mark mapping. The 7x7 attention grid is laid over the input as 7x7 equal cells, as the paper's
attention overlays show it (Fig. 3): cell (row i, column j) covers [j*198/7, (j+1)*198/7) x
[i*198/7, (i+1)*198/7) and its mark is the cell's centre ((j + 0.5) * 198/7, (i + 0.5) * 198/7), i.e.
14.14, 42.43, 70.71, 99.0, 127.29, 155.57, 183.86. The trunk's true receptive fields ("receptive"
mapping: 126 px wide, stride 12, centres 62.5 + 12 j) overlap heavily and only span 62.5..134.5, which
with equal-fifths thresholds could never give |I| = 2; it is available for comparison.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mdarqn_cli.constants import CROP, GRID

#: Trunk receptive field (kernels 9, 8, 7, 6; strides 3, 2, 2, 1): size 9 + 7*3 + 6*6 + 5*12 = 126, jump 12.
RECEPTIVE_SIZE = 126
RECEPTIVE_JUMP = 12
YAW_STEP = math.pi / 6
PITCH_STEP = math.pi / 9


def cell_centre(index: int, mapping: str = "tile") -> float:
    """The input coordinate of grid column/row `index` (0..6) along one axis (see module doc)."""
    if not 0 <= index < GRID:
        raise ValueError(f"grid index {index} outside 0..{GRID - 1}")
    if mapping == "tile":
        return (index + 0.5) * CROP / GRID
    if mapping == "receptive":
        return index * RECEPTIVE_JUMP + (RECEPTIVE_SIZE - 1) / 2
    raise ValueError(f"unknown mark mapping {mapping!r} (expected 'tile' or 'receptive')")


def attention_mark(beta_7x7: np.ndarray, mapping: str = "tile") -> tuple[float, float]:
    """(x, y) of the maximum attention weight of one 7x7 map (use step 8's map); first maximum on ties."""
    beta = np.asarray(beta_7x7)
    if beta.shape != (GRID, GRID):
        raise ValueError(f"attention_mark expects a {GRID}x{GRID} map, got {beta.shape}")
    row, col = np.unravel_index(int(np.argmax(beta)), beta.shape)
    return cell_centre(int(col), mapping), cell_centre(int(row), mapping)


def default_thresholds() -> tuple[float, float, float, float]:
    """Equal fifths of [0, 198]: 39.6, 79.2, 118.8, 158.4."""
    return tuple(CROP * k / 5 for k in range(1, 5))  # type: ignore[return-value]


def _region(v: float, cuts: Sequence[float]) -> int:
    """-2..2: the number of cut points at or below v, minus 2 (a value on a cut goes to the upper region)."""
    if len(cuts) != 4 or any(b < a for a, b in zip(cuts, cuts[1:], strict=False)):
        raise ValueError(f"thresholds must be 4 non-decreasing cut points, got {list(cuts)}")
    return int(np.searchsorted(np.asarray(cuts, dtype=np.float64), v, side="right")) - 2


def indicators(mark: tuple[float, float],
               thresholds: Sequence[float] | tuple[Sequence[float], Sequence[float]] | None = None
               ) -> tuple[int, int]:
    """I = (I_x, I_y) in {-2..2}^2 of a mark; thresholds: 4 cut points for both axes, or (x cuts, y cuts)
    where None stands for that axis's default."""
    if thresholds is None:
        tx = ty = default_thresholds()
    elif len(thresholds) == 2 and all(t is None or isinstance(t, Sequence | np.ndarray) for t in thresholds):
        tx, ty = (default_thresholds() if t is None else t for t in thresholds)  # None: that axis's default
    else:
        tx = ty = thresholds  # type: ignore[assignment]
    return _region(mark[0], tx), _region(mark[1], ty)  # type: ignore[arg-type]


def next_position(I: tuple[int, int], I_prev: tuple[int, int]) -> tuple[int, int]:
    """Eq. 7 per axis: I^a_t = I + I^a_{t-1} if that stays in [-2, 2], else 0 (I^a_0 = 0)."""
    out = []
    for i, p in zip(I, I_prev, strict=True):
        s = int(i) + int(p)
        out.append(s if -2 <= s <= 2 else 0)
    return out[0], out[1]


def omega(I_new: tuple[int, int], I_prev: tuple[int, int]) -> tuple[float, float]:
    """Eq. 8: (yaw, pitch) = (s_x * pi/6, s_y * pi/9) radians with s = I^a_t - I^a_{t-1}."""
    return (int(I_new[0]) - int(I_prev[0])) * YAW_STEP, (int(I_new[1]) - int(I_prev[1])) * PITCH_STEP
