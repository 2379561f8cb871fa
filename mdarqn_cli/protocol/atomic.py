"""Crash-safe file writes: temp file, fsync, os.replace (DESIGN.md section 3); bytes, JSON and the
safetensors files that hold tensor state (the agent's `state()`, learn's checkpoint), with their reader."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` so that a reader sees either the old file or the whole new one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:  # a full disk: name the file (write's error names none); the old file is untouched
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror, str(path)) from e
    os.replace(tmp, path)
    fsync_dir(path.parent)


def write_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """Write a flat {name: tensor} dict as a safetensors file (no pickle, no metadata) so that a reader sees
    either the old file or the whole new one; the same tensors always give the same bytes."""
    from safetensors.torch import save_file

    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        save_file(tensors, str(tmp))
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    fsync_dir(path.parent)


def read_tensors(path: Path) -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file `write_tensors` wrote (no pickle)."""
    from safetensors.torch import load_file

    return load_file(str(path))


def write_text(path: Path, text: str) -> None:
    write_bytes(path, text.encode())


def write_json(path: Path, obj: Any) -> None:
    """Canonical JSON (sorted keys, fixed separators): the same object always gives the same bytes."""
    write_text(path, json.dumps(obj, sort_keys=True, indent=1) + "\n")


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))
