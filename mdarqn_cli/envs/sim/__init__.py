"""The simulated public place (MuJoCo): `SocialInteractionEnv` (DESIGN.md section 5), and `SimConfig`
re-exported from `mdarqn_cli.config_sim`, which owns the world's schema.

`SocialInteractionEnv` is imported on first use, so that reading a config does not load MuJoCo or GL.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

# MuJoCo picks its GL backend when first imported, by any module of this package (FACTS.md: EGL).
os.environ.setdefault("MUJOCO_GL", "egl")

from mdarqn_cli.config_sim import LAYOUTS, SimConfig  # noqa: E402

if TYPE_CHECKING:
    from mdarqn_cli.envs.sim.env import SocialInteractionEnv

__all__ = ["LAYOUTS", "SimConfig", "SocialInteractionEnv"]


def __getattr__(name: str) -> Any:
    if name == "SocialInteractionEnv":
        from mdarqn_cli.envs.sim.env import SocialInteractionEnv

        return SocialInteractionEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
