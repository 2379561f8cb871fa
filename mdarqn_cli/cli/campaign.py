"""`mdarqn campaign ...`: create, run, resume and inspect a 14-day campaign (DESIGN.md section 3)."""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path
from typing import Any

import typer

from mdarqn_cli.cli.common import AcceptCodeOption, QuietOption, RichProgress, RunOption
from mdarqn_cli.cli.verify import verify as verify_command
from mdarqn_cli.config import Ablation, builtin_names, resolve, to_yaml
from mdarqn_cli.protocol.campaign import Campaign
from mdarqn_cli.protocol.rundir import STAGES, find_run

app = typer.Typer(help="Create, run, resume and inspect campaigns.", no_args_is_help=True)


def campaign_path(name: str) -> Path:
    """A bare NAME means runs/NAME; anything with a slash is a directory."""
    return Path(name) if ("/" in name or name.startswith(".")) else Path("runs") / name


def open_campaign(run: str | None, quiet: bool, accept_code_change: bool = False) -> Campaign:
    c = Campaign.open(find_run(run), accept_code_change=accept_code_change)
    c.progress, c.quiet = RichProgress(quiet), quiet
    return c


@app.command("new")
def new(
    name: str = typer.Argument(..., metavar="NAME", help="Campaign name (created under runs/) or a directory "
                               "path, e.g. runs/paper."),
    config: str = typer.Option(None, "--config", "-c", metavar="NAME|FILE", help="A built-in experiment ("
                               f"{', '.join(n for n in builtin_names() if '/' not in n)}, ablations/NAME) or a "
                               "YAML file (default: the paper's protocol "
                               "with built-in defaults)."),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", help="Override a key: --set learn.lr=0.0001 "
                                   "(repeatable)."),
    augment: bool = typer.Option(None, "--augment/--no-augment", help="Ablate the crop/mirror augmentation."),
    attention: bool = typer.Option(None, "--attention/--no-attention", help="Ablate attention (uniform beta)."),
    model: str = typer.Option(None, "--model", metavar="mdarqn|mdqn", help="mdarqn (recurrent attention) or "
                              "mdqn (the baseline)."),
    streams: str = typer.Option(None, "--streams", metavar="STREAMS", help="gray,depth (default both) or a "
                                "single stream."),
    penalty: float = typer.Option(None, "--penalty", metavar="PENALTY", help="Reward of a failed handshake is "
                                  "-PENALTY (Fig. 5)."),
    env: str = typer.Option(None, "--env", metavar="sim|recorded", help="sim (MuJoCo world) or recorded (MCAP "
                            "logs, with --logs)."),
    logs: list[str] = typer.Option(None, "--logs", metavar="LOG", help="Interaction logs for --env recorded "
                                   "(repeatable)."),
    seed: int = typer.Option(None, "--seed", metavar="SEED", help="Campaign seed: every random stream derives "
                             "from it."),
    device: str = typer.Option(None, "--device", metavar="DEVICE", help="cpu (default) or cuda[:N] (needs a "
                               "CUDA build of torch; checked now)."),
    precision: str = typer.Option(None, "--precision", metavar="fp32|bf16|auto", help="fp32, bf16 or auto "
                                  "(bf16 where the processor has bf16 units)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the resolved config and write nothing."),
) -> None:
    """Freeze a resolved config into a new run directory (config file, then --set, then flags)."""
    cfg = resolve(config, set_, Ablation(augment=augment, attention=attention, model=model, streams=streams,
                                         penalty=penalty, env=env, logs=logs or None, seed=seed, device=device,
                                         precision=precision))
    if dry_run:
        typer.echo(to_yaml(cfg))
        return
    c = Campaign.new(campaign_path(name), cfg)
    typer.echo(f"created {c.run.root}: {cfg.days} days, model {cfg.agent.model}, attention "
               f"{'on' if cfg.agent.attention else 'off'}, augmentation {'on' if cfg.augment.enabled else 'off'}, "
               f"streams {','.join(cfg.agent.streams)}\nnext: mdarqn campaign run --run {c.run.root}")


