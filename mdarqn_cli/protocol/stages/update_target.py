"""Stage `update_target`: copy the online network into the target network, once per day (DESIGN.md section 4).

Reads learn's agent state file, writes its own (the agent's `state()` after the copy) and the target
weights files."""

from __future__ import annotations

from typing import Any

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.protocol.stages.common import AGENT_STATE, agent_slice, load_agent, save_agent

NAME = "update_target"
FORMAT = 1


def config_slice(cfg: CampaignConfig, day: int) -> dict[str, Any]:
    return agent_slice(cfg)


def inputs(day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]:
    return {"learn": (day, "learn")}


def run(ctx) -> dict[str, Any]:
    agent = load_agent(ctx.cfg, ctx.input("learn") / AGENT_STATE)
    agent.sync_target()
    save_agent(agent, ctx.work)
    agent.save_weights(str(ctx.work / "target"), which="target")
    return {"synced": True}
