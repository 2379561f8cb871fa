"""`mdarqn dataset`: look into interaction logs, recover killed ones, import the authors' layout."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mdarqn_cli.constants import ACTIONS
from mdarqn_cli.errors import UserError

app = typer.Typer(help="Interaction logs (MCAP): info, recover, import-deephri.", no_args_is_help=True)


def _existing(path: Path) -> Path:
    if not path.exists():
        raise UserError(f"{path}: no such file")
    return path


@app.command("info")
def info(log: Path = typer.Argument(..., metavar="LOG", help="An interaction log (.mcap)."),
         as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON.")) -> None:
    """Days, steps, action counts, rewards, handshake successes and failures, duration, completeness."""
    from mdarqn_cli.data.logs import dataset_info

    s = dataset_info(_existing(log))
    if as_json:
        typer.echo(json.dumps(s, indent=2, sort_keys=True))
        return
    if s["complete"]:
        state = "complete"
    else:
        why = f"{s['lost_chunks']} damaged chunk(s)" if s["lost_chunks"] else "cut short, no footer"
        state = f"incomplete ({why}; `mdarqn dataset recover` writes an indexed copy)"
    typer.echo(f"{log}: {s['steps']} steps over {len(s['days'])} day(s) {s['days']}, {state}")
    for line in _extent_lines(s):
        typer.echo(line)
    typer.echo("actions: " + ", ".join(f"{n} {a}" for a, n in zip(ACTIONS, s["actions"], strict=True)))
    typer.echo(f"handshakes: {s['handshake_successes']} successful, {s['handshake_failures']} failed; "
               f"reward {s['reward']:.3f}; duration {s['duration_s']:.1f} s"
               + ("; logged-only" if s["logged_only"] else ""))
    for d, v in s["per_day"].items():
        typer.echo(f"  day {d}: {v['steps']} steps {v['actions']}, {v['handshake_successes']}/"
                   f"{v['handshake_failures']} handshakes, {v['episodes']} episode(s)")


@app.command("recover")
def recover(log: Path = typer.Argument(..., metavar="LOG", help="A log cut short by a crash."),
            out: Path = typer.Argument(..., metavar="OUT", help="Where to write the complete, indexed copy.")) -> None:
    """Rewrite every complete step of LOG into a complete, indexed OUT."""
    from mdarqn_cli.data.logs import InteractionLogReader, extent, write_recovered

    if out.exists():
        raise UserError(f"{out}: exists; choose a new output path")
    with InteractionLogReader(_existing(log), verify=True) as reader:
        for line in _extent_lines(extent(reader)):
            typer.echo(f"{log}: {line}")
        n = write_recovered(reader, out)
    typer.echo(f"{out}: {n} steps recovered")


def _extent_lines(s: dict) -> list[str]:
    """Where an incomplete log's readable part ends, and each damaged chunk (from `extent`)."""
    lines = [f"damaged at byte {off}: {why}" for off, why in s["damaged"]]
    if s["stopped_at"] is not None:
        lines.append(f"readable up to byte {s['stopped_at']}: {s['stop_reason']}")
    return lines


@app.command("import-deephri")
def import_deephri(src: Path = typer.Argument(..., metavar="SRC", help="The authors' layout: Depth/ep<N>/, "
                                               "[RGB/ep<N>/], action_history.dat, reward_history.dat."),
                   out: Path = typer.Argument(..., metavar="OUT", help="The interaction log to write (.mcap)."),
                   days: str = typer.Option("", "--days", metavar="DAYS",
                                            help="Days to import: 1,2 or 1-3 (default all 14)."),
                   limit_steps: int = typer.Option(None, "--limit-steps", min=1, metavar="N",
                                                   help="Import only the first N steps of each day."),
                   failure_penalty: float = typer.Option(0.1, "--failure-penalty", metavar="PENALTY",
                                                         help="Reward of a failed handshake is minus this.")
                   ) -> None:
    """Import the authors' released dataset layout into a logged-only interaction log."""
    from mdarqn_cli.data.deephri import import_deephri as run_import
    from mdarqn_cli.data.deephri import parse_days

    if out.exists():
        raise UserError(f"{out}: exists; choose a new output path")
    report = run_import(src, out, parse_days(days), limit_steps, failure_penalty=failure_penalty)
    for w in report["warnings"]:
        typer.echo(f"warning: {w}", err=True)
    typer.echo(f"{out}: {report['steps']} steps of day(s) {report['days']}")
