"""Where a run's per-frame tracks go: result file, annotated video, counts, summary.

Every sink takes `add(frame, image_or_None, tracks)` once per frame (tracks as CropTrack's
(M, 8) output) and `close(interrupted)` once at the end, also after Ctrl-C, so that each one
writes what it has atomically and a stopped run still leaves valid files behind.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from croptrack.counting.config import DEFAULT_COUNTING, CountingConfig
from croptrack.counting.tables import count_outputs
from croptrack.counting.zones import ZoneSpec
from croptrack.eval.keys import COUNTED
from croptrack.outputs import check_name, claim, read_record, remove
from croptrack.report.output import REPORT
from croptrack.sinks.counted import CountedSink
from croptrack.sinks.counts import CountsSink
from croptrack.sinks.mot import MotSink
from croptrack.sinks.show import ShowSink
from croptrack.sinks.summary import SummarySink
from croptrack.sinks.video import VideoSink

__all__ = [
    "CountedSink",
    "CountsSink",
    "MotSink",
    "ShowSink",
    "Sink",
    "SummarySink",
    "VideoSink",
    "feed",
    "output_sinks",
]

SUMMARY = "summary.json"


class Sink(Protocol):
    """Receives a run frame by frame; `close` writes its file(s).

    A sink may also have `fail(reason)`, called before `close` when the run stopped on an
    error (SummarySink records it as "failed"), and `detected(frame, detections)`, called
    before `add` with the boxes the tracker was given that frame (det.txt's or a detector's:
    the counting stage weighs them).
    """

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None: ...

    def close(self, interrupted: bool = False) -> None: ...


def output_sinks(
    out: str | Path,
    name: str,
    *,
    fps: float,
    min_track_length: int,
    video: bool = True,
    video_width: int = 0,
    summary: dict[str, Any] | None = None,
    overwrite: bool = True,
    class_names: dict[int, str] | None = None,
    show: bool = False,
    inputs: Iterable[str | Path | None] = (),
    blank: tuple[int, int] | None = None,
    zones: Sequence[ZoneSpec] = (),
    counting: CountingConfig | None = DEFAULT_COUNTING,
) -> list[Sink]:
    """The outputs of `croptrack track` in `out`: <name>.txt, <name>.mp4, counts.csv, summary.json.

    Checked first by the output policy (`croptrack.outputs.claim`): `name` is a file name, no
    output is one of `inputs` (the source's files) or lies inside one, and files of these names
    already in `out` must be an earlier run's, listed in its summary.json: ConfigError unless
    `overwrite`, else removed now, so that the summary never lists an earlier run's video as
    this one's. The summary comes last so that it is written after (and lists) the other files.
    `blank` (width, height): the run has no images; the video draws on black of that size.
    `zones` (lines, polygons) add zones.csv; counts.png is the running count; `counting` (its
    thresholds; None: off) adds the counting stage (<name>.counted.txt, counts.csv's
    `counted`), which also weighs the detections the tracks left unexplained (`feed`'s).
    `class_names` label the counts and the video's; `video_width` > 0 shrinks wider frames for
    the video; `show` adds a live window (ShowSink: call `display_problem` first).
    """
    out = Path(out)
    check_name(name)
    counted = f"{name}{COUNTED}"  # the counting stage's merged ids (croptrack.counting.stitch)
    stage_on = counting is not None
    outputs = [f"{name}.txt", *([f"{name}.mp4"] if video else []), *([counted] if stage_on else [])]
    outputs += count_outputs(bool(zones))
    outputs.append(SUMMARY)
    recorded = read_record(out / SUMMARY)
    claimed = [*outputs, REPORT]  # report.html: written after the run (croptrack.report)
    claimed += [counted] if not stage_on else []  # an earlier run's, which this one would not be
    claimed += [n for n in count_outputs(zones=True) if n not in outputs]  # an earlier zones.csv
    earlier = claim(
        out, claimed, inputs=inputs, recorded=recorded, record=SUMMARY, overwrite=overwrite
    )
    remove(out, earlier)
    mot = MotSink(out / outputs[0])
    stage = CountedSink(out / counted, fps, counting) if stage_on else None
    sinks: list[Sink] = [mot, *([stage] if stage else [])]
    if video:
        sinks.append(
            VideoSink(
                out / outputs[1],
                fps=fps,
                min_track_length=min_track_length,
                class_names=class_names,
                max_width=video_width,
                blank=blank,
            )
        )
    if show:
        sinks.append(ShowSink(min_track_length=min_track_length, class_names=class_names))
    sinks.append(
        CountsSink(
            out, min_track_length=min_track_length, names=class_names, zones=zones, counted=stage
        )
    )
    meta = {**(summary or {}), "outputs": outputs}
    sinks.append(SummarySink(out / SUMMARY, min_track_length=min_track_length, meta=meta))
    return sinks


def feed(
    sinks: Sequence[Sink],
    frame: int,
    image: np.ndarray | None,
    tracks: np.ndarray,
    detections: np.ndarray | None = None,
) -> None:
    """Give one frame to every sink (its `detections` first to a sink that takes them). A Ctrl-C
    between two sinks is held until the last has the frame, so that the results, the video and
    the summary's frame count agree on a stop."""
    stopped = False
    for sink in sinks:
        try:
            if detections is not None and callable(detected := getattr(sink, "detected", None)):
                detected(frame, detections)
            sink.add(frame, image, tracks)
        except KeyboardInterrupt:
            stopped = True
    if stopped:
        raise KeyboardInterrupt
