"""`croptrack track SOURCE`: tracks, an annotated video, counts and a summary from one command."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from croptrack.cli._common import (
    BlankHeight,
    BlankWidth,
    ConfigName,
    EmbedderName,
    Fps,
    MinTrackLength,
    NoCounting,
    Sets,
    VideoWidth,
    interrupted_code,
    track_options,
    user_errors,
)
from croptrack.cli.count import ClassNames, CrossingFrames, Lines, Zones, names_option, zone_options
from croptrack.names import DEFAULT_EMBEDDER, DEFAULT_MIN_TRACK_LENGTH

if TYPE_CHECKING:
    from croptrack.io.source import Source

log = logging.getLogger(__name__)


@user_errors
def track_command(
    source: Annotated[
        str,
        typer.Argument(
            help="A video file, an image folder, a MOTChallenge sequence folder "
            "(seqinfo.ini, img1/, det/det.txt), a webcam index (0) or a stream URL "
            "(rtsp://, http(s)://).",
            show_default=False,
        ),
    ],
    dets: Annotated[
        Path | None,
        typer.Option(help="MOTChallenge det.txt (default: the sequence's det/det.txt)."),
    ] = None,
    detector: Annotated[
        str | None,
        typer.Option(
            help="Detector instead of a det.txt: onnx:MODEL.onnx (a YOLOv5/v8/11 ONNX export, "
            "run offline; options after ?, e.g. ?conf=0.3&iou=0.5, keys conf iou classes size "
            "max_det layout device threads), module:callable (frame -> (N, 6) "
            "x1,y1,x2,y2,score,cls; found in the current folder too) or yolo:WEIGHTS "
            "(needs ultralytics)."
        ),
    ] = None,
    config: ConfigName = "default",
    sets: Sets = None,
    classes: Annotated[
        str | None,
        typer.Option(
            help="Detector classes to keep, before tracking: ids or the detector's names, "
            "e.g. 0,2 (needs --detector)."
        ),
    ] = None,
    embedder: EmbedderName = DEFAULT_EMBEDDER,
    crop_size: Annotated[
        str | None,
        typer.Option(help="Embedder crop size HxW, e.g. 64x64 (default: the embedder's own)."),
    ] = None,
    out: Annotated[
        Path, typer.Option(help="Output folder (made if missing); it may not lie in an input.")
    ] = Path("croptrack-out"),
    name: Annotated[
        str | None,
        typer.Option(
            help="File name of the outputs <name>.txt and <name>.mp4 in OUT (default: the "
            "source's name); a plain name, not a path."
        ),
    ] = None,
    no_images: Annotated[
        bool,
        typer.Option(
            "--no-images", help="Motion only, on blank frames: for detections without images."
        ),
    ] = False,
    width: BlankWidth = None,
    height: BlankHeight = None,
    fps: Fps = None,
    timeout: Annotated[
        float,
        typer.Option(
            min=0.001,
            max=3600,
            help="Seconds a stream (rtsp://, http(s)://) may take to open and to give each frame.",
        ),
    ] = 10.0,
    min_track_length: MinTrackLength = DEFAULT_MIN_TRACK_LENGTH,
    class_names: ClassNames = None,
    line: Lines = None,
    zone: Zones = None,
    crossing_frames: CrossingFrames = 1,
    no_video: Annotated[bool, typer.Option("--no-video", help="Skip the annotated video.")] = False,
    no_counting: NoCounting = False,
    video_width: VideoWidth = 0,
    show: Annotated[
        bool,
        typer.Option(
            "--show",
            help="Show the annotated frames live (q or Esc stops, as Ctrl-C). Without a "
            "display: a one-line note, and tracking goes on without the window.",
        ),
    ] = False,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace an earlier run's results in OUT (<name>.txt, <name>.mp4, counts.csv, "
            "summary.json), those its summary.json lists; without it such a folder is "
            "refused. A file croptrack did not write, or an input, is never replaced.",
        ),
    ] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Track SOURCE; write <name>.txt (MOTChallenge), <name>.mp4, counts.csv and summary.json.

    Outputs go into OUT only, are checked before any work (none may be or lie in an input) and
    replace only an earlier run's results, with --overwrite. Ctrl-C or SIGTERM (a scheduler's
    stop, `timeout`) stops cleanly, keeping the frames so far ("interrupted": true), exit code
    130 (Ctrl-C) or 143 (SIGTERM).
    """
    from croptrack.outputs import check_name, check_out

    check_out(out)
    if name is not None:
        check_name(name)
    if show:
        from croptrack.sinks.show import display_problem

        if (problem := display_problem()) is not None:
            typer.echo(f"--show: {problem}; tracking goes on without a window", err=True)
            show = False
    from croptrack.runs import track_to_folder  # not at import: fast --help

    options = track_options(
        dets=dets,
        detector=detector,
        config=config,
        sets=sets,
        classes=classes,
        embedder=embedder,
        crop_size=crop_size,
        no_images=no_images,
        width=width,
        height=height,
        fps=fps,
        timeout=timeout,
        min_track_length=min_track_length,
        no_video=no_video,
        no_counting=no_counting,
        video_width=video_width,
        show=show,  # as the display allows
        class_names=names_option(class_names),
        zones=zone_options(line, zone, crossing_frames),
    )
    opened: list[Source] = []
    try:
        _, stats, src = track_to_folder(
            source,
            out,
            name,
            options,
            progress=progress,
            overwrite=overwrite,
            on_source=opened.append,
        )
    except KeyboardInterrupt:
        _say_source(opened)
        typer.echo(f"interrupted: kept the frames tracked so far in {out}/", err=True)
        raise typer.Exit(code=interrupted_code()) from None
    _say_source(opened)
    if detector is None and stats.frames < src.n_frames:
        log.warning(
            "%s: detections go up to frame %d, the source ended at frame %d",
            src.det_path,
            src.n_frames,
            stats.frames,
        )
    typer.echo(f"tracked {stats.frames} frames at {stats.fps:.1f} frames/s; wrote {out}/")


def _say_source(opened: list[Source]) -> None:
    """Where the frame rate (and blank frames' size) came from: said after the run, so that an
    error stays the one line of output."""
    for src in opened:
        typer.echo(f"frame rate {src.fps:g} fps (from {src.fps_from})", err=True)
        if src.size_from is not None:
            size = f"{src.frames.width}x{src.frames.height}"
            typer.echo(f"--no-images: blank frames of {size} (from {src.size_from})", err=True)


def register(app: typer.Typer) -> None:
    """Add `croptrack track` to the app."""
    app.command("track")(track_command)
