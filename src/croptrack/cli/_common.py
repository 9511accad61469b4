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
    from croptrack.runs import TrackOptions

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


def repeatable(flag: str, metavar: str, help: str) -> Any:  # noqa: A002 (typer's name)
    """The type of a repeatable option (`--set A --set B`): a list, None when not given."""
    return Annotated[list[str] | None, typer.Option(flag, metavar=metavar, help=help)]


Sets = repeatable(
    "--set",
    "KEY=VALUE",
    "Tracker parameter over --config (repeatable), e.g. --set detections.high_thresh=0.4, or "
    "the counting stage's (track, batch), e.g. --set counting.max_gap=3; unknown keys and bad "
    "values are refused.",
)

# Options that `track` and `batch` (and `demo`, for the last) declare alike.
ConfigName = Annotated[str, typer.Option(help=f"Preset ({', '.join(PRESETS)}) or a YAML file.")]
EmbedderName = Annotated[str, typer.Option(help=f"Appearance embedder: {', '.join(EMBEDDERS)}.")]
MAX_SIDE = 16384  # px: blank frames and video widths above this are a typo, not a camera
MAX_FPS = 10_000.0  # frames/s, as TrackerConfig.frame_rate
MAX_FRAMES = 100_000  # frames: a track length or a rendered sequence above this is a typo
MAX_WORKERS = 512  # local cluster workers: each one is a process or a thread

BlankWidth = Annotated[
    int | None, typer.Option(min=1, max=MAX_SIDE, help="Blank frame width with --no-images.")
]
BlankHeight = Annotated[
    int | None, typer.Option(min=1, max=MAX_SIDE, help="Blank frame height with --no-images.")
]
MinTrackLength = Annotated[
    int,
    typer.Option(min=1, max=MAX_FRAMES, help="Frames a track needs to be counted as an object."),
]
VideoWidth = Annotated[
    int,
    typer.Option(
        min=0,
        max=MAX_SIDE,
        help="Shrink wider frames to this width (px, aspect kept) for the annotated video: "
        "960 for 1080p makes drawing and encoding about 4x cheaper; tracks keep full-size "
        "coordinates. 0: the frames' own size.",
    ),
]
Fps = Annotated[
    float | None,
    typer.Option(
        min=0.001,
        max=MAX_FPS,
        help="Frame rate (default: the source's, else seqinfo's, else 30).",
    ),
]
Workers = Annotated[
    int | None,
    typer.Option(min=1, max=MAX_WORKERS, help="Local cluster workers (default: one per core)."),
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


NoCounting = Annotated[
    bool,
    typer.Option(
        "--no-counting",
        help="Skip the counting stage (NAME.counted.txt: one id per object, broken identities "
        "joined and false tracks dropped over the whole video; counts.csv's counted column).",
    ),
]


def track_options(
    *,
    config: str,
    sets: list[str] | None,
    no_images: bool,
    no_video: bool,
    no_counting: bool = False,
    **fields: Any,
) -> TrackOptions:
    """The `TrackOptions` of `croptrack track`'s flags, or of `croptrack batch`'s for each of
    its sources: --config loaded with its --set overrides, --no-images, --no-video and
    --no-counting turned round; `fields` are the flags named as TrackOptions fields (embedder,
    detector, ...), those a command lacks keep their defaults."""
    from croptrack.config import TrackerConfig  # not at import: fast --help
    from croptrack.counting.config import counting_config, split_sets
    from croptrack.runs import TrackOptions

    tracker, counted = split_sets(sets)
    if counted and no_counting:
        raise ConfigError(f"--set {counted[0]}: never read with --no-counting")
    return TrackOptions(
        config=with_sets(TrackerConfig.load(config), tracker),
        config_name=config,
        images=not no_images,
        video=not no_video,
        counting=None if no_counting else counting_config(counted),
        **fields,
    )


_terminated = False  # set by the SIGTERM handler (`stop_on_sigterm`)
EXIT_INTERRUPTED = 130  # Ctrl-C: 128 + SIGINT, as a shell reports it
EXIT_TERMINATED = 143  # SIGTERM: 128 + SIGTERM


def _on_sigterm(signum: int, frame: Any) -> None:  # noqa: ARG001 (signal handler signature)
    """Stop as on Ctrl-C; later SIGTERMs are ignored while the run closes its outputs."""
    global _terminated
    if not _terminated:
        _terminated = True
        raise KeyboardInterrupt


def stop_on_sigterm() -> None:
    """Handle SIGTERM (a scheduler's stop, `timeout`) like Ctrl-C: KeyboardInterrupt in the main
    thread, so every sink closes with what it has and no temporary file is left."""
    import signal

    signal.signal(signal.SIGTERM, _on_sigterm)


def interrupted_code() -> int:
    """The exit code of a run stopped by a signal: 143 after SIGTERM, 130 after Ctrl-C."""
    return EXIT_TERMINATED if _terminated else EXIT_INTERRUPTED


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
