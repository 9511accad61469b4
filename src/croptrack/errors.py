"""Error types: every user-facing failure names what was wrong and where."""

from __future__ import annotations

from pathlib import Path


class CropTrackError(Exception):
    """Base class of errors the CLI reports as one line (no traceback unless --debug)."""


class ConfigError(CropTrackError, ValueError):
    """A tracker or command configuration value is invalid."""


class InputError(CropTrackError, ValueError):
    """A data file is malformed; the message names the file, the line and the problem."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None) -> None:
        self.path = Path(path)
        self.line = line
        self.problem = problem
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {problem}")
