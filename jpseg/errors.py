"""Exceptions that carry a one-line message for the user."""

from __future__ import annotations

from pathlib import Path


class JpsegError(Exception):
    """A user-facing error: bad input, missing file, incompatible weights. The CLI prints it on one
    line and exits with status 1."""

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        super().__init__(f"{path}: {message}" if path is not None else message)


class InputError(JpsegError):
    """An input file is missing, unreadable or inconsistent."""


class UsageError(JpsegError):
    """Settings that cannot work together (the CLI reports a usage error, exit 2)."""

    def usage(self) -> str:
        """The CLI's line for it (after ``Error: ``)."""
        return str(self)


class OptionError(UsageError):
    """A setting has a value that cannot work (the CLI reports it as a usage error, exit 2, naming
    the option). ``option`` is the setting's command-line spelling, e.g. ``--max-views``."""

    def __init__(self, option: str, message: str):
        self.option = option
        self.message = message
        super().__init__(f"{option}: {message}")

    def usage(self) -> str:
        return f"Invalid value for '{self.option}': {self.message}"