UntilOption = typer.Option(None, "--until-day", metavar="DAY", help="Stop after this day.")


@app.command("run")
def run_(run: str = RunOption, until_day: int = UntilOption,
         quiet: bool = QuietOption, accept_code_change: bool = AcceptCodeOption) -> None:
    """Run every stage not yet done, day by day (the same as resume)."""
    _resume(run, until_day, quiet, accept_code_change)


@app.command("resume")
def resume(run: str = RunOption, until_day: int = UntilOption,
           quiet: bool = QuietOption, accept_code_change: bool = AcceptCodeOption) -> None:
    """Continue an interrupted campaign from its last checkpoint: done stages are skipped."""
    _resume(run, until_day, quiet, accept_code_change)


def _resume(run: str | None, until_day: int | None, quiet: bool, accept_code_change: bool) -> None:
    c = open_campaign(run, quiet, accept_code_change)
    ran = c.resume(until_day)
    last = until_day or c.cfg.days
    msg = f"days run: {ran}" if ran else f"nothing to do: days 1..{last} are done"
    if quiet:
        print(json.dumps({"run": str(c.run.root), "days_run": ran}))
    else:
        typer.echo(f"{msg}\nsee: mdarqn campaign status --run {c.run.root}; mdarqn report {c.run.root}")


SYMBOL = {"done": "done", "partial": "partial", "failed": "FAILED", "pending": "-"}
#: One letter per stage for the compact status: upper case done, lower case partial, ! failed, - pending.
LETTER = {"collect": "C", "augment": "A", "learn": "L", "update_target": "U", "evaluate": "E"}
LEGEND = ("stages " + "".join(LETTER[s] for s in STAGES) + ": " + ", ".join(f"{LETTER[s]} {s}" for s in STAGES)
          + "\n  upper case: done, lower case: partial, !: failed, -: pending; --wide: more")


def stage_letters(stages: dict[str, dict]) -> str:
    """`CAUle`-style: one character per stage of a day, in order (see LEGEND)."""
    def one(s: str) -> str:
        state = stages[s]["state"]
        return {"done": LETTER[s], "partial": LETTER[s].lower(), "failed": "!"}.get(state, "-")

    return "".join(one(s) for s in STAGES)


@app.command("status")
def status(run: str = RunOption, json_: bool = typer.Option(False, "--json", help="Machine-readable."),
           wide: bool = typer.Option(False, "--wide", help="One column per stage with its duration (about 130 "
                                     "columns); the default fits 80.")) -> None:
    """A table of days x stages (done, partial, failed, pending), durations and key metrics."""
    from mdarqn_cli.cli.logprogress import duration

    c = Campaign.open(find_run(run), check_code=False)
    rows = c.status()
    if json_:
        print(json.dumps(rows, indent=1))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{c.run.root}")
    t.add_column("day", justify="right")
    if wide:
        for s in STAGES:
            t.add_column(s)
    else:
        t.add_column("stages")
        t.add_column("time", justify="right")
    for col in ("steps", "hs ok/fail", "td loss", "accuracy", "hs ratio"):
        t.add_column(col, justify="right")
    for r in rows:
        cells = []
        if wide:
            for s in STAGES:
                st = r["stages"][s]
                sec = f" {st['seconds']:.0f}s" if st["seconds"] is not None and st["state"] == "done" else ""
                cells.append(SYMBOL[st["state"]] + sec)
        else:
            secs = [st["seconds"] for st in r["stages"].values() if st["state"] == "done" and st["seconds"] is not None]
            cells += [stage_letters(r["stages"]), duration(sum(secs)) if secs else ""]
        m = r["metrics"]
        col = m.get("collect", {})
        learn = m.get("learn", {})
        ev = m.get("evaluate", {})
        td = [v for k, v in learn.items() if k.endswith("_td_loss")]
        cells += [str(col.get("steps", "")),
                  f"{col['handshake_success']}/{col['handshake_failure']}" if col else "",
                  f"{sum(td) / len(td):.4f}" if td else "",
                  _fmt(ev.get("accuracy")), _fmt(ev.get("handshake_ratio"))]
        t.add_row(str(r["day"]), *cells)
    console = Console()
    if wide:
        console = Console(width=max(console.width, 130))
    console.print(t)
    if not wide:
        typer.echo(LEGEND)
    typer.echo(fit_line(status_summary(c.run.root), console))


