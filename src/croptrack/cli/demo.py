"""`croptrack demo`: the main job on built-in data, no arguments, no network.

Renders a cotton sequence, tracks it with the ByteTrack and CropTrack presets through the same
pipeline as `croptrack track`, scores both with TrackEval and counting error, and writes the
annotated CropTrack video, metrics.json, counts.csv and a plot to the output folder.
"""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from croptrack.cli._common import MinTrackLength, user_errors
from croptrack.names import DEFAULT_EMBEDDER, DEFAULT_MIN_TRACK_LENGTH, METRIC_KEYS

if TYPE_CHECKING:
    import numpy as np
    from rich.table import Table

    from croptrack.tracker import CropTrack

PRESETS = ("bytetrack", "croptrack", "default")
VIDEO_PRESET = "default"
COUNTED_ROW = "default counted"  # its counting stage (croptrack.counting): one id per object
DATA, SEQ_NAME = "data", "cotton-demo"  # OUT/data/cotton-demo/: the rendered sequence
DEMO_FILES = ("metrics.json", "counts.csv", "metrics.png", "report.html")
MAX_DEMO_FRAMES = 100_000  # as synth
PLOT_KEYS = ("HOTA", "AssA", "IDF1", "MOTA")
SPEED_KEYS = ("tracker_ms", "pipeline_fps")
HEADERS = {
    "predicted": "count",
    "tracker_ms": "tracker ms/frame",
    "pipeline_fps": "pipeline frames/s",
}
SPEED_NOTE = (
    "tracker ms/frame: the tracker's update() alone, median CPU time (association, Kalman "
    "filter, camera motion; no decoding or embedding). pipeline frames/s: the whole run (reading "
    "frames, embedding where the preset uses appearance, tracking, writing; the video only "
    "for {video})"
)


def _counted_by_frame(rows: np.ndarray, n_frames: int, min_track_length: int) -> np.ndarray:
    """Objects counted up to each frame: an id counts at its `min_track_length`-th frame."""
    import numpy as np

    counted = np.zeros(n_frames + 1, dtype=np.int64)
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    ids, frames = rows[order, 1], rows[order, 0].astype(int)
    for track_id in np.unique(ids):
        seen = frames[ids == track_id]
        if len(seen) >= min_track_length:
            counted[seen[min_track_length - 1]] += 1
    return np.cumsum(counted)[1:]


def _plot(rows: dict[str, dict], counted: dict[str, np.ndarray], truth: np.ndarray) -> bytes:
    """PNG: the presets' main metrics side by side, and the running count against the truth."""
    import numpy as np
    from matplotlib.figure import Figure  # not at import: keeps `croptrack --help` fast

    fig = Figure(figsize=(10, 4), dpi=100, layout="constrained")
    bars, curve = fig.subplots(1, 2)
    width = 0.8 / len(rows)
    x = np.arange(len(PLOT_KEYS))
    for k, (preset, r) in enumerate(rows.items()):
        bars.bar(x + k * width, [r[key] for key in PLOT_KEYS], width, label=preset)
        curve.plot(np.arange(1, len(truth) + 1), counted[preset], label=preset)
    bars.set_xticks(x + width * (len(rows) - 1) / 2, PLOT_KEYS)
    bars.set_ylim(0, 100)
    bars.set_title("TrackEval (higher is better)")
    bars.legend()
    curve.plot(np.arange(1, len(truth) + 1), truth, "k--", label="ground truth")
    curve.set_xlabel("frame")
    curve.set_ylabel("objects counted")
    curve.set_title("Running count")
    curve.legend()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _counts_csv(rows: dict[str, dict], min_track_length: int) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(
        ["preset", "objects", "true_objects", "CountErr", "double", "missed", "min_track_length"]
    )
    for preset, r in rows.items():
        length = 1 if preset == COUNTED_ROW else min_track_length  # each of its ids counts
        err = f"{r['CountErr']:.4f}"
        writer.writerow([preset, r["predicted"], r["true"], err, r["double"], r["missed"], length])
    return buf.getvalue()


def _timed(tracker: CropTrack) -> list[float]:
    """Record the CPU seconds of each `tracker.update` call in the returned list.

    Tracking alone: the pipeline decodes and embeds ahead of `update` on a reader thread, and
    the CPU time of this thread leaves out what those threads take from a 2-core machine.
    """
    seconds: list[float] = []
    update = tracker.update

    def timed_update(
        dets: np.ndarray,
        features: np.ndarray | None = None,
        frame: np.ndarray | None = None,
        warp: np.ndarray | None = None,
    ) -> np.ndarray:
        started = time.thread_time()
        try:
            return update(dets, features, frame, warp)
        finally:
            seconds.append(time.thread_time() - started)

    tracker.update = timed_update  # type: ignore[method-assign]
    return seconds


def _table(rows: dict[str, dict], title: str) -> Table:
    from rich.table import Table

    keys = (*METRIC_KEYS, "predicted", "CountErr", "double", "missed", *SPEED_KEYS)
    table = Table(title=title)
    table.add_column("preset")
    for key in keys:
        table.add_column(HEADERS.get(key, key), justify="right")
    for preset, r in rows.items():
        table.add_row(
            preset, *(str(r[k]) if isinstance(r[k], int) else f"{r[k]:.2f}" for k in keys)
        )
    return table


