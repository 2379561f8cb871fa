"""Log maintenance: `recover` rewrites a killed or damaged log indexed; `dataset_info` summarises one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mdarqn_cli.constants import FRAMES, N_ACTIONS
from mdarqn_cli.data.logs.reader import InteractionLogReader
from mdarqn_cli.data.logs.schema import FRAME_NS
from mdarqn_cli.data.logs.writer import InteractionLogWriter
from mdarqn_cli.errors import UserError


def recover(src: str | Path, dst: str | Path) -> int:
    """Rewrite the readable steps of `src` (e.g. a killed writer's file) into a complete, indexed `dst`."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise UserError(f"{dst}: recover writes a new file; choose another output path")
    with InteractionLogReader(src, verify=True) as reader:
        return write_recovered(reader, dst)


def write_recovered(reader: InteractionLogReader, dst: str | Path) -> int:
    """Write every step `reader` holds into a complete, indexed `dst`; returns the number of steps."""
    with InteractionLogWriter(dst, reader.metadata) as w:
        for s in reader:
            w.write_step(s.record, s.gray, s.depth)
    return len(reader)


def extent(reader: InteractionLogReader) -> dict[str, Any]:
    """Whether a log is complete, its damaged chunks, and where its readable part ends (and why)."""
    return {"complete": reader.complete, "lost_chunks": reader.lost_chunks,
            "damaged": [list(d) for d in reader.damaged],
            "stopped_at": reader.stopped_at, "stop_reason": reader.stop_reason}


def dataset_info(path: str | Path) -> dict[str, Any]:
    """Summary of a log: days, steps, action counts, rewards, handshakes, duration, completeness."""
    with InteractionLogReader(path, verify=True) as reader:
        recs = reader.records()
        info: dict[str, Any] = {"path": str(path), **extent(reader), "metadata": reader.metadata}
    days: dict[int, dict[str, Any]] = {}
    for r in recs:
        d = days.setdefault(r["day"], {"steps": 0, "actions": [0] * N_ACTIONS, "reward": 0.0,
                                       "handshake_successes": 0, "handshake_failures": 0,
                                       "episodes": set()})
        d["steps"] += 1
        d["actions"][r["action"]] += 1
        d["reward"] += r["reward"]
        d["handshake_successes"] += r["handshake"] == "success"
        d["handshake_failures"] += r["handshake"] == "failure"
        d["episodes"].add(r["episode"])
    for d in days.values():
        d["episodes"] = len(d["episodes"])
        d["duration_s"] = d["steps"] * FRAMES * FRAME_NS / 1e9
    info.update(
        days=sorted(days), steps=len(recs),
        actions=[sum(d["actions"][a] for d in days.values()) for a in range(N_ACTIONS)],
        reward=sum(r["reward"] for r in recs),
        handshake_successes=sum(d["handshake_successes"] for d in days.values()),
        handshake_failures=sum(d["handshake_failures"] for d in days.values()),
        duration_s=len(recs) * FRAMES * FRAME_NS / 1e9,
        logged_only=any(r["logged_only"] for r in recs),
        per_day={str(k): v for k, v in sorted(days.items())},
    )
    return info