def fit_line(line: str, console: Any) -> str:
    """`line` wrapped at " | " to the width of a terminal (or of $COLUMNS, a rich Console's width); one line
    for logs and pipes, which scripts grep."""
    if not (console.is_terminal or os.environ.get("COLUMNS")):
        return line
    width = console.width
    out, cur = [], ""
    for part in line.split(" | "):
        piece = part if not cur else f"{cur} | {part}"
        if cur and len(piece) > width:
            out.append(cur + " |")
            cur = "  " + part
        else:
            cur = piece
    out.append(cur)
    return "\n".join(w for ln in out for w in (textwrap.wrap(ln, width, subsequent_indent="    ") or [""]))


def status_summary(root: Path) -> str:
    """The report page's summary in one line (last evaluated day, baselines, ceiling, the paper)."""
    from mdarqn_cli.report.rundata import read_run
    from mdarqn_cli.report.summary import campaign_summary, summary_line

    return "summary: " + summary_line(campaign_summary(read_run(root)))


def _fmt(v: float | None) -> str:
    return "" if v is None else f"{v:.3f}"


@app.command("fork")
def fork(
    parent: str = typer.Argument(..., metavar="PARENT", help="The campaign to branch from (its days before "
                                 "--from-day must be done)."),
    new_name: str = typer.Argument(..., metavar="NEW", help="Name (under runs/) or directory of the new campaign."),
    from_day: int = typer.Option(..., "--from-day", metavar="DAY", help="First day that differs (2..the "
                                 "parent's days + 1); days before it are shared. The day after the parent's last "
                                 "extends a finished campaign: --from-day 4 --set days=5 adds days 4 and 5 to a "
                                 "3-day one."),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", help="Override a key from that day on: "
                                   "--set learn.lr=0.0001, --set device=cuda."),
    augment: bool = typer.Option(None, "--augment/--no-augment", help="Ablate augmentation from that day on."),
    penalty: float = typer.Option(None, "--penalty", metavar="PENALTY", help="Failure penalty from that day on."),
) -> None:
    """Branch a campaign: share days 1..N-1 of PARENT (referenced, not copied), differ from day N on."""
    from mdarqn_cli.config import Ablation

    c = Campaign.fork(find_run(parent).root, from_day, campaign_path(new_name), set_,
                      Ablation(augment=augment, penalty=penalty))
    typer.echo(f"forked {c.run.root} from {parent} at day {from_day} (days 1..{from_day - 1} shared)\n"
               f"next: mdarqn campaign run --run {c.run.root}")


@app.command("set-device")
def set_device(device: str = typer.Argument(..., metavar="DEVICE", help="cpu or cuda[:N]."), run: str = RunOption,
               discard: bool = typer.Option(False, "--discard", help="Also discard the days whose stages were "
                                            "done on the old device (the device is part of their fingerprints)."),
               ) -> None:
    """Move a campaign to another device (results may differ between devices); recorded in events.jsonl.

    Allowed while no agent stage is done (a campaign that failed on its first day), or with --discard; to keep
    finished days, fork instead: `mdarqn campaign fork RUN NEW --from-day N --set device=cuda`.
    """
    c = Campaign.open(find_run(run), check_code=False)
    change = c.set_device(device, discard=discard)
    if not change["changed"]:
        typer.echo(f"{c.run.root} already runs on {device}")
        return
    gone = (f"; discarded days {change['discarded_days']}" if change["discarded_days"] else "") + (
        f"; discarded work in progress: {', '.join(change['discarded_partial'])}" if change["discarded_partial"]
        else "")
    typer.echo(f"{c.run.root}: device {change['old']} -> {change['new']} (recorded in events.jsonl){gone}\n"
               f"next: mdarqn campaign resume --run {c.run.root}")


app.command("verify")(verify_command)
