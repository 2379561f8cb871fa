"""`mdarqn report RUN|SWEEP`: the results of a campaign or a sweep as report/index.html and index.md."""

from __future__ import annotations

from pathlib import Path

import typer

HELP = ("Write PATH/report/index.html (self-contained, figures beside it) and index.md.\n\n"
        "A campaign gets per-day collection (beside the real robot's days), learning and evaluation tables "
        "and figures, and Fig. 3/4-style decision panels. A sweep (a folder of campaigns) gets Table I "
        "beside the paper's and, where the failure penalty varies, Fig. 5. Works on a campaign in progress.")


def report(
    path: Path = typer.Argument(..., metavar="PATH", help="A campaign's run directory (runs/paper), or a sweep's "
                                "folder of campaigns (runs/table1)."),
    out: Path = typer.Option(None, "--out", "-o", metavar="DIR", help="Where to write the page (default "
                             "PATH/report)."),
    open_: bool = typer.Option(False, "--open", help="Open the page in a web browser afterwards."),
) -> None:
    """Write PATH/report/index.html (self-contained, figures beside it) and index.md.

    A campaign gets per-day collection (beside the real robot's days), learning and evaluation tables and
    figures, and Fig. 3/4-style decision panels; a sweep gets Table I beside the paper's and Fig. 5.
    Works on a campaign in progress.
    """
    from mdarqn_cli.report import report as build

    page = build(path, out)
    typer.echo(f"wrote {page} (and {page.with_suffix('.md').name})")
    if open_:
        import webbrowser

        webbrowser.open(page.resolve().as_uri())


def register(app: typer.Typer) -> None:
    """Add `report` as a top-level command of the main app."""
    app.command("report", help=HELP)(report)
