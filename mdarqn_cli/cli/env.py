"""`mdarqn env ...`: look at and calibrate the simulated world (issue 3; DESIGN.md section 5)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(help="Look at the simulated world and calibrate it.", no_args_is_help=True)


@app.command("preview")
def preview(
    steps: int = typer.Option(8, "--steps", "-n", help="Decisions to show, one row each."),
    out: Path = typer.Option(..., "--out", "-o", help="Directory for preview.png."),
    seed: int = typer.Option(0, "--seed", help="World seed (reset(seed=...))."),
) -> None:
    """Write a contact sheet of grey and depth frames with the oracle's labels."""
    from mdarqn_cli.envs.sim.preview import preview as run_preview

    typer.echo(str(run_preview(steps, out, seed)))


@app.command("calibrate")
def calibrate(
    steps: int = typer.Option(2000, "--steps", "-n", help="Decisions per policy, over the held-out seeds."),
    seed: int = typer.Option(0, "--seed", help="Which set of held-out world seeds."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Handshake ratios of the fixed policies cyclic, oracle and always_handshake on held-out seeds."""
    from mdarqn_cli.envs.sim.calibrate import calibrate as run_calibrate
    from mdarqn_cli.errors import UserError

    if steps < 1:
        raise UserError(f"--steps must be at least 1 (got {steps})")
    results = run_calibrate(steps, seed=seed)
    if as_json:
        typer.echo(json.dumps({r.policy: r.to_dict() for r in results}, indent=2))
        return
    typer.echo(f"{'policy':<18}{'steps':>7}{'attempts':>10}{'successes':>11}{'ratio':>8}")
    for r in results:
        typer.echo(f"{r.policy:<18}{r.steps:>7}{r.attempts:>10}{r.successes:>11}{r.ratio:>8.3f}")


@app.command("speed")
def speed(
    steps: int = typer.Option(200, "--steps", "-n", help="Decisions to time (8 rendered frames each)."),
    seed: int = typer.Option(0, "--seed", help="World seed."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Steps per second of one process with rendering."""
    from mdarqn_cli.envs.sim.preview import speed as run_speed

    result = run_speed(steps, seed)
    if as_json:
        typer.echo(json.dumps(result))
    else:
        typer.echo(f"{result['steps_per_s']:.1f} steps/s ({result['frames_per_s']:.0f} frames/s, "
                   f"{result['steps']} steps in {result['seconds']:.1f} s; "
                   f"{result['steps_per_cpu_s']:.1f} steps per CPU second)")
