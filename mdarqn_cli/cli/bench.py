"""`mdarqn bench [--json OUT] [--quick] [--learn-day]`: speed against this machine's own peak (issue 6)."""

from __future__ import annotations

from pathlib import Path

import typer


def bench(json_out: Path | None = typer.Option(None, "--json", metavar="FILE", help="Write the results as JSON here."),
          quick: bool = typer.Option(False, "--quick", help="Tiny sizes: checks the benchmark runs (seconds); "
                                                            "the figures are not representative."),
          learn_day: bool = typer.Option(False, "--learn-day", help="Also run and time one paper-scale learn "
                                         "day (800 updates of both streams over 3,750 experiences; 5-10 min "
                                         "on 2 cores).")) -> None:
    """Measure peak matmul, learner updates/s and MFU, decision latency, collection, logs, replay, memory,
    and project a paper-scale campaign's wall time. Prints a table; --json writes every figure."""
    from rich.console import Console
    from rich.table import Table

    from mdarqn_cli.bench.run import run_bench, table

    console = Console(stderr=True)
    res = run_bench(quick=quick, out=json_out, progress=lambda m: console.print(f"[dim]{m}[/dim]"),
                    learn_day=learn_day)
    t = Table(title="mdarqn bench" + (" (quick: not representative)" if quick else ""))
    t.add_column("measure")
    t.add_column("figure")
    for label, fig in table(res):
        t.add_row(label, fig)
    Console().print(t)
    if json_out is not None:
        typer.echo(f"wrote {json_out}")


def register(app: typer.Typer) -> None:
    """Add the top-level `bench` command to the main app."""
    app.command("bench")(bench)