@user_errors
def demo_command(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("croptrack-demo"),
    frames: Annotated[
        int, typer.Option(min=2, max=MAX_DEMO_FRAMES, help="Frames to render.")
    ] = 300,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the rendered sequence.")] = 0,
    embedder: Annotated[str, typer.Option(help="Appearance embedder.")] = DEFAULT_EMBEDDER,
    min_track_length: MinTrackLength = DEFAULT_MIN_TRACK_LENGTH,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace an earlier demo's results in OUT (OUT/croptrack.json lists them); "
            "without it a second demo into OUT is refused. Other files are never replaced.",
        ),
    ] = False,
) -> None:
    """Render a cotton sequence, track it with ByteTrack and CropTrack, compare with TrackEval.

    Writes the rendered sequence (data/), each preset's tracks (<preset>/), the annotated
    CropTrack video, metrics.json, counts.csv and metrics.png to OUT. A rerun into the same OUT
    needs --overwrite, which replaces the earlier demo's results only.
    """
    from croptrack.outputs import RECORD, claim, read_record, remove, write_record

    names = [DATA, *PRESETS, f"{SEQ_NAME}-{VIDEO_PRESET}.mp4", *DEMO_FILES]
    recorded = read_record(out / RECORD)
    remove(out, claim(out, names, recorded=recorded, overwrite=overwrite))
    write_record(out, "demo", names)  # first: a stopped demo is still known as a demo's
    import numpy as np
    from rich.console import Console
    from rich.measure import Measurement

    # the heavy parts: when the demo runs, not at import (fast --help)
    from croptrack.appearance import get_embedder
    from croptrack.config import TrackerConfig
    from croptrack.data.synth import render_sequence
    from croptrack.eval import count_scores, evaluate_arrays
    from croptrack.eval.keys import COUNTED
    from croptrack.files import atomic_write_bytes, atomic_write_text
    from croptrack.io.mot import read_gt
    from croptrack.io.source import open_source
    from croptrack.runs import track_source
    from croptrack.sinks import CountedSink, MotSink, Sink, VideoSink
    from croptrack.tracker import CropTrack

    console = Console()
    started = time.perf_counter()
    seq = render_sequence("cotton", out / DATA, name=SEQ_NAME, seed=seed, n_frames=frames)
    console.print(f"rendered {seq} ({frames} frames, level-B detections)")
    gt = read_gt(seq / "gt" / "gt.txt")
    emb = get_embedder(embedder)
    rows: dict[str, dict] = {}
    counted: dict[str, np.ndarray] = {}
    video = out / f"{seq.name}-{VIDEO_PRESET}.mp4"
    for preset in PRESETS:
        config = TrackerConfig.preset(preset)
        use = emb if config.appearance.metric != "none" else None
        src = open_source(seq, images=use is not None or preset == VIDEO_PRESET)
        mot = MotSink(out / preset / f"{seq.name}.txt")
        sinks: list[Sink] = [mot]
        stage = None
        if preset == VIDEO_PRESET:  # and the count to trust: its counting stage's
            stage = CountedSink(out / preset / f"{seq.name}{COUNTED}", src.fps)
            sinks += [stage, VideoSink(video, fps=src.fps, min_track_length=min_track_length)]
        tracker = CropTrack(config.replace(frame_rate=src.fps), embedder=use)
        update_seconds = _timed(tracker)
        stats = track_source(src, tracker, sinks, progress=True)
        scores = evaluate_arrays(gt, mot.rows, seq.name, num_frames=frames)[seq.name]
        counts = count_scores(gt, mot.rows, min_track_length)
        tracker_ms = 1000 * float(np.median(update_seconds)) if update_seconds else 0.0
        speed = {"tracker_ms": round(tracker_ms, 2), "pipeline_fps": round(stats.fps, 1)}
        rows[preset] = {**scores, **counts, **speed}
        counted[preset] = _counted_by_frame(mot.rows, frames, min_track_length)
        if stage is not None and stage.counted is not None:
            objects = stage.counted
            scores = evaluate_arrays(gt, objects, seq.name, num_frames=frames)[seq.name]
            rows[COUNTED_ROW] = {**scores, **count_scores(gt, objects, 1), **speed}
            counted[COUNTED_ROW] = _counted_by_frame(objects, frames, 1)
    truth = _counted_by_frame(gt, frames, 1)
    table = _table(rows, f"{seq.name}: TrackEval and counting, embedder {embedder}")
    # numbers, not ellipses: let a wide table overflow a narrow terminal (as `croptrack eval`)
    natural = Measurement.get(console, console.options.update_width(10_000), table).maximum
    Console(width=max(natural, console.width)).print(table)
    console.print(SPEED_NOTE.format(video=VIDEO_PRESET))
    console.print(f"true objects: {rows[PRESETS[0]]['true']}")
    atomic_write_text(out / "metrics.json", json.dumps(rows, indent=2) + "\n")
    atomic_write_text(out / "counts.csv", _counts_csv(rows, min_track_length))
    atomic_write_bytes(out / "metrics.png", _plot(rows, counted, truth))
    from croptrack.cli.report import write_demo_report
    from croptrack.report import write_or_warn

    write_or_warn(write_demo_report, out)
    console.print(
        f"wrote {video}, metrics.json, counts.csv and metrics.png to {out}/ "
        f"in {time.perf_counter() - started:.0f} s"
    )


def register(app: typer.Typer) -> None:
    """Add `croptrack demo` to the app."""
    app.command("demo")(demo_command)
