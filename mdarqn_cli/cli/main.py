"""`mdarqn`: the command-line face of the MDARQN experiment orchestrator."""

from __future__ import annotations

import importlib
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import typer  # noqa: E402

from mdarqn_cli import __version__  # noqa: E402
from mdarqn_cli.cli.usage import CONTEXT_SETTINGS  # noqa: E402
from mdarqn_cli.errors import StageFailed, UserError, fault_line  # noqa: E402

app = typer.Typer(
    name="mdarqn",
    help="Reproduce and extend MDARQN (Qureshi et al., ICRA 2017): a robot learns over a 14-day campaign which "
         "social action to take (wait, look, wave, handshake) from grey and depth video.\n\n"
         "Typical use: `mdarqn campaign new runs/paper --config paper`, then "
         "`mdarqn campaign run --run runs/paper`; after a crash, `mdarqn campaign resume --run runs/paper`.",
    no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False, context_settings=CONTEXT_SETTINGS,
    rich_markup_mode=None)  # plain help: the same text in a terminal and a log, no <bool> metavars

GROUPS = ("campaign", "day", "stage", "env", "dataset", "sweep", "report", "bench", "evalcmd", "demo")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"mdarqn {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """MDARQN experiment orchestrator."""


for _name in GROUPS:
    try:
        _mod = importlib.import_module(f"mdarqn_cli.cli.{_name}")
    except ModuleNotFoundError as _e:  # a command group not present in this build
        if _e.name != f"mdarqn_cli.cli.{_name}":
            raise
        continue
    if hasattr(_mod, "register"):
        _mod.register(app)
    else:
        app.add_typer(_mod.app, name=_name)


def main(argv: list[str] | None = None) -> None:
    """Entry point: user mistakes become one line on stderr and exit code 2."""
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        rv = app(args=args or ["--help"], prog_name="mdarqn", standalone_mode=False)
        if isinstance(rv, int) and rv:
            sys.exit(rv)
    except UserError as e:
        for line in str(e).splitlines() or [type(e).__name__]:
            typer.echo(f"error: {line}", err=True)
        sys.exit(2)
    except StageFailed as e:
        typer.echo(f"error: {e}", err=True)
        sys.exit(1)
    except typer.Exit as e:
        sys.exit(e.exit_code)
    except OSError as e:  # a full disk or a refused write outside a stage (the journal, the lock)
        line = fault_line(e)
        if line is None:
            raise
        typer.echo(f"error: {line}", err=True)
        sys.exit(1)
    except KeyboardInterrupt:
        typer.echo("interrupted: rerun the same command to resume from the last checkpoint", err=True)
        sys.exit(130)
    except Exception as e:  # usage errors of click or typer's vendored click: one line, exit 2
        from mdarqn_cli.cli.usage import handle

        handle(e)


if __name__ == "__main__":
    main()
