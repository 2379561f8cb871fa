"""In-stage checkpoints that a resume may find damaged (DESIGN.md section 3: "work in progress that is
damaged is discarded with an event and redone from the last good point").

A stage asks here whether its checkpoint can be resumed from instead of loading it raw. A checkpoint
that cannot be read whole (truncated, bit rot, a power loss before the data reached the disk) or that
disagrees with the files it describes is deleted, `checkpoint_discarded` is appended to events.jsonl with
the reason, and the stage goes on from the last good point (the start of the stage, or for collect the
last whole episode in the log). A usable one is recorded as `checkpoint_resumed`, with the progress it
holds, so the journal shows what each resume continued from.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mdarqn_cli.protocol.atomic import read_tensors, write_json
from mdarqn_cli.protocol.events import append_event


def _discard(ctx: Any, path: Path, reason: str, **fields: Any) -> None:
    append_event(ctx.run.root, "checkpoint_discarded", day=ctx.day, stage=ctx.stage, file=path.name,
                 reason=reason[:300], **fields)
    path.unlink(missing_ok=True)


def _resumed(ctx: Any, path: Path, **progress: Any) -> None:
    append_event(ctx.run.root, "checkpoint_resumed", day=ctx.day, stage=ctx.stage, file=path.name,
                 progress=progress)


def safetensors_checkpoint(ctx: Any, path: Path, required: Sequence[str] = (),
                           lengths: dict[str, Path] | None = None) -> bool:
    """True when the safetensors checkpoint `path` exists and reads whole, with every key of `required`;
    `lengths` maps a one-element `progress.*` key holding a byte length to the file that must be at least
    that long (learn's metrics.jsonl). A damaged one is discarded (event, file deleted): False."""
    if not path.exists():
        return False
    try:
        tensors = read_tensors(path)
    except Exception as e:  # noqa: BLE001 - whatever the reader says, the file is not a usable checkpoint
        _discard(ctx, path, f"unreadable: {type(e).__name__}: {e}")
        return False
    missing = [k for k in required if k not in tensors]
    if missing:
        _discard(ctx, path, f"incomplete: no {', '.join(missing)}")
        return False
    progress = {k.split(".", 1)[1]: int(v.reshape(-1)[0]) for k, v in tensors.items()
                if k.startswith("progress.") and v.numel() == 1 and not v.dtype.is_floating_point}
    for key, other in (lengths or {}).items():
        want = progress.get(key.split(".", 1)[1], 0)
        have = other.stat().st_size if other.exists() else -1
        if have < want:
            _discard(ctx, path, f"{other.name} holds {max(have, 0)} bytes, the checkpoint counts {want}")
            return False
    _resumed(ctx, path, **progress)
    return True


def _log_prefix_steps(log: Path) -> tuple[int, str | None]:
    """How many leading steps of a (possibly torn) log are whole and in order, and why it stops early."""
    if not log.exists():
        return 0, "the log is missing"
    try:
        from mdarqn_cli.data.logs import InteractionLogReader

        try:
            reader = InteractionLogReader(log, verify=True)
        except TypeError:  # a reader without the verify option
            reader = InteractionLogReader(log)
        with reader:
            records = reader.records()
    except Exception as e:  # noqa: BLE001 - an unreadable log keeps nothing
        return 0, f"unreadable log: {type(e).__name__}: {e}"
    n = 0
    for r in records:
        if r.get("step") != n:
            break
        n += 1
    return n, None


def collect_resume_point(ctx: Any, checkpoint: Path, log: Path, episode_ends: Sequence[int]) -> int:
    """How many whole episodes collect can keep: the count in `checkpoint` (JSON {"episodes": n}), lowered
    to what the partial log really holds. `episode_ends[i]` is the step count after episode i.

    A checkpoint that does not parse is discarded and the log alone decides; a log that holds fewer whole
    steps than the checkpoint counts (torn, damaged, missing) is cut back to its last whole episode (every
    episode ends a chunk, so that prefix is rewritten byte-exactly). Events record both.
    """
    if not checkpoint.exists():
        return 0
    readable = True
    try:
        want = int(json.loads(checkpoint.read_text())["episodes"])
        if not 0 <= want <= len(episode_ends):
            raise ValueError(f"{want} episodes, the day has {len(episode_ends)}")
    except (ValueError, KeyError, TypeError, OSError) as e:
        _discard(ctx, checkpoint, f"unreadable: {type(e).__name__}: {e}")
        readable, want = False, len(episode_ends)
    if want == 0:
        return 0
    steps, why = _log_prefix_steps(log)
    good = 0
    while good < want and episode_ends[good] <= steps:
        good += 1
    if readable and good < want:
        _discard(ctx, checkpoint, why or f"{log.name} holds {steps} whole steps, the checkpoint counts "
                 f"{episode_ends[want - 1]}", kept_episodes=good)
    if good == 0:
        log.unlink(missing_ok=True)
        return 0
    if not readable or good < want:
        write_json(checkpoint, {"episodes": good})  # the last good point, as the stage itself records it
    _resumed(ctx, checkpoint, episodes=good, steps=episode_ends[good - 1])
    return good
