"""The device a campaign learns on: checked where it is chosen, and moved only with a journal entry.

`device` is part of every agent stage's fingerprint (`stages/common.py: agent_slice`: collect, learn,
update_target, evaluate; augment through its collect input), because fp32 results on CPU and CUDA are
not bit-identical. The test set's fingerprint does not hold it. So a campaign changes device only while
none of its agent stages is done, or by discarding the days that hold them (`discard=True`); to keep
finished days, fork the campaign from the next day with `--set device=...` instead.
"""

from __future__ import annotations

import shutil
from typing import Any

import yaml

from mdarqn_cli.errors import UserError

#: How to get a torch that has CUDA (the CPU wheels on PyPI's default index have none).
CUDA_INSTALL = ("install a CUDA build of torch: `pip install torch==2.13.0 --index-url "
                "https://download.pytorch.org/whl/cuXYZ` (cuXYZ: a CUDA version your driver supports, see pytorch.org)")
AGENT_STAGES = ("collect", "augment", "learn", "update_target", "evaluate")


def device_problem(device: str) -> str | None:
    """Why `device` cannot run here (torch without CUDA, no such GPU), or None when it can."""
    if not device.startswith("cuda"):
        return None
    import torch

    if not torch.cuda.is_available():
        return f"this torch ({torch.__version__}) has no usable CUDA"
    index = device.partition(":")[2]
    if index and (not index.isdigit() or int(index) >= torch.cuda.device_count()):
        return f"this machine has {torch.cuda.device_count()} CUDA device(s), cuda:0 upwards"
    return None


def check_device(device: str) -> None:
    """Refuse a device this machine cannot run, in one line that says what to do."""
    problem = device_problem(device)
    if problem:
        raise UserError(f"--device {device}: {problem}; {CUDA_INSTALL}, or use --device cpu")


def set_device(campaign: Any, device: str, *, discard: bool = False) -> dict[str, Any]:
    """Change the frozen device of `campaign` (a `protocol.campaign.Campaign`) and journal it.

    Work in progress of agent stages (`<stage>.partial/`, made on the old device) is discarded so no stage
    mixes devices. Done agent stages are refused unless `discard`, which removes their days (from the
    first such day on). Returns what changed (also the `device_changed` event's fields).
    """
    from mdarqn_cli.config import from_dict
    from mdarqn_cli.protocol.atomic import write_text
    from mdarqn_cli.protocol.engine import stage_state
    from mdarqn_cli.protocol.events import append_event

    run, old = campaign.run, campaign.cfg.device
    data = campaign.cfg.to_dict()
    data["device"] = device
    cfg = from_dict(data)  # the same validation as `campaign new`
    check_device(device)
    if device == old:
        return {"old": old, "new": device, "changed": False, "discarded_days": [], "discarded_partial": []}
    with campaign.locked():
        done_days = [d for d in range(1, cfg.days + 1)
                     if any(stage_state(run, d, s) == "done" for s in AGENT_STAGES)]
        discarded_days: list[int] = []
        if done_days and not discard:
            first_open = next((d for d in range(1, cfg.days + 1) if not campaign.day_done(d)), None)
            keep = (f"keep them and go on from day {first_open} on {device} with `mdarqn campaign fork "
                    f"{run.root} NEW --from-day {first_open} --set device={device}`, or "
                    if first_open and first_open > 1 else "")
            raise UserError(f"{run.root}: days {done_days[0]}..{done_days[-1]} have stages done on {old}, and "
                            f"the device is part of their fingerprints; {keep}discard them with "
                            f"`mdarqn campaign set-device --run {run.root} {device} --discard`")
        if done_days:
            discarded_days = campaign.discard_from(done_days[0])
        partial = sorted(p for p in run.root.glob("day_*/*.partial") if p.is_dir())
        for p in partial:
            shutil.rmtree(p)
        from mdarqn_cli.protocol.campaign import config_fingerprint

        frozen = dict(campaign.frozen)
        frozen["config"] = cfg.to_dict()
        frozen["config_fingerprint"] = config_fingerprint(cfg)  # a change through the front door, not an edit
        write_text(run.campaign_file, yaml.safe_dump(frozen, sort_keys=True))
        change = {"old": old, "new": device, "changed": True, "discarded_days": discarded_days,
                  "discarded_partial": [p.relative_to(run.root).as_posix() for p in partial]}
        append_event(run.root, "device_changed", **{k: v for k, v in change.items() if k != "changed"})
    campaign.cfg, campaign.frozen = cfg, frozen
    return change
