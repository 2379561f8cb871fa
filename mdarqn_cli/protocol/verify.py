"""`campaign verify`: re-hash every published artifact against its DONE.json and check the fingerprint
chain (DESIGN.md section 3). Reads only; a damaged stage is named with the command that recomputes it."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.engine import DONE, damaged_outputs, expected, redo_command
from mdarqn_cli.protocol.fingerprint import fingerprint
from mdarqn_cli.protocol.rundir import STAGES
from mdarqn_cli.protocol.stages import stage_module


@dataclass
class StageCheck:
    """What `verify` found for one stage: its state, how many outputs it re-hashed, what is wrong."""

    day: int
    stage: str
    state: str  # intact / damaged / partial / pending
    files: int = 0
    problems: list[tuple[str, str]] = field(default_factory=list)  # (file relative to the run, what)
    fix: str | None = None

    @property
    def label(self) -> str:
        return "testset" if self.stage == "testset" else f"day {self.day} {self.stage}"


def verify_campaign(campaign: Any) -> list[StageCheck]:
    """One StageCheck per stage of the campaign (the test set first), in run order."""
    run, cfg = campaign.run, campaign.cfg
    out = [_check(run, cfg, 0, "testset")]
    for day in range(1, cfg.days + 1):
        out.extend(_check(run, cfg, day, s) for s in STAGES)
    return out


def _check(run, cfg, day: int, stage: str) -> StageCheck:
    sdir, partial = run.stage_dir(day, stage), run.partial_dir(day, stage)
    rel = sdir.relative_to(run.root).as_posix()
    done_file = sdir / DONE
    if not done_file.is_file():
        if sdir.exists() or partial.exists():
            return StageCheck(day, stage, "partial")
        return StageCheck(day, stage, "pending")
    check = StageCheck(day, stage, "intact", fix=redo_command(run, day, stage))
    try:
        done = json.loads(done_file.read_text())
        if not isinstance(done, dict) or not isinstance(done.get("outputs"), dict):
            raise ValueError("not a DONE record")
    except ValueError as e:
        check.state, check.problems = "damaged", [(f"{rel}/{DONE}", f"unreadable ({e})")]
        return check
    check.files = len(done["outputs"])
    check.problems = [(f"{rel}/{f}", why) for f, why in damaged_outputs(sdir, done)]
    own = fingerprint(stage, day, done.get("format"), done.get("config", {}), done.get("inputs", {}))
    if own != done.get("fingerprint"):
        check.problems.append((f"{rel}/{DONE}", "its fingerprint does not match its own config and inputs"))
    try:
        fp, _, inputs = expected(run, cfg, stage_module(stage), day)
        if fp != done.get("fingerprint"):
            changed = [k for k, v in inputs.items() if done.get("inputs", {}).get(k) != v]
            why = f"inputs {', '.join(changed)} changed since" if changed else "config or format changed since"
            check.problems.append((f"{rel}/{DONE}", f"fingerprint chain broken: {why}"))
    except UserError as e:
        check.problems.append((f"{rel}/{DONE}", f"fingerprint chain broken: {str(e).split(':')[0]}"))
    if check.problems:
        check.state = "damaged"
    return check


def table(checks: list[StageCheck], width: int = 80) -> list[str]:
    """The verification as text lines: a table within `width` columns, then one line per damaged file."""
    head = f"{'stage':<24} {'state':<8} {'files':>5}  result"
    lines = [head, "-" * min(width, 60)]
    for c in checks:
        result = {"intact": "hashes match DONE.json", "partial": "not done yet", "pending": "-"}.get(c.state)
        if c.state == "damaged":
            result = f"{len(c.problems)} problem{'s' if len(c.problems) > 1 else ''}"
        lines.append(f"{c.label:<24} {c.state:<8} {c.files:>5}  {result}"[:width])
    bad = [c for c in checks if c.state == "damaged"]
    for c in bad:
        for f, why in c.problems:
            lines.append(f"damaged: {f} ({c.label}): {why}")
        lines.append(f"  redo: {c.fix}")
    return lines
