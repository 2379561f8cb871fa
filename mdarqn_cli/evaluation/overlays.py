"""Fig. 3-style attention overlays: first and last of the 8 frames, the attention heat map over the last,
and the fused W/L/H/S values (the paper's letters, with a legend) with the chosen and the oracle's action
(paper section VI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mdarqn_cli.constants import ACTION_LETTERS, ACTIONS, CROP
from mdarqn_cli.data.augment import apply_crop, centre_box


def heat_rgb(beta: np.ndarray, size: int = CROP) -> np.ndarray:
    """A 7x7 attention map upsampled (nearest) to size x size, as a red-yellow RGB uint8 image."""
    b = np.asarray(beta, dtype=np.float64)
    b = (b - b.min()) / (np.ptp(b) + 1e-12)
    up = np.kron(b, np.ones((int(np.ceil(size / b.shape[0])),) * 2))[:size, :size]
    rgb = np.stack([np.full_like(up, 1.0), up, np.zeros_like(up)], axis=-1)
    return (rgb * 255).astype(np.uint8), up


def overlay_png(path: Path, gray: np.ndarray, beta_last: np.ndarray | None, q_fused: np.ndarray,
                chosen: int, oracle_best: int | None, acceptable: list[int] | None) -> None:
    """Write one panel: [first frame | last frame | last frame + heat map] and a line of text below."""
    x0, y0 = centre_box()
    first = apply_crop(gray[0], x0, y0, False)
    last = apply_crop(gray[-1], x0, y0, False)
    base = np.stack([last] * 3, axis=-1).astype(np.float64)
    if beta_last is not None:
        rgb, w = heat_rgb(beta_last)
        mixed = base * (1 - 0.5 * w[..., None]) + rgb * 0.5 * w[..., None]
    else:
        mixed = base
    panel = np.concatenate([np.stack([first] * 3, -1), np.stack([last] * 3, -1), mixed.astype(np.uint8)], axis=1)
    canvas = Image.new("RGB", (panel.shape[1], panel.shape[0] + 51), "white")
    canvas.paste(Image.fromarray(np.ascontiguousarray(panel)), (0, 0))
    d = ImageDraw.Draw(canvas)
    font = ImageFont.load_default(size=12)  # a scalable font: the bitmap one squeezes spaces away
    vals = "   ".join(f"{k}={v:.3f}" for k, v in zip(ACTION_LETTERS, q_fused, strict=True))
    ok = acceptable is not None and chosen in acceptable
    y = panel.shape[0] + 2
    d.text((4, y), vals, fill="black", font=font)
    d.text((4, y + 16), f"chosen: {ACTIONS[chosen]}    oracle: "
           f"{ACTIONS[oracle_best] if oracle_best is not None else '?'}    {'acceptable' if ok else 'NOT acceptable'}",
           fill="darkgreen" if ok else "darkred", font=font)
    d.text((4, y + 32), "fused Q of " + ", ".join(f"{k} {a}" for k, a in zip(ACTION_LETTERS, ACTIONS, strict=True)),
           fill="dimgray", font=font)
    canvas.save(path, format="PNG")
