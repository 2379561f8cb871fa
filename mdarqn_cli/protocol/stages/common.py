"""What several stages share: the agent built from the frozen config and its state file between stages
(`AGENT_STATE`, the agent's `state()`), the simulated world, and stimulus steering."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import HEIGHT, WIDTH
from mdarqn_cli.protocol.atomic import read_tensors, write_tensors

AGENT_STATE = "state.safetensors"


def agent_slice(cfg: CampaignConfig) -> dict[str, Any]:
    """The config an agent's weights depend on."""
    agent = asdict(cfg.agent)
    for key in ("feature_norm", "input_norm", "dueling"):
        if not agent[key]:  # the paper's network: fingerprints from before the key existed still hold
            del agent[key]
    if agent["fusion_weights"] == "equal":  # likewise the paper's fusion
        del agent["fusion_weights"]
    if agent["downsample"] == 1:  # likewise the paper's full crop
        del agent["downsample"]
    for key in ("weight_average", "average_days"):
        if not agent[key]:  # likewise the paper's acting network
            del agent[key]
    return {"agent": agent, "seed": cfg.seed, "depth_max_mm": cfg.depth_max_mm,
            "precision": resolved_precision(cfg), "device": cfg.device}


def steering_slice(cfg: CampaignConfig) -> dict[str, Any]:
    """The steering config the collect and evaluate stages depend on (paper V-B)."""
    steering = asdict(cfg.steering)
    for key in ("attention", "stimulus"):
        if steering[key]:  # the paper's steering: fingerprints from before the key existed still hold
            del steering[key]
    return steering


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
                           grad_clip=cfg.learn.grad_clip, optimizer=cfg.learn.optimizer,
                           gesture_cost=cfg.learn.gesture_cost,
                           feature_norm=cfg.agent.feature_norm, input_norm=cfg.agent.input_norm,
                           fusion_weights=cfg.agent.fusion_weights, downsample=cfg.agent.downsample,
                           dueling=cfg.agent.dueling, weight_average=cfg.agent.weight_average,
                           average_days=cfg.agent.average_days)


def load_agent(cfg: CampaignConfig, state: Path | None):
    """The campaign's agent: fresh (`build_agent`), then, given a state file (`save_agent`), its `state()`."""
    agent = build_agent(cfg)
    if state is not None:
        agent.load_state(read_tensors(state))
    return agent


def save_agent(agent, work: Path) -> None:
    """A stage's outputs of the agent: its `state()` as `AGENT_STATE` (what the next stage loads)."""
    write_tensors(work / AGENT_STATE, agent.state())


def sim_config(cfg: CampaignConfig) -> SimConfig:
    """The simulated world's settings of the campaign (its `env.sim` section over the defaults)."""
    return SimConfig.from_dict(dict(cfg.env.sim))


def make_sim(cfg: CampaignConfig):
    from mdarqn_cli.envs.sim import SocialInteractionEnv

    return SocialInteractionEnv(sim_config(cfg), failure_penalty=cfg.reward.failure_penalty)


def stimulus_turn(stimuli: dict[str, Any] | None, fov_deg: tuple[float, float]) -> tuple[float, float]:
    """Non-greedy steering (DESIGN section 4): look towards movement, else a sound, else keep still.

    A movement at pixel (x, y) of the 320x240 frame turns the head by the angle that centres it, for a
    camera of `fov_deg` (horizontal, vertical; `SimConfig.fov_deg`).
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
