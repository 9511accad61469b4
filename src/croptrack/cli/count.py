"""`croptrack count TRACKS.txt`: objects of a track file, or those crossing lines and zones.

Also the --line, --zone, --crossing-frames and --class-names options `croptrack track` shares.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from croptrack.cli._common import MinTrackLength, repeatable, user_errors
from croptrack.names import DEFAULT_MIN_TRACK_LENGTH

if TYPE_CHECKING:
    from croptrack.counting.zones import ZoneSpec

Lines = repeatable(
    "--line",
    "X1,Y1,X2,Y2",
    "Count the objects crossing this line (pixels; repeatable), `in` and `out`: for a line "
    "drawn left to right, up is in; top to bottom, right is in (a run: zones.csv).",
)
Zones = repeatable(
    "--zone",
    "X1,Y1,X2,Y2,X3,Y3,...",
    "Count the objects entering and leaving this polygon (pixels, 3 points or more; "
    "repeatable) by their box's bottom centre (a run: zones.csv).",
)
CrossingFrames = Annotated[
    int,
    typer.Option(
        min=1,
        max=1000,
        help="Observations on the other side of a line (or zone edge) a move needs to count; "
        "more than 1 ignores a noisy box's shorter excursions, and misses objects seen once "
        "past the line before their track ends.",
    ),
]
ClassNames = Annotated[
    str | None,
    typer.Option(
        metavar="ID=NAME,...|FILE.json",
        help="Class names for the counts, e.g. 0=ripe,1=unripe, or a classes.json "
        "({\"name\": id}); default: the detector's own names, else the source's classes.json.",
    ),
]


def zone_options(
    lines: list[str] | None, zones: list[str] | None, crossing_frames: int
) -> tuple[ZoneSpec, ...]:
    """--line and --zone as ZoneSpecs (line1.., zone1..): a ConfigError names a bad one."""
    from croptrack.counting.zones import zone_specs

    return zone_specs(lines or (), zones or (), crossing_frames)


def names_option(text: str | None) -> dict[int, str] | None:
    """--class-names as {id: name}, None where not given."""
    from croptrack.counting.tables import parse_class_names

    return parse_class_names(text) if text is not None else None


@user_errors
def count_command(
    tracks: Annotated[
        Path,
        typer.Argument(
            help="A MOTChallenge track file (frame,id,x,y,w,h,score[,class,...]): a run's "
            "<name>.txt or <name>.counted.txt, or a gt.txt.",
            show_default=False,
        ),
    ],
    line: Lines = None,
    zone: Zones = None,
    crossing_frames: CrossingFrames = 1,
    class_names: ClassNames = None,
    min_track_length: MinTrackLength = DEFAULT_MIN_TRACK_LENGTH,
) -> None:
    """Print the counts of TRACKS as CSV: with --line/--zone, zones.csv's table (objects per
    line or zone, direction and class); without, counts.csv's (objects per class: ids seen in
    --min-track-length frames). The class is column 8 where the file has one (a gt.txt's),
    else -1: one class."""
    from croptrack.counting.tables import count_rows, counts_csv, zones_csv
    from croptrack.io.mot import read_results

    specs = zone_options(line, zone, crossing_frames)
    names = names_option(class_names)
    counts = count_rows(read_results(tracks), min_track_length=min_track_length, zones=specs)
    if specs:
        typer.echo(zones_csv(counts.zones, names), nl=False)
    else:
        typer.echo(counts_csv(counts.objects.counts(), min_track_length, names), nl=False)


def register(app: typer.Typer) -> None:
    """Add `croptrack count` to the app."""
    app.command("count")(count_command)
