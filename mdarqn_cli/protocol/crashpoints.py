"""Named crash points, for the resume tests: `MDARQN_CRASH_AT=stage:day:n` makes the process SIGKILL
itself at the n-th crash point of that stage and day. Unset (always, outside tests), it costs one dict lookup.
"""

from __future__ import annotations

import os
import signal

_counts: dict[tuple[str, int], int] = {}


def crash_point(stage: str, day: int) -> None:
    """Count a point where a real crash could happen; die here if the environment says so."""
    spec = os.environ.get("MDARQN_CRASH_AT")
    if not spec:
        return
    want_stage, want_day, want_n = spec.split(":")
    if want_stage != stage or int(want_day) != day:
        return
    key = (stage, day)
    _counts[key] = _counts.get(key, 0) + 1
    if _counts[key] == int(want_n):
        os.kill(os.getpid(), signal.SIGKILL)
