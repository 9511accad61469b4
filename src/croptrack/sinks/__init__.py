"""Where a run's per-frame tracks go: result file, annotated video, counts, summary.

Every sink takes `add(frame, image_or_None, tracks)` once per frame (tracks as CropTrack's
(M, 8) output) and `close(interrupted)` once at the end, also after Ctrl-C, so that each one
writes what it has atomically and a stopped run still leaves valid files behind.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from croptrack.sinks.counts import CountsSink
from croptrack.sinks.mot import MotSink, mot_rows
from croptrack.sinks.summary import SummarySink
from croptrack.sinks.video import VideoSink

__all__ = ["CountsSink", "MotSink", "Sink", "SummarySink", "VideoSink", "mot_rows", "output_sinks"]


class Sink(Protocol):
    """Receives a run frame by frame; `close` writes its file(s)."""

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None: ...

    def close(self, interrupted: bool = False) -> None: ...


def output_sinks(
    out: str | Path,
    name: str,
    *,
    fps: float,
    min_track_length: int,
    video: bool = True,
    summary: dict[str, Any] | None = None,
) -> list[Sink]:
    """The outputs of `croptrack track` in `out`: <name>.txt, <name>.mp4, counts.csv, summary.json.

    The summary comes last so that it is written after (and lists) the other files.
    """
    out = Path(out)
    sinks: list[Sink] = [MotSink(out / f"{name}.txt")]
    if video:
        sinks.append(VideoSink(out / f"{name}.mp4", fps=fps, min_track_length=min_track_length))
    sinks.append(CountsSink(out / "counts.csv", min_track_length=min_track_length))
    outputs = [p.name for p in (getattr(s, "path", None) for s in sinks) if p is not None]
    meta = {**(summary or {}), "outputs": [*outputs, "summary.json"]}
    sinks.append(SummarySink(out / "summary.json", min_track_length=min_track_length, meta=meta))
    return sinks
