"""The report of one run: what ran, what it counted, how the count grew, which tracks were
short or merged, where ids broke, next to the video."""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

from croptrack.io.mot import read_gt
from croptrack.names import DEFAULT_MIN_TRACK_LENGTH
from croptrack.report import html, plots
from croptrack.report.data import (
    SUMMARY,
    RunFiles,
    TrackTable,
    busiest,
    count_curve,
    read_counts,
    read_json,
    run_class,
)
from croptrack.report.frames import key_frames, thumbnails
from croptrack.report.output import REPORT, check_page, list_in_summary, write_page

BUSY_FRAMES = 5  # frames with the most new ids listed under the per-frame plot
VIDEO_NOTE = (
    "The video is MPEG-4 Part 2 (mp4v), which most browsers do not play inline: open {name} "
    "in a video player (VLC, mpv) if the player stays black. The key frames above are from it."
)
MOTION_NOTE = (
    "Motion is the median shift of the boxes tracked in both frames: the camera's own motion "
    "over static crops (the tracker's camera-motion estimate is not recorded in the run's files)."
)


def write_run_report(folder: str | Path, name: str | None = None) -> Path:
    """Write FOLDER/report.html for the `croptrack track` run in `folder` and list it in its
    summary.json; returns its path."""
    files = RunFiles.find(folder, name)
    page, path = run_page(files), files.folder / REPORT
    check_page(path)
    list_in_summary(files.folder / SUMMARY)  # listed first: a stop in between leaves no stray file
    return write_page(path, page)


def run_page(files: RunFiles) -> str:
    """The page of a run, from its files."""
    s = files.summary
    counts = read_counts(files.counts) if files.counts is not None else None
    min_length = int(s.get("min_track_length") or DEFAULT_MIN_TRACK_LENGTH)
    default = run_class(counts, files.track_class)
    tracks = TrackTable.read(files.tracks, default) if files.tracks is not None else None
    counted = TrackTable.read(files.counted) if files.counted is not None else None
    n_frames = int(s.get("frames") or (tracks.n_frames if tracks is not None else 0))
    if counts is None and tracks is not None:
        counts = _counts_of(tracks, min_length)
    body = [
        html.columns(_counts(counts or {}, s, counted), _summary(files)),
        *_video(files, tracks, n_frames),
        _count_plot(files, tracks, counted, min_length, n_frames),
    ]
    if tracks is not None and n_frames:
        body += [_per_frame(tracks, n_frames), _timeline(tracks, counted, min_length)]
    body += [_figures(files), _metrics(files), _files(files), _details(s)]
    status = s.get("status", "unknown")
    return html.page(
        f"croptrack run: {files.name}",
        f"{s.get('source', files.folder)} ({status})",
        [b for b in body if b],
    )


def _counts_of(tracks: TrackTable, min_length: int) -> dict[str, int]:
    """counts.csv's table from the track file: tracks of >= min_length frames per class."""
    per_class = Counter(tracks.classes[tracks.length >= min_length].tolist())
    return {**dict(sorted(per_class.items())), "all": sum(per_class.values())}


def _summary(files: RunFiles) -> str:
    s = files.summary
    tracker = s.get("tracker") if isinstance(s.get("tracker"), dict) else {}
    rows = [
        ("source", s.get("source")),
        ("detections", s.get("detections")),
        ("config", s.get("config")),
        ("embedder", s.get("embedder")),
        ("frame rate", f"{tracker['frame_rate']:g} fps" if "frame_rate" in tracker else None),
        ("frame rate from", s.get("frame_rate_from")),
        ("frames", s.get("frames")),
        ("tracking speed", f"{s['fps']:g} frames/s" if s.get("fps") else None),
        ("seconds", s.get("seconds")),
        ("tracks (ids)", s.get("tracks")),
        (f"counted (ids of >= {s.get('min_track_length')} frames)", s.get("counted")),
    ]
    table = html.table(["", "value"], [(k, v) for k, v in rows if v is not None], id_="summary")
    parts = [f"<p>status {html.status(str(s.get('status', 'unknown')))}</p>", table]
    if s.get("error"):
        parts.append(html.paragraph(f"error: {s['error']}"))
    warnings = s.get("warnings") or []
    parts.append(html.items(warnings, "warn") if warnings else html.paragraph("No warnings."))
    return html.section("Summary", *parts, id_="run-summary")


def _counts(counts: dict[str, int], s: dict, counted: TrackTable | None) -> str:
    rows = [(f"class {c}", n) for c, n in counts.items() if c != "all"]
    total = ("all", counts.get("all", sum(n for _, n in rows)))
    note = (
        []
        if s.get("min_track_length") is None
        else [
            html.paragraph(
                f"An id counts once seen in {s['min_track_length']} frames (counts.csv)."
            )
        ]
    )
    if counted is not None:
        note.append(
            html.paragraph(
                f"Counting stage ({counted.ids.size} objects after merging tracks of one object)."
            )
        )
    return html.section(
        "Counts",
        html.table(["class", "objects"], rows, id_="counts", total=total),
        *note,
        id_="run-counts",
    )


