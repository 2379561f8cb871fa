"""Progress as plain lines for logs (stderr not a terminal): stage, done/total, rate, ETA, every N seconds."""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from typing import Any, TextIO

INTERVAL_ENV = "MDARQN_PROGRESS_SECONDS"
DEFAULT_INTERVAL = 30.0


def interval_seconds() -> float:
    """Seconds between progress lines: $MDARQN_PROGRESS_SECONDS, else 30."""
    try:
        return max(0.0, float(os.environ.get(INTERVAL_ENV, DEFAULT_INTERVAL)))
    except ValueError:
        return DEFAULT_INTERVAL


def duration(seconds: float) -> str:
    """`42s`, `9m12s`, `2h05m`."""
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


class LogProgress:
    """A progress factory like `RichProgress`, writing one line per interval and per finished stage."""

    def __init__(self, interval: float | None = None, out: TextIO | None = None,
                 clock: Any = time.monotonic) -> None:
        self.interval = interval_seconds() if interval is None else interval
        self.out, self.clock = out, clock

    def _write(self, line: str) -> None:
        out = self.out or sys.stderr
        out.write(line + "\n")
        out.flush()

    @contextmanager
    def __call__(self, label: str, total: int, completed: int = 0):
        yield _LogBar(self, label, total, completed)

    def stage_finished(self, day: int, stage: str, seconds: float, metrics: dict[str, Any]) -> None:
        where = "test set" if stage == "testset" else f"day {day} {stage}"
        extra = f", accuracy {metrics['accuracy']:.3f}" if isinstance(metrics.get("accuracy"), float) else ""
        if stage == "collect":
            extra = collect_extra(metrics)
        self._write(f"{where}: done in {duration(seconds)}{extra}")


def collect_extra(metrics: dict[str, Any]) -> str:
    """`, 42 of 449 hands taken, a hand in view at 163 steps (37 taken)`: what a learner gets to tell a ready
    person from (collect's `hands_in_view`); empty without the counts."""
    s, f = metrics.get("handshake_success"), metrics.get("handshake_failure")
    if not isinstance(s, int) or not isinstance(f, int):
        return ""
    out = f", {s} of {s + f} hands taken"
    hv = metrics.get("hands_in_view")
    if isinstance(hv, dict):
        out += f", a hand in view at {hv['steps']} steps ({hv['taken']} taken)"
    return out


class _LogBar:
    def __init__(self, owner: LogProgress, label: str, total: int, completed: int) -> None:
        self.owner, self.label, self.total = owner, label, total
        self.done = self.start_done = completed
        self.t0 = self.last = owner.clock()

    def advance(self, n: int = 1) -> None:
        self.done += n
        now = self.owner.clock()
        if now - self.last >= self.owner.interval and self.done < self.total:
            self.last = now
            self.owner._write(self.line(now))

    def line(self, now: float) -> str:
        """`day 3 learn: 240/800 (30%), 1.3/s, ETA 7m10s`."""
        pct = f" ({100 * self.done / self.total:.0f}%)" if self.total else ""
        rate = (self.done - self.start_done) / (now - self.t0) if now > self.t0 else 0.0
        eta = f"ETA {duration((self.total - self.done) / rate)}" if rate > 0 else "ETA -"
        return f"{self.label}: {self.done}/{self.total}{pct}, {rate:.1f}/s, {eta}"
