"""`events.jsonl`: an append-only journal of stage started / finished / failed (DESIGN.md section 3)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

EVENTS = "events.jsonl"


def append_event(run_dir: Path, event: str, *, journal: str = EVENTS, **fields: Any) -> None:
    """Append one JSON line and fsync it (with O_APPEND a line from any of several processes stays whole)."""
    rec = {"time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "event": event, **fields}
    line = (json.dumps(rec, sort_keys=True) + "\n").encode()
    path = Path(run_dir) / journal
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    except OSError as e:  # a full disk: name the journal (os.write's error names no file)
        raise OSError(e.errno, e.strerror, str(path)) from e
    finally:
        os.close(fd)


def read_events(run_dir: Path, journal: str = EVENTS) -> list[dict[str, Any]]:
    """All complete events; a torn last line (a crash mid-write) is ignored."""
    p = Path(run_dir) / journal
    if not p.exists():
        return []
    out = []
    for line in p.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out
