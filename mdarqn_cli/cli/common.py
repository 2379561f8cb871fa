"""Options and helpers the command groups share: picking the campaign, progress bars, quiet mode."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from typing import Any

import typer

from mdarqn_cli.cli.logprogress import LogProgress

RunOption = typer.Option(None, "--run", "-r", metavar="RUN", help="Campaign directory, e.g. runs/paper (default: "
                         "$MDARQN_RUN, else the campaign directory you stand in).", show_default=False)
AcceptCodeOption = typer.Option(False, "--accept-code-change", help="Go on although the installed code differs "
                                "from the code the campaign was frozen with (recorded in events.jsonl).")
QuietOption = typer.Option(False, "--quiet", "-q", help="No progress output; JSON lines on stdout for scripts. "
                           "(Without it: bars in a terminal, else a line every $MDARQN_PROGRESS_SECONDS, default 30, "
                           "and one per finished stage.)")


class RichProgress:
    """A progress-bar factory for stages: `with factory(label, total=n, completed=k) as bar: bar.advance()`.

    In a terminal, rich bars; with stderr not a terminal (a cluster job, `> log 2>&1`), plain lines every
    $MDARQN_PROGRESS_SECONDS (default 30) and one line per finished stage; `quiet`: nothing.
    """

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.log = None if quiet or sys.stderr.isatty() else LogProgress()

    def stage_finished(self, day: int, stage: str, seconds: float, metrics: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.stage_finished(day, stage, seconds, metrics)

    @contextmanager
    def __call__(self, label: str, total: int, completed: int = 0):
        if self.quiet:
            yield _Silent()
            return
        if self.log is not None:
            with self.log(label, total, completed) as bar:
                yield bar
            return
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), _RateColumn(),
                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
        with Progress(*cols, transient=False) as p:
            task = p.add_task(label, total=total, completed=completed)
            yield _Bar(p, task)


def _rate_column_class():
    from rich.progress import ProgressColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        """Items per second of the running task."""

        def render(self, task) -> Text:
            return Text(f"{task.speed:6.1f}/s" if task.speed else "     -/s")

    return RateColumn


def _RateColumn():  # noqa: N802
    return _rate_column_class()()


class _Silent:
    def advance(self, n: int = 1) -> None:
        return None


class _Bar:
    def __init__(self, p, task):
        self.p, self.task = p, task

    def advance(self, n: int = 1) -> None:
        self.p.advance(self.task, n)


def emit(obj: Any, quiet: bool) -> None:
    """A result: a JSON line when quiet, else a readable line."""
    if quiet:
        print(json.dumps(obj, sort_keys=True))
    else:
        typer.echo(obj if isinstance(obj, str) else json.dumps(obj, indent=1, sort_keys=True))


def day_range_hint() -> str:
    """`1..N` of the campaign at hand ($MDARQN_RUN or the directory you stand in) for --help, else in words."""
    try:
        import yaml

        from mdarqn_cli.protocol.rundir import find_run

        run = find_run(None)
        days = int(yaml.safe_load(run.campaign_file.read_text())["config"]["days"])
        return f"1..{days} in {run.root.name}"
    except Exception:  # help must never fail: no campaign at hand, or an unreadable one
        return "1..the campaign's days (`mdarqn campaign status --run RUN` lists them)"