def _video(files: RunFiles, tracks: TrackTable | None, n_frames: int) -> list[str]:
    if files.video is None:
        return []
    href = os.path.relpath(files.video, files.folder)
    player = f'<video controls preload="metadata" src="{html.escape(href)}"></video>'
    parts = []
    if tracks is not None and n_frames:
        _, new = tracks.per_frame(n_frames)
        shots = thumbnails(files.video, key_frames(new))
        figures = [
            f"<figure>{html.image(jpeg, f'frame {f}', mime='image/jpeg', css='thumb')}"
            f"<figcaption>frame {f}: {int(new[f - 1])} new ids</figcaption></figure>"
            for f, jpeg in shots.items()
        ]
        parts.append('<div class="grid">' + "".join(figures) + "</div>")
    note = html.escape(VIDEO_NOTE.format(name=href))
    parts += [player, f"<p>{html.link(href).html}: {note}</p>"]
    return [html.section("Video and key frames", *parts, id_="video")]


def _count_plot(
    files: RunFiles,
    tracks: TrackTable | None,
    counted: TrackTable | None,
    min_length: int,
    n_frames: int,
) -> str:
    """The run's own count plot if it wrote one (a PNG named *count*), else one drawn here."""
    own = [p for p in files.figures if "count" in p.name]
    if own:
        plots_ = (html.image(p.read_bytes(), p.name) for p in own)
        return html.section("Cumulative count", *plots_, id_="count")
    if tracks is None or not n_frames:
        return ""
    curves = {f"tracks of >= {min_length} frames": tracks.counted_by_frame(min_length, n_frames)}
    if counted is not None:
        curves["counting stage"] = counted.counted_by_frame(1, n_frames)
    if files.truth is not None:
        truth = read_gt(files.truth)
        curves["ground truth"] = count_curve(truth[truth[:, 6] > 0], 1, n_frames)
    return html.section(
        "Cumulative count", html.image(plots.count_curves(curves), "count"), id_="count"
    )


def _per_frame(tracks: TrackTable, n_frames: int) -> str:
    per_frame, new = tracks.per_frame(n_frames)
    motion = tracks.apparent_motion(n_frames)
    lines = [f"frame {f}: {new[f - 1]} new ids" for f in busiest(new, BUSY_FRAMES)]
    empty = int((per_frame == 0).sum())
    parts = [
        html.image(plots.per_frame(per_frame, new, motion), "per frame"),
        html.paragraph(MOTION_NOTE),
    ]
    if lines:
        parts += [
            html.paragraph("Frames with the most new ids after the first:"),
            html.items(lines),
        ]
    if empty:
        parts.append(html.paragraph(f"{empty} of {n_frames} frames have no track."))
    return html.section("Per frame", *parts, id_="per-frame")


def _timeline(tracks: TrackTable, counted: TrackTable | None, min_length: int) -> str:
    merged = tracks.merged_groups(counted) if counted is not None else {}
    colours = plots.class_colours(sorted(set(tracks.classes.tolist())))
    short = int((tracks.length < min_length).sum())
    text = f"{len(tracks.ids)} tracks; {short} shorter than {min_length} frames (grey, not counted)"
    if counted is not None:
        objects = len(set(merged.values()))
        text += f"; {len(merged)} merged into {objects} objects by the counting stage."
    else:
        text += ". No counting-stage file (NAME.counted.txt), so no merges are shown."
    return html.section(
        "Track timeline",
        html.image(plots.timeline(tracks, min_length, merged, colours), "timeline"),
        html.paragraph(text),
        id_="timeline",
    )


def _figures(files: RunFiles) -> str:
    other = [html.image(p.read_bytes(), p.name) for p in files.figures if "count" not in p.name]
    return html.section("Figures", *other) if other else ""


def _metrics(files: RunFiles) -> str:
    """metrics.json ({row: {metric: value}}: `croptrack eval --json`, the demo's) as a table."""
    if files.metrics is None:
        return ""
    data = read_json(files.metrics, "metrics")
    rows = {k: v for k, v in data.items() if isinstance(v, dict)}
    keys = list(
        dict.fromkeys(k for r in rows.values() for k, v in r.items() if isinstance(v, int | float))
    )
    table = html.table(
        ["", *keys], [(name, *(r.get(k) for k in keys)) for name, r in rows.items()], id_="metrics"
    )
    return html.section("Metrics against ground truth", table, id_="run-metrics")


def _files(files: RunFiles) -> str:
    paths = [files.tracks, files.counted, files.video, files.counts, files.metrics]
    outputs = files.summary.get("outputs", [])
    listed = [files.folder / n for n in outputs if isinstance(n, str) and n != REPORT]
    seen = dict.fromkeys(p for p in [*paths, *listed] if p is not None and p.is_file())
    return html.section("Files", html.links(os.path.relpath(p, files.folder) for p in seen))


def _details(s: dict) -> str:
    keep = {k: s[k] for k in ("tracker", "versions") if k in s}
    if not keep:
        return ""
    text = html.escape(json.dumps(keep, indent=2))
    return html.section(
        "Configuration",
        f"<details><summary>tracker configuration and "
        f"versions</summary><pre>{text}</pre></details>",
    )
