"""`mdarqn stage run STAGE --day N`: one stage of one day."""

from __future__ import annotations

import typer

from mdarqn_cli.cli.campaign import open_campaign
from mdarqn_cli.cli.common import AcceptCodeOption, QuietOption, RunOption, day_range_hint, emit
from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.rundir import STAGES

app = typer.Typer(help="Run a single stage.", no_args_is_help=True)


@app.command("run")
def run(stage: str = typer.Argument(..., metavar="STAGE", help=f"One of: {', '.join(STAGES)}."),
        day: int = typer.Option(..., "--day", "-d", metavar="DAY", help=f"Day number, {day_range_hint()}."),
        run: str = RunOption,
        quiet: bool = QuietOption, accept_code_change: bool = AcceptCodeOption) -> None:
    """Run STAGE of DAY; its inputs (upstream stages) must be done."""
    if stage not in STAGES:
        raise UserError(f"unknown stage {stage!r}: expected one of {', '.join(STAGES)}")
    c = open_campaign(run, quiet, accept_code_change)
    ran, done = c.run_stage(stage, day)
    emit({"day": day, "stage": stage, "ran": ran, "metrics": done.get("metrics")}, quiet)
