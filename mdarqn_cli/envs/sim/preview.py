"""A contact sheet of what the robot sees (issue 3: `mdarqn env preview`), and a speed measurement.

One row per decision: the first, middle and last grey frames and the same depth frames, labelled with
the oracle's acceptable set and best action at that state, the action taken (the oracle's best) and the
handshake outcome.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mdarqn_cli.constants import ACTIONS, FRAMES, HEIGHT, WIDTH
from mdarqn_cli.envs.sim.config import SimConfig
from mdarqn_cli.errors import UserError

THUMB = (WIDTH // 2, HEIGHT // 2)
LABEL_H = 16
SHOWN = (0, FRAMES // 2, FRAMES - 1)


def depth_to_grey(depth: np.ndarray, near_mm: int, far_mm: int) -> np.ndarray:
    """Depth in mm as a picture: near = bright, far = dark, no reading = black."""
    v = 255.0 - (depth.astype(np.float32) - near_mm) / (far_mm - near_mm) * 200.0
    return np.where(depth > 0, np.clip(v, 40, 255), 0).astype(np.uint8)


def _label(info: dict, action: int | None) -> str:
    o = info["oracle"]
    text = (f"{info['scene']['layout']} people={info['scene']['people']}  acceptable="
            f"{'/'.join(ACTIONS[a] for a in o['acceptable'])}  best={ACTIONS[o['best']]}")
    if action is not None:
        text += f"  -> {ACTIONS[action]}"
    return text


def preview(steps: int, out: str | Path, seed: int = 0, config: SimConfig | None = None) -> Path:
    """Run `steps` decisions of the oracle's best action from reset(seed); write DIR/preview.png."""
    from PIL import Image, ImageDraw

    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    if steps < 1:
        raise UserError(f"--steps must be at least 1 (got {steps})")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    cfg = config or SimConfig()
    env = SocialInteractionEnv(cfg)
    rows: list[tuple[dict, dict, int | None, str | None]] = []
    try:
        obs, info = env.reset(seed=seed)
        for _ in range(steps):
            action = int(info["oracle"]["best"])
            rows.append((obs, info, action, None))
            obs, _, _, truncated, info = env.step(action)
            rows[-1] = (*rows[-1][:3], info["outcome"]["handshake"])
            if truncated:
                obs, info = env.reset()
    finally:
        env.close()
    tw, th = THUMB
    sheet = Image.new("L", (tw * 2 * len(SHOWN), (th + LABEL_H) * len(rows)), 0)
    draw = ImageDraw.Draw(sheet)
    for r, (o, info, action, outcome) in enumerate(rows):
        y = r * (th + LABEL_H)
        label = _label(info, action) + (f" ({outcome})" if outcome else "")
        draw.text((4, y + 2), label, fill=255)
        for k, f in enumerate(SHOWN):
            g = Image.fromarray(o["gray"][f]).resize(THUMB)
            d = Image.fromarray(depth_to_grey(o["depth"][f], cfg.depth_near_mm, cfg.depth_far_mm)).resize(THUMB)
            sheet.paste(g, (k * tw, y + LABEL_H))
            sheet.paste(d, ((len(SHOWN) + k) * tw, y + LABEL_H))
    path = out / "preview.png"
    sheet.save(path)
    return path


def speed(steps: int, seed: int = 0, config: SimConfig | None = None) -> dict:
    """Steps per second of one process with rendering (the cyclic policy, scenes redrawn as they end).

    Wall-clock rate and the process's CPU time (all its threads, the software renderer's included):
    on a shared machine the second says what the code costs, the first what it got."""
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    if steps < 1:
        raise UserError(f"--steps must be at least 1 (got {steps})")
    env = SocialInteractionEnv(config)
    try:
        env.reset(seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        for t in range(steps):
            if env.step(t % 4)[3]:
                env.reset()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        env.close()
    return {"steps": steps, "seconds": wall, "steps_per_s": steps / wall,
            "frames_per_s": steps * FRAMES / wall, "cpu_seconds": cpu, "steps_per_cpu_s": steps / cpu}
