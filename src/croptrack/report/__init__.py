"""report.html: a run or a season at a glance, one self-contained page beside the results.

Built from the files a run leaves (summary.json, counts.csv, NAME.txt, NAME.counted.txt, the
annotated NAME.mp4, metrics.json) or a batch's manifest.json and its folders: inline CSS,
Matplotlib plots and key-frame thumbnails inline as data URIs, the video by a relative link,
no network and no external URL, so that it opens from disk in any browser, offline.

Modules: `data` (the files and the per-track, per-frame figures), `plots`, `frames` (key
frames), `html` (the page's blocks), `run` and `batch` (the two pages), `output` (writing:
atomic, never over a user's file, recorded in summary.json, warned rather than raised).
"""

from __future__ import annotations

from pathlib import Path

from croptrack.errors import InputError
from croptrack.report.batch import MANIFEST, batch_page, write_batch_report
from croptrack.report.data import SUMMARY, RunFiles
from croptrack.report.output import REPORT, is_report, write_or_warn, write_page
from croptrack.report.run import run_page, write_run_report

__all__ = [
    "REPORT",
    "RunFiles",
    "batch_page",
    "is_report",
    "run_page",
    "write_batch_report",
    "write_or_warn",
    "write_page",
    "write_report",
    "write_run_report",
]


def write_report(folder: str | Path) -> Path:
    """Rebuild FOLDER/report.html: a batch's (manifest.json) or a run's (summary.json)."""
    folder = Path(folder)
    if (folder / MANIFEST).is_file():
        return write_batch_report(folder)
    if (folder / SUMMARY).is_file():
        return write_run_report(folder)
    raise InputError(folder, f"not a croptrack run or batch folder (no {SUMMARY} or {MANIFEST})")
