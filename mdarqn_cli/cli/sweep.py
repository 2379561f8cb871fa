"""`mdarqn sweep ...`: run a grid of campaigns (Table I, Fig. 5) and watch its progress (DESIGN.md section 7)."""

from __future__ import annotations

import json
from pathlib import Path

import click
import typer
from typer.core import TyperGroup

from mdarqn_cli.cli.common import QuietOption, emit
from mdarqn_cli.sweep import SweepResult, load_spec, member_rows, run_sweep
from mdarqn_cli.sweep.local import default_workers


class _SweepGroup(TyperGroup):
    """`mdarqn sweep SPEC.yaml ...` is short for `mdarqn sweep run SPEC.yaml ...`."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


app = typer.Typer(
    cls=_SweepGroup, no_args_is_help=True,
    help="Run a sweep: one campaign per member of a grid and/or list of overrides over a base config "
         "(a built-in sweep by name: table1 is Table I, penalty is Fig. 5; or a spec file). `mdarqn sweep SPEC` "
         "is short for `mdarqn sweep run SPEC`. Members go to runs/<sweep name>/<member>/ (or --out "
         "DIR/<member>); running the same command again resumes every unfinished member.")

OutOption = typer.Option(None, "--out", "-o", metavar="DIR", help="Sweep directory (default: runs/<sweep name>).",
                         show_default=False)


@app.command("run")
def run(
    spec: Path = typer.Argument(..., metavar="SPEC", help="A built-in sweep (table1, penalty, smoke) or a sweep "
                                "spec YAML file."),
    backend: str = typer.Option("local", "--backend", "-b", metavar="local|ray", help="local (worker processes) "
                                "or ray (needs Ray: pip install 'ray>=2.40')."),
    workers: int = typer.Option(None, "--workers", "-w", metavar="N", help="Local backend: members run at once, "
                                f"each with cores/N torch threads (default: half the cores, here "
                                f"{default_workers()}).", show_default=False),
    address: str = typer.Option(None, "--address", metavar="ADDRESS", help="Ray backend: address of an existing "
                                "cluster: HOST:PORT, ray://HOST:PORT or auto (default: start a local Ray)."),
    out: Path = OutOption,
    retries: int = typer.Option(None, "--retries", metavar="N", help="Attempts after the first for a failing member "
                                "(default: the spec's `retries`, else 2).", show_default=False),
    member: list[str] = typer.Option([], "--member", "-m", metavar="MEMBER", help="Only this member (repeatable)."),
    json_: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    quiet: bool = QuietOption,
) -> None:
    """Create or resume every member; a failing member is retried, then reported, and the others go on.
    Exit code 1 when any member finally failed. --quiet: one JSON line per member attempt, then one with
    the summary."""
    s = load_spec(spec, out)
    if not (json_ or quiet):
        typer.echo(f"sweep {s.name}: {len(s.members)} members in {s.out} ({backend} backend)")
    result = run_sweep(s, backend=backend, workers=workers, address=address, retries=retries,
                       members=member or None, echo=None if (json_ or quiet) else typer.echo,
                       notify=(lambda ev: emit(ev, True)) if quiet else None)
    if quiet:
        emit({"event": "sweep_finished", "sweep": s.name, "out": str(s.out), "ok": result.ok,
              "failed": result.failed, "members": result.rows}, True)
    elif json_:
        print(json.dumps(result.rows, indent=1))
    else:
        _summary(result)
    if not result.ok:
        raise SystemExit(1)  # not typer.Exit: the main app runs click with standalone_mode=False, which drops it


def _summary(result: SweepResult) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"sweep {result.spec.name}: {result.spec.out}")
    for col in ("member", "status", "attempts", "days", "seconds", "peak MiB"):
        t.add_column(col, justify="left" if col in ("member", "status") else "right")
    for r in result.rows:
        t.add_row(r["name"], r["status"] if r["status"] == "done" else "FAILED", str(r["attempts"]),
                  f"{r['days_done']}/{r['days']}", "" if r["seconds"] is None else f"{r['seconds']:.0f}",
                  "" if r["peak_rss_mb"] is None else f"{r['peak_rss_mb']:.0f}")
    console = Console()
    console.print(t)
    for r in result.rows:  # below the table, so that the table fits 80 columns whatever the error says
        if r["status"] != "done":
            console.print(f"{r['name']}: {r['error']} (log: {r['log']})", overflow="fold", markup=False,
                          highlight=False)
    n_bad = len(result.failed)
    typer.echo(f"{len(result.rows) - n_bad} done, {n_bad} failed"
               + (f"; rerun the same command to resume: {', '.join(result.failed)}" if n_bad else ""))


#: One character per day in `sweep status`: done, the letter of the stage a day is in, failed, not started.
DAY_CHAR = {"done": "#", "-": "-", "collect": "c", "augment": "a", "learn": "l", "update_target": "u",
            "evaluate": "e"}
DAY_LEGEND = ("days: # done, - not started, ! failed; a day in progress shows its stage:\n"
              "  c collect, a augment, l learn, u update_target, e evaluate (--wide: more)")


def day_chars(cells: list[str]) -> str:
    """`###l----------`: a member's days as one character each (see DAY_LEGEND)."""
    return "".join("!" if c.startswith("FAILED") else DAY_CHAR.get(c, "?") for c in cells)


@app.command("status")
def status(spec: Path = typer.Argument(..., metavar="SPEC", help="A built-in sweep's name or a sweep spec YAML."),
           out: Path = OutOption,
           json_: bool = typer.Option(False, "--json", help="Machine-readable."),
           wide: bool = typer.Option(False, "--wide", help="One column per day (done, the stage a day is in, "
                                     "FAILED:<stage>); the default fits 80 columns.")) -> None:
    """Members x days: done, the stage a day is in, FAILED:<stage>, or - (not started)."""
    s = load_spec(spec, out)
    rows = member_rows(s)
    if json_:
        print(json.dumps(rows, indent=1))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"sweep {s.name}: {s.out}")
    t.add_column("member")
    t.add_column("state")
    t.add_column("days", justify="right")
    n_days = max(r["days_total"] for r in rows)
    if wide:
        for d in range(1, n_days + 1):
            t.add_column(str(d))
    else:
        t.add_column("1.." + str(n_days), no_wrap=True)
    for r in rows:
        cells = r["cells"] + [""] * (n_days - len(r["cells"]))
        state = r["state"] + (f": {r['error']}" if r["error"] else "")
        t.add_row(r["name"], state, f"{r['days_done']}/{r['days_total']}",
                  *(cells if wide else [day_chars(r["cells"])]))
    if wide:
        Console(width=max(100, 40 + 8 * len(rows[0]["cells"]))).print(t)
        return
    Console().print(t)
    typer.echo(DAY_LEGEND)
