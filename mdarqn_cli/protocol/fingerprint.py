"""Stage fingerprints: hash of the config slice a stage uses, its inputs' fingerprints and a format
version (DESIGN.md section 3, after DVC's stage lock). Also the code fingerprint frozen per campaign."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Any

from mdarqn_cli.protocol.atomic import canonical_json


def fingerprint(stage: str, day: int, fmt: int, config_slice: dict[str, Any], inputs: dict[str, str]) -> str:
    """sha256 over the canonical JSON of everything that decides a stage's outputs."""
    doc = {"stage": stage, "day": day, "format": fmt, "config": config_slice, "inputs": inputs}
    return hashlib.sha256(canonical_json(doc).encode()).hexdigest()


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 of the package's Python sources: a campaign resumed by other code is refused."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def describe_difference(old: dict[str, Any], new: dict[str, Any], prefix: str = "",
                        ignore_added: bool = False) -> list[str]:
    """Dotted keys whose values differ between two nested dicts, as 'key: old -> new'; with `ignore_added`,
    not the keys that only `new` has."""
    out = []
    for k in sorted(set(old) | set(new)):
        key = f"{prefix}{k}"
        if ignore_added and k not in old:
            continue
        a, b = old.get(k, "<absent>"), new.get(k, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out.extend(describe_difference(a, b, key + ".", ignore_added))
        elif a != b:
            out.append(f"{key}: {a!r} -> {b!r}")
    return out
