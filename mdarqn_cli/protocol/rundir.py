"""The run directory layout of DESIGN.md section 3, the rule that nothing escapes it, and read-only
questions about what a run directory holds (for report/, sweep/ and cli/, which never open its files by
name): the frozen config, stage states and DONE records, the event journal, the stages' result files.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.events import read_events
from mdarqn_cli.protocol.lock import live_holder

STAGES: tuple[str, ...] = ("collect", "augment", "learn", "update_target", "evaluate")
CAMPAIGN_FILE = "campaign.yaml"
COLLECT_SUMMARY = "summary.json"  # collect/: what the day's interaction steps did
LEARN_METRICS = "metrics.jsonl"  # learn/: one line per logged update
EVAL_METRICS = "metrics.json"  # evaluate/: Table I figures and the live trials


@dataclass(frozen=True)
class StageHistory:
    """What `events.jsonl` says of each (day, stage): the error of a failure (or interruption) not
    followed by a restart, and the seconds of its last finish."""

    failed: dict[tuple[int, str], str]
    seconds: dict[tuple[int, str], float]


def _json(path: Path) -> Any | None:
    """A JSON file's content, or None when it is absent or torn."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


class RunDir:
    """Paths inside one campaign's run directory."""

    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()

    @property
    def campaign_file(self) -> Path:
        return self.root / CAMPAIGN_FILE

    def exists(self) -> bool:
        return self.campaign_file.is_file()

    def day_dir(self, day: int) -> Path:
        return self.root / f"day_{day:02d}"

    def stage_dir(self, day: int, stage: str) -> Path:
        if stage == "testset":
            return self.root / "testset"
        return self.day_dir(day) / stage

    def partial_dir(self, day: int, stage: str) -> Path:
        d = self.stage_dir(day, stage)
        return d.with_name(d.name + ".partial")

    # -- read-only questions (they never take the lock)
    def frozen(self) -> dict[str, Any]:
        """`campaign.yaml` as a mapping (config, version, commit, code fingerprint, fork record)."""
        try:
            frozen = yaml.safe_load(self.campaign_file.read_text())
        except (OSError, yaml.YAMLError) as e:
            raise UserError(f"{self.campaign_file}: unreadable ({e})") from None
        if not isinstance(frozen, dict):
            raise UserError(f"{self.campaign_file}: not a mapping")
        return frozen

    def done(self, day: int, stage: str) -> dict[str, Any] | None:
        """The stage's DONE record (fingerprint, config slice, inputs, outputs, metrics), None if not done."""
        from mdarqn_cli.protocol.engine import read_done  # the engine owns the contract (and imports us)

        return read_done(self.stage_dir(day, stage))

    def stage_state(self, day: int, stage: str) -> str:
        """done / partial / pending, from the directory alone (`stage_history` says which failed)."""
        from mdarqn_cli.protocol.engine import stage_state

        return stage_state(self, day, stage)

    def events(self) -> list[dict[str, Any]]:
        """The event journal's complete records, in order."""
        return [e for e in read_events(self.root) if isinstance(e, dict)]

    def stage_history(self) -> StageHistory:
        """Failures not followed by a restart, and the seconds of each stage's last finish."""
        failed: dict[tuple[int, str], str] = {}
        seconds: dict[tuple[int, str], float] = {}
        for ev in self.events():
            if ev.get("stage") is None or not isinstance(ev.get("day"), int):
                continue
            key = (ev["day"], str(ev["stage"]))
            if ev.get("event") in ("stage_failed", "stage_interrupted"):
                failed[key] = ev.get("error", "")
            elif ev.get("event") == "stage_started":
                failed.pop(key, None)
            elif ev.get("event") == "stage_finished":
                seconds[key] = ev.get("seconds", 0.0)
        return StageHistory(failed, seconds)

    def collect_summary(self, day: int) -> dict[str, Any] | None:
        """The published collect stage's summary of the day's steps (None if absent or unreadable)."""
        s = _json(self.stage_dir(day, "collect") / COLLECT_SUMMARY)
        return s if isinstance(s, dict) else None

    def learn_metrics(self, day: int) -> list[dict[str, Any]]:
        """The published learn stage's metrics lines (a torn last line is skipped)."""
        try:
            lines = (self.stage_dir(day, "learn") / LEARN_METRICS).read_text().splitlines()
        except OSError:
            return []
        out = []
        for line in lines:
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict):
                out.append(rec)
        return out

    def eval_metrics(self, day: int) -> dict[str, Any] | None:
        """The published evaluate stage's metrics (None if absent or unreadable)."""
        m = _json(self.stage_dir(day, "evaluate") / EVAL_METRICS)
        return m if isinstance(m, dict) else None

    def lock_holder(self) -> int | None:
        """The pid holding this campaign's lock, if that process is alive on this host."""
        return live_holder(self.root)

    def inside(self, path: str | Path) -> Path:
        """Resolve `path` relative to the run directory and refuse one that escapes it."""
        p = (self.root / path).resolve()
        if p != self.root and self.root not in p.parents:
            raise UserError(f"{path}: path escapes the run directory {self.root}")
        return p


def find_run(run: str | Path | None) -> RunDir:
    """The campaign: `--run`, else $MDARQN_RUN, else the campaign directory you stand in (or above)."""
    if run is None:
        run = os.environ.get("MDARQN_RUN") or None
    if run is not None:
        rd = RunDir(run)
        if not rd.exists():
            raise UserError(f"{run}: not a campaign directory (no {CAMPAIGN_FILE}); "
                            f"create one with `mdarqn campaign new {run}`")
        return rd
    here = Path.cwd().resolve()
    for d in (here, *here.parents):
        if (d / CAMPAIGN_FILE).is_file():
            return RunDir(d)
    known = sorted(p.parent.name for p in Path("runs").glob(f"*/{CAMPAIGN_FILE}")) if Path("runs").is_dir() else []
    hint = f"; campaigns in runs/: {', '.join(known)}" if known else "; create one with `mdarqn campaign new NAME`"
    raise UserError(f"no campaign given: pass --run DIR or set MDARQN_RUN{hint}")
