"""`croptrack perturb`: detections from ground truth by the detection-noise protocol."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from croptrack.cli._common import user_errors

if TYPE_CHECKING:
    from croptrack.data.perturb import NoiseParams

DET = "det/det.txt"


@user_errors
def perturb_command(
    seq_dir: Annotated[
        Path, typer.Argument(help="Sequence folder with gt/gt.txt and seqinfo.ini.")
    ],
    level: Annotated[
        str,
        typer.Option(
            "--level",
            help="Noise level A, B, C or D (paper table), or R: a real detector's correlated "
            "errors (miss streaks, duplicates, merged neighbours, persistent false boxes; "
            "docs/noise.md).",
        ),
    ],
    seed: Annotated[
        int, typer.Option(min=0, help="Random seed; the same seed gives the same boxes.")
    ] = 0,
    out: Annotated[
        Path | None,
        typer.Option(
            help="Write OUT/det/det.txt (and seqinfo.ini) instead of SEQ_DIR/det/det.txt; "
            "not inside SEQ_DIR's gt/ or image folder."
        ),
    ] = None,
    ln_prob: Annotated[
        float | None, typer.Option(help="Override the level's localisation-noise probability.")
    ] = None,
    fn_rate: Annotated[
        float | None, typer.Option(help="Override the level's false-negative rate.")
    ] = None,
    fp_rate: Annotated[
        float | None, typer.Option(help="Override the level's false-positive rate.")
    ] = None,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace a det/det.txt that croptrack wrote (synth or an earlier perturb, "
            "listed in the folder's croptrack.json); another det.txt is never replaced.",
        ),
    ] = False,
) -> None:
    """Write det/det.txt: ground-truth boxes jittered, dropped and padded with false boxes.

    Levels A-D draw each error independently per frame; R draws them in runs, as a real
    detector makes them.

    The folder's croptrack.json records the det.txt as perturb's, so a rerun may replace it
    with --overwrite; a det.txt croptrack did not write (a dataset's own) is never replaced.
    """
    from croptrack.data.perturb import noise_params, override, perturb_sequence  # fast --help
    from croptrack.outputs import RECORD, claim, read_record, write_record

    params = override(noise_params(level), ln_prob=ln_prob, fn_rate=fn_rate, fp_rate=fp_rate)
    target = out if out is not None else seq_dir
    names = [DET, *([] if (target / "seqinfo.ini").is_file() else ["seqinfo.ini"])]
    inputs = [seq_dir / "gt", seq_dir / "seqinfo.ini", seq_dir / "img1"]
    claim(target, names, inputs=inputs, recorded=read_record(target / RECORD), overwrite=overwrite)
    path = perturb_sequence(seq_dir, params, seed=seed, out=out)
    write_record(target, "perturb", names)
    typer.echo(f"wrote {path} ({_describe(params)})")


def _describe(params: NoiseParams) -> str:
    """The rates a run used, for its one-line report."""
    text = f"LN {params.ln_prob:g}, FN {params.fn_rate:g}, FP {params.fp_rate:g}"
    e = params.detector
    if e is None:
        return text
    return (
        f"{text}; misses {e.miss_rate:g} in streaks of {e.mean_miss_streak:.2g} frames, "
        f"duplicates {e.dup_rate:g}, merges {e.merge_rate:g}, persistent false {e.false_rate:g}"
    )


def register(app: typer.Typer) -> None:
    """Add the `perturb` command."""
    app.command("perturb")(perturb_command)
