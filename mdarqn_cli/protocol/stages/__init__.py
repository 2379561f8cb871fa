"""One module per stage: collect -> augment -> learn -> update_target -> evaluate (+ the test set)."""

from __future__ import annotations

from types import ModuleType


def stage_module(name: str) -> ModuleType:
    """The module implementing stage `name` (imported lazily: MuJoCo and torch are heavy)."""
    import importlib

    if name not in ("collect", "augment", "learn", "update_target", "evaluate", "testset"):
        raise KeyError(name)
    return importlib.import_module(f"mdarqn_cli.protocol.stages.{name}")
