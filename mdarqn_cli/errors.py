"""Errors a user can cause: the CLI prints them as one line and exits with code 2."""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the user's input (a path, a flag, a config value, a file that fails validation)."""


class DataError(UserError):
    """An input file that fails validation (a corrupt log, a wrong-size frame, a bad weights file)."""
