"""The run directory layout of DESIGN.md section 3, and the rule that nothing escapes it."""

from __future__ import annotations

import os
from pathlib import Path

from mdarqn_cli.errors import UserError

STAGES: tuple[str, ...] = ("collect", "augment", "learn", "update_target", "evaluate")
CAMPAIGN_FILE = "campaign.yaml"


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
