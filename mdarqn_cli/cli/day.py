"""`mdarqn day run --day N`: the five stages of one day."""

from __future__ import annotations

import typer

from mdarqn_cli.cli.campaign import open_campaign
from mdarqn_cli.cli.common import AcceptCodeOption, QuietOption, RunOption, day_range_hint, emit

app = typer.Typer(help="Run one day of a campaign.", no_args_is_help=True)


@app.command("run")
def run(day: int = typer.Option(..., "--day", "-d", metavar="DAY", help=f"Day number, {day_range_hint()}."),
        run: str = RunOption,
        force: bool = typer.Option(False, "--force", help="Discard this day and every later day, then rerun it."),
        yes: bool = typer.Option(False, "--yes", "-y", help="Do not ask before discarding with --force."),
        quiet: bool = QuietOption, accept_code_change: bool = AcceptCodeOption) -> None:
    """Run collect -> augment -> learn -> update_target -> evaluate for DAY (done stages are skipped)."""
    c = open_campaign(run, quiet, accept_code_change)
    if force and c.day_done(day) and not yes:
        later = [d for d in range(day, c.cfg.days + 1) if c.run.day_dir(d).exists()]
        if not typer.confirm(f"discard days {later} of {c.run.root} and rerun day {day}?", default=False):
            raise typer.Abort()
    if c.day_done(day) and not force:
        emit(f"day {day} is done (use --force to rerun it and discard the later days)", quiet)
        return
    result = c.run_day(day, force=force)
    emit({"day": day, "stages": {s: ("ran" if ran else "skipped") for s, ran in result}}, quiet)
