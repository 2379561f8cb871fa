"""What several stages share: building the agent and the environment from the frozen config."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.constants import HEIGHT, WIDTH

AGENT_STATE = "state.safetensors"


def agent_slice(cfg: CampaignConfig) -> dict[str, Any]:
    """The config an agent's weights depend on."""
    return {"agent": asdict(cfg.agent), "seed": cfg.seed, "depth_max_mm": cfg.depth_max_mm,
            "precision": resolved_precision(cfg), "device": cfg.device}


def resolved_precision(cfg: CampaignConfig) -> str:
    """`auto` is bf16 where the processor has bf16 matrix units, fp32 otherwise (issue 6)."""
    if cfg.precision != "auto":
        return cfg.precision
    if cfg.device.startswith("cuda"):
        import torch

        return "bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "fp32"
    from mdarqn_cli.hardware import cpu_has_bf16

    return "bf16" if cpu_has_bf16() else "fp32"


def build_agent(cfg: CampaignConfig):
    """A fresh agent, its weights initialised from the campaign seed (the day-1 network)."""
    import torch

    from mdarqn_cli.agent.agent import DualStreamAgent
    from mdarqn_cli.seeding import int_seed_for

    torch.use_deterministic_algorithms(True)
    return DualStreamAgent(model=cfg.agent.model, attention=cfg.agent.attention,
                           streams=tuple(cfg.agent.streams), fusion=cfg.agent.fusion,
                           q_head_relu=cfg.agent.q_head_relu, loss_steps=cfg.agent.loss_steps,
                           lr=cfg.learn.lr, gamma=cfg.learn.gamma, device=cfg.device,
                           precision=resolved_precision(cfg), seed=int_seed_for(cfg.seed, 0, "init"),
                           rms_decay=cfg.learn.rms_decay, rms_eps=cfg.learn.rms_eps,
                           grad_clip=cfg.learn.grad_clip)


def save_agent_state(agent, path: Path) -> None:
    from safetensors.torch import save_file

    tensors = {k: v.detach().contiguous().cpu() for k, v in agent.full_state().items()}
    save_file(tensors, str(path))


def load_agent_state(agent, path: Path) -> None:
    """Load a checkpoint written by `save_agent_state` (safetensors: no pickles)."""
    from safetensors.torch import load_file

    agent.load_full_state(load_file(str(path)))


def load_agent(cfg: CampaignConfig, state: Path | None):
    agent = build_agent(cfg)
    if state is not None:
        load_agent_state(agent, state)
    return agent


def make_sim(cfg: CampaignConfig):
    from mdarqn_cli.envs.sim import SimConfig, SocialInteractionEnv

    return SocialInteractionEnv(SimConfig.from_dict(dict(cfg.env.sim)),
                                failure_penalty=cfg.reward.failure_penalty)


def stimulus_turn(stimuli: dict[str, Any] | None,
                  fov_deg: tuple[float, float] = (57.0, 44.0)) -> tuple[float, float]:
    """Non-greedy steering (DESIGN section 4): look towards movement, else a sound, else keep still.

    A movement at pixel (x, y) of the 320x240 frame turns the head by the angle that centres it.
    """
    if not stimuli:
        return 0.0, 0.0
    mv = stimuli.get("movement")
    if mv is not None:
        x, y = float(mv[0]), float(mv[1])
        yaw = -(x - WIDTH / 2) / WIDTH * math.radians(fov_deg[0])
        pitch = -(y - HEIGHT / 2) / HEIGHT * math.radians(fov_deg[1])  # pitch > 0 looks up
        return yaw, pitch
    snd = stimuli.get("sound")
    if snd is not None and snd.get("direction") is not None:
        return float(snd["direction"]), 0.0
    return 0.0, 0.0


def steering_maps(attention: dict[str, Any] | None, stream: str):
    """The attention maps that steer (paper V-B): the configured stream's, else any stream's; None for MDQN."""
    if not attention:
        return None
    if attention.get(stream) is not None:
        return attention[stream]
    return next((a for a in attention.values() if a is not None), None)
