"""The report of a batch: one row per video of OUT/manifest.json with its counts and a link to
its own report, the season's totals, a bar chart of counts per video, and what failed."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from croptrack.errors import CropTrackError
from croptrack.report import html, plots
from croptrack.report.data import COUNTS, SUMMARY, read_counts, read_json
from croptrack.report.output import REPORT, write_page

MANIFEST = "manifest.json"  # croptrack.batch.manifest.MANIFEST (not imported: no Dask here)


@dataclass(frozen=True)
class VideoRow:
    """One source of the batch as the report shows it."""

    name: str
    status: str
    error: str | None
    counts: dict[str, int]
    summary: dict[str, Any]
    report: bool

    @classmethod
    def read(cls, out: Path, name: str, entry: dict[str, Any]) -> VideoRow:
        """The source `name` from its manifest entry and its folder's files; an unreadable
        file is the row's error (the other rows are still shown)."""
        folder = out / name
        error = entry.get("error")
        counts: dict[str, int] = {}
        summary: dict[str, Any] = {}
        try:
            if (folder / SUMMARY).is_file():
                summary = read_json(folder / SUMMARY, "run summary")
            if (folder / COUNTS).is_file():
                counts = read_counts(folder / COUNTS)
        except CropTrackError as exc:
            error = error or str(exc)
        status = str(entry.get("status", "unknown"))
        return cls(name, status, error, counts, summary, (folder / REPORT).is_file())


def write_batch_report(out: str | Path) -> Path:
    """Write OUT/report.html for the batch in `out` (its manifest.json); returns its path."""
    out = Path(out)
    return write_page(out / REPORT, batch_page(out))


def batch_page(out: Path) -> str:
    """The page of the batch in `out`, from its manifest and each source's files."""
    sources = read_json(out / MANIFEST, "croptrack batch manifest").get("sources")
    if not isinstance(sources, dict):
        sources = {}
    rows = [VideoRow.read(out, n, e) for n, e in sorted(sources.items()) if isinstance(e, dict)]
    done = [r for r in rows if r.status == "done"]
    classes = sorted({c for r in rows for c in r.counts if c != "all"})
    by_status = {s: sum(r.status == s for r in rows) for s in ("done", "failed", "skipped")}
    subtitle = ", ".join(f"{n} {s}" for s, n in by_status.items()) + f" of {len(rows)} sources"
    body = [_videos(rows, classes)]
    if done:
        counts = {r.name: r.counts for r in done}
        body.append(
            html.section(
                "Counts per video",
                html.image(plots.counts_per_video(counts, classes), "counts per video"),
                id_="chart",
            )
        )
    body.append(_problems(rows))
    files = [n for n in (MANIFEST, COUNTS) if (out / n).is_file()]
    body.append(html.section("Files", html.links(files)))
    return html.page(f"croptrack batch: {out.resolve().name}", subtitle, [b for b in body if b])


def _videos(rows: list[VideoRow], classes: list[str]) -> str:
    header = [
        "video",
        "status",
        *(f"class {c}" for c in classes),
        "all",
        "frames",
        "frame rate",
        "tracking frames/s",
        "report",
    ]
    table_rows = []
    for r in rows:
        rate = (r.summary.get("tracker") or {}).get("frame_rate")
        link = html.link(f"{r.name}/{REPORT}", "report") if r.report else ""
        table_rows.append(
            (
                r.name,
                html.Raw(html.status(r.status)),
                *(r.counts.get(c) for c in classes),
                r.counts.get("all"),
                r.summary.get("frames"),
                f"{rate:g} fps" if isinstance(rate, int | float) else None,
                r.summary.get("fps"),
                link,
            )
        )
    done = [r for r in rows if r.status == "done"]
    total = (
        "season total",
        f"{len(done)} done",
        *(sum(r.counts.get(c, 0) for r in done) for c in classes),
        sum(r.counts.get("all", 0) for r in done),
        sum(int(r.summary.get("frames") or 0) for r in done),
        None,
        None,
        None,
    )
    return html.section(
        "Videos", html.table(header, table_rows, id_="videos", total=total), id_="batch-videos"
    )


def _problems(rows: list[VideoRow]) -> str:
    failed = [f"{r.name}: {r.error or 'no error recorded'}" for r in rows if r.status == "failed"]
    skipped = [f"{r.name}: {r.error or 'skipped'}" for r in rows if r.status == "skipped"]
    other = [f"{r.name}: {r.status}" for r in rows if r.status not in ("done", "failed", "skipped")]
    parts = []
    for title, lines in (
        ("Failed", failed),
        ("Skipped (not sources)", skipped),
        ("Not finished", other),
    ):
        if lines:
            parts += [f"<h3>{html.escape(title)}</h3>", html.items(lines)]
    return html.section("Failures", *(parts or [html.paragraph("None.")]), id_="failures")
