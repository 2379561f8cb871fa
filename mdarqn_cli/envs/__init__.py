"""Environments (DESIGN.md section 5). Importing this package registers `mdarqn/SocialInteraction-v0`;
MuJoCo itself is imported only when the simulated environment is made."""

from __future__ import annotations

import gymnasium as gym

SIM_ENV_ID = "mdarqn/SocialInteraction-v0"

if SIM_ENV_ID not in gym.registry:
    gym.register(id=SIM_ENV_ID, entry_point="mdarqn_cli.envs.sim.env:SocialInteractionEnv")
