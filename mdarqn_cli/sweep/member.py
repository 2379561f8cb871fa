"""One sweep member's work, run inside a worker process (local or Ray): create or resume its campaign.

A member is an ordinary campaign (DESIGN.md section 7), so its run is `Campaign.new` when its directory
is empty, else `Campaign.open` + `resume`, which continues from the last in-stage checkpoint. That is
what makes a retried member (its worker killed, the machine rebooted) pick up where it stopped.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# MuJoCo reads this when first imported (FACTS.md): a worker renders offscreen through EGL.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from mdarqn_cli.protocol.events import append_event  # noqa: E402

KILL_ENV = "MDARQN_SWEEP_TEST_KILL"
EVENTS = "sweep_events.jsonl"


def append_sweep_event(out: str | Path, event: str, **fields: Any) -> None:
    """One JSON line in `<out>/sweep_events.jsonl` (lines from several workers stay whole)."""
    append_event(Path(out), event, journal=EVENTS, **fields)


def where() -> dict[str, Any]:
    """The machine this process runs on: its host name, and the Ray node (id and IP) inside a Ray worker."""
    info: dict[str, Any] = {"host": socket.gethostname()}
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        ctx = ray.get_runtime_context()
        info.update(node_id=ctx.get_node_id(), node_ip=ray.util.get_node_ip_address())
    return info


class _KillOnce:
    """Test hook: SIGKILL this process at the n-th progress tick of its first attempt, as a crash would.

    The marker file is written (and fsynced) before the kill, so the retried attempt runs normally.
    """

    def __init__(self, after: int, marker: Path):
        self.left, self.marker = after, marker

    @contextmanager
    def __call__(self, label: str, total: int, completed: int = 0):
        yield self

    def advance(self, n: int = 1) -> None:
        self.left -= n
        if self.left <= 0:
            fd = os.open(self.marker, os.O_WRONLY | os.O_CREAT, 0o644)
            os.fsync(fd)
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)


def spec_difference(frozen: dict[str, Any], spec: dict[str, Any]) -> list[str]:
    """How a member's frozen config differs from what the spec asks now (empty: the same campaign).

    `precision: auto` in the spec matches whatever `campaign new` froze it as (bf16 or fp32 on the machine
    that created the member): otherwise no sweep with `auto` could be resumed.
    """
    from mdarqn_cli.protocol.fingerprint import describe_difference

    if spec.get("precision") == "auto":
        spec = {**spec, "precision": frozen.get("precision")}
    return describe_difference(frozen, spec) if frozen != spec else []


def run_member(job: dict[str, Any]) -> dict[str, Any]:
    """Create or resume one member's campaign to its last day.

    `job`: name, run (directory), config (the resolved config as a dict), out (the sweep directory),
    sweep_run (an id of this sweep invocation), threads (torch threads, or None), kill_after (test hook).
    Returns a result record. A user error (a config that no longer matches the frozen one, code that
    changed, a campaign locked by another process) is returned as a final failure: retrying cannot fix
    it. Any other exception propagates, so the caller retries the member.
    """
    from mdarqn_cli.config import from_dict
    from mdarqn_cli.errors import UserError
    from mdarqn_cli.protocol.campaign import Campaign
    from mdarqn_cli.protocol.rundir import RunDir

    name, run = job["name"], Path(job["run"])
    t0 = time.monotonic()
    here = where()
    append_sweep_event(job["out"], "member_attempt", member=name, pid=os.getpid(), sweep_run=job["sweep_run"],
                       **here)
    if job.get("threads"):
        import torch

        torch.set_num_threads(int(job["threads"]))
    try:
        cfg = from_dict(job["config"])
        if RunDir(run).exists():
            c = Campaign.open(run)
            diff = spec_difference(c.cfg.to_dict(), cfg.to_dict())
            if diff:
                raise UserError(f"member {name}: {run} was frozen with another config ({'; '.join(diff[:3])}); "
                                f"the spec changed: give the member another name or another --out")
        else:
            c = Campaign.new(run, cfg)
        c.quiet = True
        marker = Path(job["out"]) / "logs" / f"{name}.killed"
        if job.get("kill_after") and not marker.exists():
            c.progress = _KillOnce(int(job["kill_after"]), marker)
        ran = c.resume()
        days_done = sum(c.day_done(d) for d in range(1, c.cfg.days + 1))
    except UserError as e:
        return {"name": name, "status": "failed", "final": True, "error": str(e).splitlines()[0],
                "seconds": round(time.monotonic() - t0, 3)}
    except BaseException:
        log = Path(job["out"]) / "logs" / f"{name}.log"
        with open(log, "a") as f:
            f.write(traceback.format_exc())
        raise
    import resource

    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB
    return {"name": name, "status": "done", "days_run": ran, "days_done": days_done, "days": c.cfg.days,
            "seconds": round(time.monotonic() - t0, 3), "peak_rss_mb": round(peak_mb, 1), "node": here}
