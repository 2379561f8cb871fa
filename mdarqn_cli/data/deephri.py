"""Importer of the authors' released layout (DESIGN.md section 5) into a logged-only interaction log.

Layout under SRC (day N = folder ``ep<N>``; steps and frames numbered from 1)::

    Depth/ep<N>/depth_<step>_<k>.png    k = 1..8, 320x240, 8-bit grey
    RGB/ep<N>/image_<step>_<k>.png      optional (never published); converted to grey (ITU-R 601 luma)
    action_history.dat                  Torch7: 14 tables, actions 1..4 = wait, look, wave, handshake
    reward_history.dat                  Torch7: 14 tables, raw touch readings

Rewards (paper V-C): a handshake with a reading > 3 succeeded (+1), < 0 (stored as -1) failed
(-failure_penalty), otherwise 0. A reading on a step whose action was not a handshake is not a reward
(the paper rewards handshakes only): it gives 0 and a warning. Day 4 has one more reward than actions:
rewards beyond the day's actions are dropped with a warning. The raw reading is kept in ``extra.touch``.

Depth: the PNGs are 8-bit; v is mapped linearly to millimetres, d = round(v * depth_max_mm / 255) with
depth_max_mm = 4000 (0 stays 0, "no reading"), which `to_network_input` maps back to v / 255 exactly
enough (within half a millimetre).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from mdarqn_cli.constants import DEFAULT_DEPTH_MAX_MM, FRAMES, HANDSHAKE, HEIGHT, N_ACTIONS, WIDTH
from mdarqn_cli.data import torch7
from mdarqn_cli.data.logs import InteractionLogWriter
from mdarqn_cli.errors import DataError, UserError

N_DAYS = 14
SUCCESS_ABOVE = 3.0


@dataclass(frozen=True)
class DayHistory:
    """One day of the released histories: actions 0..3 and the raw touch reading of each step."""

    day: int
    actions: list[int]
    readings: list[float]
    warnings: list[str]

    def outcome(self, i: int, failure_penalty: float) -> tuple[float, str | None]:
        """(reward, handshake) of step i (paper V-C)."""
        if self.actions[i] != HANDSHAKE:
            return 0.0, None
        v = self.readings[i]
        if v > SUCCESS_ABOVE:
            return 1.0, "success"
        if v < 0:
            return -float(failure_penalty), "failure"
        return 0.0, None

    def summary(self) -> dict[str, Any]:
        """Steps, action counts, handshake successes / failures (FACTS.md's per-day table)."""
        out = [self.outcome(i, 0.0)[1] for i in range(len(self.actions))]
        return {"steps": len(self.actions), "actions": [self.actions.count(a) for a in range(N_ACTIONS)],
                "successes": out.count("success"), "failures": out.count("failure")}


def parse_days(text: str | None) -> list[int] | None:
    """``"1,2"``, ``"1-3"`` or ``"1,4-6"`` -> sorted day numbers in 1..14; None or "" -> None (all)."""
    if text is None or not text.strip():
        return None
    days: set[int] = set()
    for part in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not m:
            raise UserError(f"--days: cannot read {part.strip()!r} (use e.g. 1,2 or 1-3)")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        if lo > hi or lo < 1 or hi > N_DAYS:
            raise UserError(f"--days: {part.strip()} is not a range of days within 1..{N_DAYS}")
        days.update(range(lo, hi + 1))
    return sorted(days)


def _number(v: Any, where: str) -> float:
    if not isinstance(v, float | int) or isinstance(v, bool) or not np.isfinite(v):
        raise DataError(f"{where}: {v!r} is not a number")
    return float(v)


def load_histories(src: str | Path) -> list[DayHistory]:
    """Read and check ``action_history.dat`` and ``reward_history.dat`` (14 days each)."""
    src = Path(src)
    tables = {}
    for name in ("action_history.dat", "reward_history.dat"):
        if not (src / name).is_file():
            raise UserError(f"{src / name}: missing (the layout needs action_history.dat and reward_history.dat)")
        days = torch7.as_list(torch7.load(src / name), str(src / name))
        if len(days) != N_DAYS:
            raise DataError(f"{src / name}: {len(days)} day tables, expected {N_DAYS}")
        tables[name] = [torch7.as_list(d, f"{src / name} day {i + 1}") for i, d in enumerate(days)]
    out = []
    for i, (acts, rews) in enumerate(zip(tables["action_history.dat"], tables["reward_history.dat"],
                                          strict=True)):
        day, warnings = i + 1, []
        actions = []
        for j, a in enumerate(acts):
            a = _number(a, f"action_history.dat day {day} step {j + 1}")
            if a not in (1.0, 2.0, 3.0, 4.0):
                raise DataError(f"action_history.dat day {day} step {j + 1}: action {a:g} is not one of 1..4")
            actions.append(int(a) - 1)
        readings = [_number(r, f"reward_history.dat day {day} step {j + 1}") for j, r in enumerate(rews)]
        if len(readings) > len(actions):
            extra = readings[len(actions):]
            warnings.append(f"day {day}: {len(readings)} rewards for {len(actions)} actions; dropped the last "
                            f"{len(extra)} (value{'s' if len(extra) > 1 else ''} "
                            f"{', '.join(f'{v:g}' for v in extra)})")
            readings = readings[:len(actions)]
        elif len(readings) < len(actions):
            raise DataError(f"reward_history.dat day {day}: {len(readings)} rewards for {len(actions)} actions")
        stray = [j + 1 for j in range(len(actions)) if actions[j] != HANDSHAKE and readings[j] != 0]
        if stray:
            warnings.append(f"day {day}: {len(stray)} touch reading(s) on steps that were not handshakes, "
                            f"not counted as rewards (steps {', '.join(map(str, stray[:10]))}"
                            f"{', ...' if len(stray) > 10 else ''})")
        out.append(DayHistory(day, actions, readings, warnings))
    return out


def _frame_names(folder: Path) -> set[str]:
    return {e.name for e in os.scandir(folder) if e.is_file()} if folder.is_dir() else set()


def _check_frames(folder: Path, prefix: str, day: int, n: int, rel: str) -> list[str]:
    """All 8 frames of steps 1..n present; returns warnings (frames beyond the history)."""
    if not folder.is_dir():
        raise DataError(f"{rel}: no such folder (needed for day {day})")
    names = _frame_names(folder)
    missing = [f"{prefix}_{s}_{k}.png" for s in range(1, n + 1) for k in range(1, FRAMES + 1)
               if f"{prefix}_{s}_{k}.png" not in names]
    if missing:
        first = missing[0]
        s, k = (int(x) for x in first[len(prefix) + 1:-4].split("_"))
        more = f" (and {len(missing) - 1} more missing frames)" if len(missing) > 1 else ""
        raise DataError(f"{rel}/{first}: missing (day {day}, step {s}, frame {k}){more}")
    pat = re.compile(rf"{re.escape(prefix)}_(\d+)_(\d+)\.png")
    beyond = {int(m.group(1)) for name in names if (m := pat.fullmatch(name)) and int(m.group(1)) > n}
    if beyond:
        return [f"{rel}: frames of {len(beyond)} step(s) beyond the {n} imported steps ignored"]
    return []


def _read_png(path: Path, rel: str, colour: bool) -> np.ndarray:
    try:
        with Image.open(path) as im:
            im.load()
            if im.size != (WIDTH, HEIGHT):
                raise DataError(f"{rel}: {im.size[0]}x{im.size[1]}, expected {WIDTH}x{HEIGHT}")
            if colour and im.mode in ("RGB", "RGBA"):
                im = im.convert("L")
            if im.mode != "L":
                raise DataError(f"{rel}: mode {im.mode}, expected 8-bit grey"
                                + (" or RGB" if colour else ""))
            return np.asarray(im, dtype=np.uint8)
    except DataError:
        raise
    except Exception as e:  # PIL raises many kinds for a damaged file
        raise DataError(f"{rel}: not a readable PNG ({type(e).__name__})") from None


def depth_png_to_mm(v: np.ndarray, depth_max_mm: int = DEFAULT_DEPTH_MAX_MM) -> np.ndarray:
    """8-bit depth -> uint16 millimetres: linear, 255 -> depth_max_mm, 0 stays 0 (no reading)."""
    return np.rint(v.astype(np.float64) * (depth_max_mm / 255.0)).astype(np.uint16)


def import_deephri(src: str | Path, out: str | Path, days: list[int] | None = None,
                   limit_steps: int | None = None, failure_penalty: float = 0.1,
                   depth_max_mm: int = DEFAULT_DEPTH_MAX_MM) -> dict[str, Any]:
    """Write the chosen days (default all 14; the first `limit_steps` steps of each) into one log at `out`.

    Everything is checked before the log is written; it is written to ``<out>.partial`` and renamed, so
    a failed import leaves nothing behind. Returns a report: days, steps, per-day counts, warnings.
    """
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise UserError(f"{src}: no such folder")
    if limit_steps is not None and limit_steps < 1:
        raise UserError("--limit-steps must be at least 1")
    chosen = days or list(range(1, N_DAYS + 1))
    bad = [d for d in chosen if not 1 <= d <= N_DAYS]
    if bad:
        raise UserError(f"days {bad} outside 1..{N_DAYS}")
    history = {h.day: h for h in load_histories(src)}
    if not (src / "Depth").is_dir():
        raise DataError(f"{src / 'Depth'}: no such folder (the depth frames Depth/ep<N>/depth_<step>_<k>.png "
                        "are needed)")
    has_rgb = (src / "RGB").is_dir()
    warnings: list[str] = []
    plan: list[tuple[int, int, bool]] = []
    for d in chosen:
        h = history[d]
        warnings += h.warnings
        n = len(h.actions) if limit_steps is None else min(limit_steps, len(h.actions))
        warnings += _check_frames(src / "Depth" / f"ep{d}", "depth", d, n, f"Depth/ep{d}")
        rgb = has_rgb and (src / "RGB" / f"ep{d}").is_dir()
        if rgb:
            warnings += _check_frames(src / "RGB" / f"ep{d}", "image", d, n, f"RGB/ep{d}")
        elif has_rgb:
            warnings.append(f"RGB/ep{d}: no such folder; day {d} imported with depth only")
        plan.append((d, n, rgb))
    metadata = {"source": "deephri", "days": ",".join(map(str, chosen)), "failure_penalty": repr(failure_penalty),
                "depth_mapping": f"linear 8-bit -> mm, 255 = {depth_max_mm} mm, 0 = no reading",
                "limit_steps": "" if limit_steps is None else str(limit_steps)}
    partial = out.with_name(out.name + ".partial")
    per_day: dict[str, Any] = {}
    try:
        with InteractionLogWriter(partial, metadata) as w:
            for d, n, rgb in plan:
                h = history[d]
                for i in range(n):
                    depth = np.stack([depth_png_to_mm(_read_png(
                        src / "Depth" / f"ep{d}" / f"depth_{i + 1}_{k}.png", f"Depth/ep{d}/depth_{i + 1}_{k}.png",
                        colour=False), depth_max_mm) for k in range(1, FRAMES + 1)])
                    gray = np.stack([_read_png(src / "RGB" / f"ep{d}" / f"image_{i + 1}_{k}.png",
                                               f"RGB/ep{d}/image_{i + 1}_{k}.png", colour=True)
                                     for k in range(1, FRAMES + 1)]) if rgb else None
                    reward, handshake = h.outcome(i, failure_penalty)
                    w.write_step({"day": d, "step": i, "episode": 0, "action": h.actions[i], "greedy": False,
                                  "reward": reward, "handshake": handshake, "logged_only": True,
                                  "extra": {"touch": h.readings[i]}}, gray, depth)
                w.flush()
                part = DayHistory(d, h.actions[:n], h.readings[:n], []).summary()
                per_day[str(d)] = {**part, "modalities": ["gray", "depth"] if rgb else ["depth"]}
        os.replace(partial, out)
    finally:
        if partial.exists():
            partial.unlink()
    return {"out": str(out), "days": chosen, "steps": sum(n for _, n, _ in plan), "per_day": per_day,
            "warnings": warnings}
