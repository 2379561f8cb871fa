"""A contact sheet of what the robot sees (issue 3, issue 10: `mdarqn env preview`), and a speed measurement.

One row per decision: the first, middle and last grey frames and the same depth frames, with the network's
centre crop outlined (the volunteers judge only what is inside it), labelled with the oracle's acceptable
set and best action, the rule of task.py that decided it and the cue behind it (who, how far, facing,
walking, hand out, photo), the action taken (the oracle's best) and the handshake outcome; where only waiting
is right, the gestures the reward cannot tell from waiting there (their next frames are those after waiting:
calibration's `tied_with_waiting`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import ACTIONS, FRAMES, HEIGHT, WAIT, WIDTH
from mdarqn_cli.envs.sim.task import RULE_NAMES
from mdarqn_cli.errors import UserError

THUMB = (WIDTH // 2, HEIGHT // 2)
LABEL_H = 16
SHOWN = (0, FRAMES // 2, FRAMES - 1)


def depth_to_grey(depth: np.ndarray, near_mm: int, far_mm: int) -> np.ndarray:
    """Depth in mm as a picture: near = bright, far = dark, no reading = black."""
    v = 255.0 - (depth.astype(np.float32) - near_mm) / (far_mm - near_mm) * 200.0
    return np.where(depth > 0, np.clip(v, 40, 255), 0).astype(np.uint8)


def _cue_text(c: dict) -> str:
    gait = "walking" if c["speed"] >= 0.3 else "standing"
    if c["hand_out"] >= 0.6:
        extra = " hand out" if c.get("hand_in_view", True) else " hand out beside the crop"
    else:
        extra = " photo" if c["photo"] else ""
    return f"{c['distance']:.1f}m facing {c['facing']:+.1f} {gait}{extra}"


def row_label(info: dict, action: int | None, ties: tuple[int, ...] | None = None) -> str:
    """The text above a contact sheet row (the module docstring): the label, the rule and cue behind it, the
    reward's ties where only waiting is right (`ties`, wait first; None: not measured) and the action taken."""
    o = info["oracle"]
    cues = info.get("cues") or []
    about = [c for c in cues if c["slot"] == info.get("rule_slot")]
    why = RULE_NAMES.get(info.get("rule"), "?") + (f" ({_cue_text(about[0])})" if about else "")
    text = (f"{info['scene']['layout']} in view={len(cues)}  acceptable="
            f"{'/'.join(ACTIONS[a] for a in o['acceptable'])}  best={ACTIONS[o['best']]}: {why}")
    if ties is not None:
        text += f"  reward ties: {'/'.join(ACTIONS[a] for a in ties if a != WAIT) or 'none'}"
    if action is not None:
        text += f"  -> {ACTIONS[action]}"
    return text


def preview(steps: int, out: str | Path, seed: int = 0, config: SimConfig | None = None) -> Path:
    """Run `steps` decisions of the oracle's best action from reset(seed); write DIR/preview.png."""
    from PIL import Image, ImageDraw

    from mdarqn_cli.envs.sim.calibrate import tied_with_waiting
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

    if steps < 1:
        raise UserError(f"--steps must be at least 1 (got {steps})")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    cfg = config or SimConfig()
    env = SocialInteractionEnv(cfg)
    rows: list[tuple[dict, dict, int | None, str | None, tuple[int, ...] | None]] = []
    try:
        obs, info = env.reset(seed=seed)
        for _ in range(steps):
            action = int(info["oracle"]["best"])
            ties = tied_with_waiting(env) if list(info["oracle"]["acceptable"]) == [WAIT] else None
            rows.append((obs, info, action, None, ties))
            obs, _, _, truncated, info = env.step(action)
            rows[-1] = (*rows[-1][:3], info["outcome"]["handshake"], ties)
            if truncated:
                obs, info = env.reset()
    finally:
        env.close()
    from mdarqn_cli.constants import CROP

    tw, th = THUMB
    sheet = Image.new("L", (tw * 2 * len(SHOWN), (th + LABEL_H) * len(rows)), 0)
    draw = ImageDraw.Draw(sheet)
    cx, cy = (WIDTH - CROP) // 4, (HEIGHT - CROP) // 4  # the crop's corner at half size
    for r, (o, info, action, outcome, ties) in enumerate(rows):
        y = r * (th + LABEL_H)
        label = row_label(info, action, ties) + (f" ({outcome})" if outcome else "")
        draw.text((4, y + 2), label, fill=255)
        for k, f in enumerate(SHOWN):
            g = Image.fromarray(o["gray"][f]).resize(THUMB)
            d = Image.fromarray(depth_to_grey(o["depth"][f], cfg.depth_near_mm, cfg.depth_far_mm)).resize(THUMB)
            for img, x in ((g, k * tw), (d, (len(SHOWN) + k) * tw)):
                sheet.paste(img, (x, y + LABEL_H))
                draw.rectangle((x + cx, y + LABEL_H + cy, x + cx + CROP // 2, y + LABEL_H + cy + CROP // 2),
                               outline=255)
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
