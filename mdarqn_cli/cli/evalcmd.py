"""`mdarqn eval --day N`: the evaluate stage of a day, and its Table I figures."""

from __future__ import annotations

import json

import typer

from mdarqn_cli.cli.campaign import open_campaign
from mdarqn_cli.cli.common import QuietOption, RunOption, day_range_hint


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_)


def eval_(day: int = typer.Option(None, "--day", "-d", metavar="DAY", help=f"Day to evaluate, {day_range_hint()} "
                                   "(default: the last learned day)."),
          run: str = RunOption, quiet: bool = QuietOption) -> None:
    """Evaluate a day's network: accuracy, TPR, FPR on the test set and the live handshake ratio."""
    c = open_campaign(run, quiet)
    if day is None:
        from mdarqn_cli.protocol.engine import stage_state

        learned = [d for d in range(1, c.cfg.days + 1) if stage_state(c.run, d, "learn") == "done"]
        if not learned:
            from mdarqn_cli.errors import UserError

            raise UserError(f"no day has learned yet: run `mdarqn day run --day 1 --run {c.run.root}` first")
        day = learned[-1]
    _, done = c.run_stage("evaluate", day)
    m = c.run.eval_metrics(day)
    if m is None:
        from mdarqn_cli.errors import DamagedArtifact

        raise DamagedArtifact(f"{c.run.stage_dir(day, 'evaluate')}: its metrics.json is missing or unreadable; "
                              f"run `mdarqn campaign verify --run {c.run.root}`")
    if quiet:
        print(json.dumps({"day": day, **done["metrics"]}))
        return
    typer.echo(f"day {day}")
    for k, v in m["test"].items():
        typer.echo(f"  {k:6s} accuracy {_f(v['accuracy'])}  TPR {_f(v['tpr'])}  FPR {_f(v['fpr'])}  "
                   f"({v['steps']} test steps)")
    lv = m["live"]
    typer.echo(f"  live   handshake ratio {_f(lv['handshake_ratio'])} "
               f"({lv['handshake_success']}/{lv['handshake_attempts']} in {lv['steps']} steps)")


def _f(v: float | None) -> str:
    return "  n/a" if v is None else f"{v:.3f}"
