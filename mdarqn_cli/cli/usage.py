"""Usage mistakes (an unknown option or command, a bad value, a missing argument) as one line and exit 2.

Recognised by behaviour, not by class path: click and typer's vendored copy (`typer._click`, typer >= 0.29)
raise different classes with the same interface, an `exit_code` and a `format_message()`.
"""

from __future__ import annotations

import difflib
import re
import sys
from typing import NoReturn

import typer

#: `-h` works as `--help` in every command (inherited by the sub-commands' contexts).
CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"]}


def is_usage_error(e: BaseException) -> bool:
    """A click-style usage exception: it carries an exit code and can format its own message."""
    return isinstance(getattr(e, "exit_code", None), int) and callable(getattr(e, "format_message", None))


def is_abort(e: BaseException) -> bool:
    """click's / typer's Abort (a declined confirmation, an interrupted prompt): no message of its own."""
    return type(e).__name__ == "Abort"


def _is_no_args_help(e: BaseException) -> bool:
    """A group called without a sub-command: its message is the group's help text."""
    ctx = getattr(e, "ctx", None)
    return type(e).__name__ == "NoArgsIsHelpError" or (
        ctx is not None and hasattr(ctx, "get_help") and e.format_message() == ctx.get_help())


def _suggest_command(msg: str, ctx) -> str:
    """click before 8.2 names no close command for a misspelled one: add it (`Did you mean 'new'?`)."""
    m = re.match(r"No such command '([^']+)'", msg)
    if m is None or "mean" in msg.lower() or not hasattr(getattr(ctx, "command", None), "list_commands"):
        return msg
    close = difflib.get_close_matches(m.group(1), ctx.command.list_commands(ctx), n=1)
    return f"{msg} Did you mean '{close[0]}'?" if close else msg


def one_line(e: BaseException) -> str:
    """`error: <click's message, did-you-mean included> (see `<command> --help`)` on one line."""
    ctx = getattr(e, "ctx", None)
    msg = _suggest_command(" ".join(str(e.format_message()).split()), ctx)
    path = getattr(ctx, "command_path", None)
    return f"error: {msg}" + (f" (see `{path} --help`)" if path else "")


def handle(e: BaseException) -> NoReturn:
    """Print a usage exception the way a user mistake is printed and exit; re-raise anything else."""
    if is_abort(e):
        typer.echo("aborted", err=True)
        sys.exit(1)
    if not is_usage_error(e):
        raise e
    if _is_no_args_help(e):
        typer.echo(e.ctx.get_help())  # asking a group what it does is not a mistake
        sys.exit(0)
    typer.echo(one_line(e), err=True)
    sys.exit(2)
