"""`mdarqn campaign verify`: are the published artifacts the bytes their DONE.json recorded?"""

from __future__ import annotations

import typer

from mdarqn_cli.cli.common import RunOption


def verify(run: str = RunOption) -> None:
    """Re-hash every published artifact against its DONE.json and check the fingerprint chain: exit 0
    when intact, else name each damaged file, its stage and the `day run --force` that redoes it (exit 1)."""
    from mdarqn_cli.protocol.campaign import Campaign
    from mdarqn_cli.protocol.rundir import find_run
    from mdarqn_cli.protocol.verify import table, verify_campaign

    c = Campaign.open(find_run(run), check_code=False)
    checks = verify_campaign(c)
    typer.echo(f"{c.run.root}")
    for line in table(checks):
        typer.echo(line)
    damaged = sum(ch.state == "damaged" for ch in checks)
    done = sum(ch.state in ("intact", "damaged") for ch in checks)
    typer.echo(f"{done - damaged} of {done} published stages intact" + (f", {damaged} damaged" if damaged else ""))
    if damaged:
        raise typer.Exit(1)
