"""Root exceptions. Each subsystem subclasses these; bad input is reported in one line."""

from __future__ import annotations

from pathlib import Path


class FramewrightError(Exception):
    """Root of every error the appliance raises on purpose."""


class BadInputError(FramewrightError, ValueError):
    """An input file (or value) is unreadable or invalid; the CLI exits 2 with one line."""

    def __init__(self, source: str | Path | None, problem: str) -> None:
        self.source = str(source) if source is not None else None
        self.problem = problem
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message the CLI prints: '<file>: <problem>' on a single line."""
        text = " ".join(self.problem.split())
        return f"{self.source}: {text}" if self.source else text


class ConfigError(BadInputError):
    """A configuration file is invalid (file, line and key are in the message)."""
