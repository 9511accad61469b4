"""`croptrack report OUT`: rebuild OUT/report.html of a run, a batch or a demo from its files."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from croptrack.cli._common import user_errors
from croptrack.cli.demo import DATA, SEQ_NAME, VIDEO_PRESET

if TYPE_CHECKING:
    from croptrack.report import RunFiles


def demo_files(out: Path) -> RunFiles:
    """The files of `croptrack demo` in `out` as a run's: the video preset's tracks and video,
    the rendered sequence's ground truth (the true count), metrics.json and metrics.png."""
    from croptrack.io import read_seqinfo
    from croptrack.outputs import RECORD, read_record
    from croptrack.report import RunFiles

    seq = out / DATA / SEQ_NAME
    info = read_seqinfo(seq)
    metrics_path = out / "metrics.json"
    metrics = json.loads(metrics_path.read_text(encoding="utf-8")) if metrics_path.is_file() else {}
    counts = out / "counts.csv"  # the demo's: one row per preset, with min_track_length
    rows = (
        list(csv.DictReader(counts.read_text(encoding="utf-8").splitlines()))
        if counts.is_file()
        else []
    )
    min_length = (
        int(rows[0]["min_track_length"]) if rows and rows[0].get("min_track_length") else None
    )
    summary = {
        "source": f"croptrack demo: {DATA}/{SEQ_NAME} (rendered cotton, level-B detections)",
        "detections": f"{DATA}/{SEQ_NAME}/det/det.txt",
        "config": VIDEO_PRESET,
        "frames": info.seq_length,
        "fps": metrics.get(VIDEO_PRESET, {}).get("pipeline_fps"),
        "min_track_length": min_length,
        "status": "done" if metrics else "interrupted",
        "tracker": {"frame_rate": info.frame_rate},
        "outputs": sorted(read_record(out / RECORD)),
    }
    video = out / f"{SEQ_NAME}-{VIDEO_PRESET}.mp4"
    tracks = out / VIDEO_PRESET / f"{SEQ_NAME}.txt"
    return RunFiles(
        folder=out,
        name=SEQ_NAME,
        summary=summary,
        tracks=tracks if tracks.is_file() else None,
        video=video if video.is_file() else None,
        metrics=metrics_path if metrics else None,
        truth=seq / "gt" / "gt.txt",
        figures=tuple(p for p in [out / "metrics.png"] if p.is_file()),
        track_class="0",  # det.txt boxes
    )


def write_demo_report(out: Path) -> Path:
    """Write OUT/report.html of the demo in `out` (its croptrack.json lists report.html)."""
    from croptrack.report import REPORT, run_page, write_page

    return write_page(out / REPORT, run_page(demo_files(out)))


def _is_demo(out: Path) -> bool:
    from croptrack.outputs import RECORD

    try:
        return json.loads((out / RECORD).read_text(encoding="utf-8")).get("command") == "demo"
    except (OSError, ValueError, AttributeError):
        return False


@user_errors
def report_command(
    out: Annotated[
        Path,
        typer.Argument(
            help="A run folder (`croptrack track`'s OUT: summary.json), a batch folder "
            "(manifest.json) or a demo folder.",
            show_default=False,
        ),
    ],
    runs: Annotated[
        bool, typer.Option("--runs", help="For a batch: also rebuild each source's report.")
    ] = False,
) -> None:
    """Rebuild OUT/report.html: one self-contained page (no network) of a run or a batch.

    A run's page: summary, counts, the video and key frames, the cumulative count, a track
    timeline, tracks and new ids per frame, metrics.json when `croptrack eval --json
    OUT/metrics.json` wrote one. A batch's: one row per video, season totals, a bar chart,
    failures. A report.html that croptrack did not write is never replaced.
    """
    from croptrack.report import write_report, write_run_report
    from croptrack.report.batch import MANIFEST
    from croptrack.report.data import SUMMARY

    if not out.is_dir():
        raise typer.BadParameter(f"{out}: not a folder", param_hint="OUT")
    written = [write_demo_report(out) if _is_demo(out) else write_report(out)]
    if runs and (out / MANIFEST).is_file():
        written += [write_run_report(p) for p in sorted(out.iterdir()) if (p / SUMMARY).is_file()]
    for page in written:
        typer.echo(f"wrote {page} ({page.stat().st_size / 1024:.0f} KB)")


def register(app: typer.Typer) -> None:
    """Add `croptrack report` to the app."""
    app.command("report")(report_command)
