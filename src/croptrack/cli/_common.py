"""Shared CLI plumbing: one-line errors with a non-zero exit code, the `--set` option and the
options several commands declare alike."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from typer.core import TyperGroup

from croptrack.errors import ConfigError, CropTrackError
from croptrack.names import EMBEDDERS, PRESETS

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig

F = TypeVar("F", bound=Callable[..., Any])


class Group(TyperGroup):
    """A command group whose own --help, when not given, is the bool False rather than None.

    Typer coerces a None option value through Pydantic, which costs ~0.2 s to import: without
    this, `croptrack track --help` would import Pydantic for the unused `croptrack --help`.
    """

    def get_help_option(self, ctx: Any) -> Any:
        option = super().get_help_option(ctx)
        if option is not None and option.default is None:
            option.default = False
        return option


Sets = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Tracker parameter over --config (repeatable), e.g. --set track_high_thresh=0.4; "
        "unknown keys and bad values are refused.",
    ),
]

# Options that `track` and `batch` (and `demo`, for the last) declare alike.
ConfigName = Annotated[str, typer.Option(help=f"Preset ({', '.join(PRESETS)}) or a YAML file.")]
EmbedderName = Annotated[str, typer.Option(help=f"Appearance embedder: {', '.join(EMBEDDERS)}.")]
BlankWidth = Annotated[int | None, typer.Option(min=1, help="Blank frame width with --no-images.")]
BlankHeight = Annotated[
    int | None, typer.Option(min=1, help="Blank frame height with --no-images.")
]
MinTrackLength = Annotated[
    int, typer.Option(min=1, help="Frames a track needs to be counted as an object.")
]
VideoWidth = Annotated[
    int,
    typer.Option(
        min=0,
        help="Shrink wider frames to this width (px, aspect kept) for the annotated video: "
        "960 for 1080p makes drawing and encoding about 4x cheaper; tracks keep full-size "
        "coordinates. 0: the frames' own size.",
    ),
]


def parse_sets(sets: list[str] | None) -> dict[str, Any]:
    """`--set KEY=VALUE` items, checked against TrackerConfig (one-line error naming the key).

    frame_rate is refused: every command takes it from the source (or --fps), so a --set
    value would be silently replaced.
    """
    from croptrack.config import parse_overrides  # not at import: keeps --help fast

    overrides = parse_overrides(sets or [])
    if "frame_rate" in overrides:
        raise ConfigError("--set frame_rate: the frame rate comes from the source or --fps")
    return overrides


def with_sets(config: TrackerConfig, sets: list[str] | None) -> TrackerConfig:
    """`config` with the `--set` overrides (validated together with it)."""
    return config.replace(**parse_sets(sets))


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
