"""`mdarqn demo`: a fresh scaled-down 14-day campaign in the simulated world, its report and summary."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from mdarqn_cli.cli.common import RichProgress


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)


def demo(config: str = typer.Option("quick", "--config", "-c", metavar="NAME|FILE",
                                    help="The campaign to run: a built-in experiment or a YAML file (default: "
                                    "quick, the scaled-down 14-day campaign)."),
         out: Path = typer.Option(None, "--out", metavar="DIR", help="Run directory (default: "
                                  "./runs/demo-<time>, under the folder you run it from)."),
         quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars.")) -> None:
    """Create and run a fresh campaign end to end, write its report and print a Table I-style summary."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.campaign import Campaign
    from mdarqn_cli.report import report

    cfg = resolve(config)
    run = out or Path("runs") / time.strftime("demo-%Y%m%d-%H%M%S")
    c = Campaign.new(run, cfg)
    c.progress, c.quiet = RichProgress(quiet), quiet
    typer.echo(f"demo campaign {c.run.root} ({cfg.days} days, {config})")
    t0 = time.monotonic()
    c.resume()
    page = report(c.run.root)
    typer.echo(summary(c))
    from mdarqn_cli.report.rundata import read_run
    from mdarqn_cli.report.summary import campaign_summary, learning_verdict

    run_data = read_run(c.run.root)
    s = campaign_summary(run_data)
    typer.echo(baselines_lines(s))
    verdict = learning_verdict(run_data, s["baselines"])
    if verdict:
        typer.echo("\n" + verdict)
    typer.echo(f"\n{cfg.days} days in {time.monotonic() - t0:.0f} s. Artifacts: {c.run.root}\n"
               f"Report: {page}\nStatus: mdarqn campaign status --run {c.run.root}")


def summary(c) -> str:
    """Per day: collection, then Table I figures of the fused greedy policy and the live handshake ratio."""
    lines = ["day  steps  hs ok/fail  accuracy   TPR    FPR   hs ratio (live)"]
    for d in range(1, c.cfg.days + 1):
        m, s = c.run.eval_metrics(d), c.run.collect_summary(d)
        if m is None or s is None:
            continue
        f, lv = m["test"]["fused"], m["live"]
        lines.append(f"{d:3d}  {s['steps']:5d}  {s['handshake_success']:4d}/{s['handshake_failure']:<5d} "
                     f"{_f(f['accuracy'])}  {_f(f['tpr'])}  {_f(f['fpr'])}  {_f(lv['handshake_ratio'])} "
                     f"({lv['handshake_success']}/{lv['handshake_attempts']})")
    return "\n".join(lines)


def baselines_lines(s: dict) -> str:
    """The campaign's last evaluated day beside the baselines, the ceiling and the paper (`campaign_summary`)."""
    from mdarqn_cli.report.summary import summary_table

    t = summary_table(s)
    width = max(len(r[0]) for r in t.rows)
    lines = ["", f"{'':{width}}  " + "  ".join(f"{c:>15}" for c in t.columns[1:])]
    lines += [f"{r[0]:{width}}  " + "  ".join(f"{v:>15}" for v in r[1:]) for r in t.rows]
    return "\n".join(lines)


def _f(v: float | None) -> str:
    return "   n/a" if v is None else f"{v:6.3f}"
