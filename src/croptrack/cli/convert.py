"""`croptrack convert <kind>`: turn other annotation layouts into MOTChallenge sequences."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from croptrack.cli._common import MAX_FPS, MAX_SIDE, Group, user_errors

JOINS = "joins.csv"  # what --join-reannotated joined

convert_app = typer.Typer(
    cls=Group,
    help="Convert annotations to MOTChallenge sequences.",
    no_args_is_help=True,
    rich_markup_mode=None,
)


@convert_app.command("strawberry")
@user_errors
def strawberry(
    src_gt: Annotated[Path, typer.Argument(help="gt.txt with frame,class-name,id,x,y,w,h,...")],
    out: Annotated[
        Path, typer.Option("--out", help="Sequence folder to write (not the one SRC_GT is in).")
    ],
    width: Annotated[int, typer.Option(min=1, max=MAX_SIDE, help="Image width in pixels.")] = 1280,
    height: Annotated[int, typer.Option(min=1, max=MAX_SIDE, help="Image height in pixels.")] = 720,
    fps: Annotated[
        float, typer.Option(min=0.001, max=MAX_FPS, help="Frame rate (unknown in the source).")
    ] = 30.0,
    name: Annotated[str | None, typer.Option(help="Sequence name (default: folder name).")] = None,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace the files of an earlier convert (OUT/croptrack.json lists them); "
            "files croptrack did not write are never replaced.",
        ),
    ] = False,
    join_ids: Annotated[
        bool,
        typer.Option(
            "--join-reannotated",
            help="Give a fruit annotated again under a new id after a gap its first id "
            "(docs/counting.md), listing the joins in joins.csv; off: the ids as annotated.",
        ),
    ] = False,
) -> None:
    """Strawberry gt (named classes) -> gt/gt.txt, seqinfo.ini and classes.json in OUT."""
    from croptrack.io import convert_named_class_gt  # not at import: fast --help
    from croptrack.outputs import RECORD, claim, read_record, remove, write_record

    names = ["gt/gt.txt", "seqinfo.ini", "classes.json"]
    if join_ids:
        names.append(JOINS)
    recorded = read_record(out / RECORD)
    # an earlier run's joins.csv would describe ids this run does not write
    stale = [JOINS] if not join_ids and JOINS in recorded else []
    existing = claim(out, names + stale, inputs=[src_gt], recorded=recorded, overwrite=overwrite)
    classes = convert_named_class_gt(
        src_gt, out, width=width, height=height, frame_rate=fps, name=name
    )
    remove(out, [n for n in stale if n in existing])
    joined = _join_reannotated(out) if join_ids else ""
    write_record(out, "convert", names)
    mapping = ", ".join(f"{k}={v}" for k, v in classes.items())
    typer.echo(f"wrote {out}: {', '.join(names)} ({mapping})")
    if joined:
        typer.echo(joined)


def _join_reannotated(out: Path) -> str:
    """Rewrite OUT/gt/gt.txt with re-annotated ids joined, write OUT/joins.csv; the echo line."""
    import numpy as np

    from croptrack.io import join_reannotated, read_gt, write_gt
    from croptrack.io.reannotated import write_joins

    gt = read_gt(out / "gt" / "gt.txt")
    joined, joins = join_reannotated(gt)
    write_gt(out / "gt" / "gt.txt", joined)
    write_joins(out / JOINS, joins)
    before, after = len(np.unique(gt[:, 1])), len(np.unique(joined[:, 1]))
    return f"joined {len(joins)} re-annotated ids: {before} -> {after}"


def register(app: typer.Typer) -> None:
    """Add `croptrack convert ...` to the app."""
    app.add_typer(convert_app, name="convert")
