"""Shared CLI plumbing: one-line errors with a non-zero exit code."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from croptrack.errors import CropTrackError

F = TypeVar("F", bound=Callable[..., Any])


def user_errors(func: F) -> F:
    """Turn CropTrackError / OSError into `error: <message>` and exit code 2.

    Set CROPTRACK_DEBUG=1 (or pass --debug to the top-level command) to see the traceback.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except (CropTrackError, OSError) as exc:
            if os.environ.get("CROPTRACK_DEBUG"):
                raise
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from None

    return wrapper  # type: ignore[return-value]
