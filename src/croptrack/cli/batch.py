"""`croptrack batch IN --out OUT`: each source of a folder or list as a Dask task, resumable."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from croptrack.cli._common import (
    MAX_FPS,
    BlankHeight,
    BlankWidth,
    ConfigName,
    EmbedderName,
    MinTrackLength,
    NoCounting,
    Sets,
    VideoWidth,
    Workers,
    interrupted_code,
    track_options,
    user_errors,
)
from croptrack.cli.count import ClassNames, CrossingFrames, Lines, Zones, names_option, zone_options
from croptrack.errors import ConfigError
from croptrack.names import DEFAULT_EMBEDDER, DEFAULT_MIN_TRACK_LENGTH

SCHEDULER_HELP = (
    "Address of a running Dask scheduler, tcp://HOST:PORT (or tls://, ws://, wss://); "
    "default: a local cluster."
)
PROCESSES_HELP = (
    "Local workers as processes (parallel tracking) or threads of this process (no sockets: "
    "also where the loopback interface is down)."
)
OVERWRITE_HELP = (
    "Replace OUT/<source> folders of an earlier `croptrack track` (each of their files listed "
    "in their summary.json) that OUT/manifest.json does not record; a folder holding other "
    "files is never replaced. Not needed to resume: a rerun skips the sources done and redoes "
    "the pending and failed ones."
)


@user_errors
def batch_command(
    sources: Annotated[
        Path,
        typer.Argument(
            help="A folder whose entries are sources (videos, image folders, MOTChallenge "
            "sequence folders) or a text file listing one source path a line.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            help="Output folder: OUT/<source>/ and manifest.json; not inside SOURCES or a source."
        ),
    ] = Path("croptrack-batch"),
    detector: Annotated[
        str | None,
        typer.Option(
            help="Detector instead of each sequence's det/det.txt: onnx:MODEL.onnx[?opts], "
            "module:callable or yolo:WEIGHTS (as track's --detector)."
        ),
    ] = None,
    config: ConfigName = "default",
    sets: Sets = None,
    classes: Annotated[
        str | None,
        typer.Option(help="Detector classes to keep (ids or names, e.g. 0,2; needs --detector)."),
    ] = None,
    embedder: EmbedderName = DEFAULT_EMBEDDER,
    no_images: Annotated[
        bool, typer.Option("--no-images", help="Motion only, on blank frames.")
    ] = False,
    width: BlankWidth = None,
    height: BlankHeight = None,
    fps: Annotated[
        float | None,
        typer.Option(min=0.001, max=MAX_FPS, help="Frame rate (default: each source's)."),
    ] = None,
    min_track_length: MinTrackLength = DEFAULT_MIN_TRACK_LENGTH,
    class_names: ClassNames = None,
    line: Lines = None,
    zone: Zones = None,
    crossing_frames: CrossingFrames = 1,
    no_video: Annotated[bool, typer.Option("--no-video", help="Skip the annotated videos.")] = (
        False
    ),
    no_counting: NoCounting = False,
    video_width: VideoWidth = 0,
    scheduler: Annotated[str | None, typer.Option(help=SCHEDULER_HELP)] = None,
    workers: Workers = None,
    processes: Annotated[bool, typer.Option(help=PROCESSES_HELP)] = True,
    embed_resources: Annotated[
        str | None,
        typer.Option(
            help="Embed in a separate task needing these worker resources, e.g. GPU=1 "
            "(workers started with `dask worker --resources GPU=1`)."
        ),
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help=OVERWRITE_HELP)] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar over sources.")] = True,
) -> None:
    """Track every source of SOURCES into OUT/<name>/ (the outputs of `croptrack track`).

    OUT/manifest.json records each source's status; a rerun skips the done ones. A failing
    source is recorded with its error and the others go on; the exit code is 1 if any failed.
    One batch at a time per OUT: OUT/.croptrack.lock holds the running one's pid. OUT may not
    lie inside SOURCES or a source. Ctrl-C or SIGTERM stops (exit 130 or 143); rerun to resume.
    """
    from croptrack.batch import dask_client, find_sources, parse_resources, run_batch
    from croptrack.batch.campaign import check_out, check_sources
    from croptrack.batch.cluster import check_scheduler_address, dashboard
    from croptrack.batch.lock import locked
    from croptrack.outputs import check_out as check_folder

    check_folder(out)
    if classes is not None and detector is None:
        raise ConfigError("--classes keeps a --detector's classes; det.txt boxes have none")
    options = track_options(
        detector=detector,
        config=config,
        sets=sets,
        classes=classes,
        embedder=embedder,
        no_images=no_images,
        width=width,
        height=height,
        fps=fps,
        min_track_length=min_track_length,
        no_video=no_video,
        no_counting=no_counting,
        video_width=video_width,
        class_names=names_option(class_names),
        zones=zone_options(line, zone, crossing_frames),
    )
    found, skipped = find_sources(sources)
    resources = parse_resources(embed_resources)
    # a local cluster's workers all offer the resources; a running cluster's are its own
    local_resources = resources if scheduler is None else None
    if scheduler is not None:
        check_scheduler_address(scheduler)  # before OUT is made for the lock
    check_sources(out, found, [sources])  # before OUT is made for the lock
    # locked and checked before the cluster starts: a second run on OUT fails at once
    with locked(out) as lock:
        check_out(lock, found, overwrite=overwrite, inputs=[sources])
        with dask_client(
            scheduler, workers=workers, processes=processes, resources=local_resources
        ) as client:
            link = dashboard(client)
            if link is not None:
                typer.echo(f"Dask dashboard: {link}", err=True)
            try:
                result = run_batch(
                    client,
                    found,
                    out,
                    options,
                    skipped=skipped,
                    embed_resources=resources,
                    progress=progress,
                    overwrite=overwrite,
                    lock=lock,
                )
            except KeyboardInterrupt:
                typer.echo(f"interrupted: rerun the same command to resume ({out}/manifest.json)")
                raise typer.Exit(code=interrupted_code()) from None
    for name in result.failed:
        typer.echo(f"failed: {name}: {result.manifest.sources[name]['error']}", err=True)
    typer.echo(
        f"{len(result.done)} done, {len(result.failed)} failed, "
        f"{len(result.resumed)} already done, {len(result.skipped)} skipped; "
        f"wrote {out}/manifest.json"
    )
    if result.failed:
        raise typer.Exit(code=1)


def register(app: typer.Typer) -> None:
    """Add `croptrack batch` to the app."""
    app.command("batch")(batch_command)
