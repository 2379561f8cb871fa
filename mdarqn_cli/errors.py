"""Errors a user can cause: the CLI prints them as one line and exits with code 2."""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the user's input (a path, a flag, a config value, a file that fails validation)."""


class DataError(UserError):
    """An input file that fails validation (a corrupt log, a wrong-size frame, a bad weights file)."""


class StageFailed(Exception):
    """Not the user's mistake, but something a resume recovers from (a worker process killed mid-stage):
    the CLI prints it as one line and exits with code 1; everything checkpointed so far is kept."""
