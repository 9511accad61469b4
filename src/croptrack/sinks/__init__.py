"""Where a run's per-frame tracks go: result file, annotated video, counts, summary.

Every sink takes `add(frame, image_or_None, tracks)` once per frame (tracks as CropTrack's
(M, 8) output) and `close(interrupted)` once at the end, also after Ctrl-C, so that each one
writes what it has atomically and a stopped run still leaves valid files behind.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from croptrack.errors import ConfigError
from croptrack.sinks.counts import CountsSink
from croptrack.sinks.mot import MotSink, mot_rows
from croptrack.sinks.show import ShowSink
from croptrack.sinks.summary import SummarySink
from croptrack.sinks.video import VideoSink

__all__ = [
    "CountsSink",
    "MotSink",
    "ShowSink",
    "Sink",
    "SummarySink",
    "VideoSink",
    "feed",
    "mot_rows",
    "output_sinks",
]

SUMMARY = "summary.json"


class Sink(Protocol):
    """Receives a run frame by frame; `close` writes its file(s).

    A sink may also have `fail(reason)`, called before `close` when the run stopped on an
    error (SummarySink records it as "failed").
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
) -> list[Sink]:
    """The outputs of `croptrack track` in `out`: <name>.txt, <name>.mp4, counts.csv, summary.json.

    The summary comes last so that it is written after (and lists) the other files. Files of
    these names already in `out` are an earlier run's results: ConfigError unless `overwrite`,
    else removed now, so that the summary never lists an earlier run's video as this one's.
    `class_names` label the video's per-class counts; `video_width` > 0 shrinks wider frames for
    the video; `show` adds a live window (ShowSink: call `display_problem` first).
    """
    out = Path(out)
    sinks: list[Sink] = [MotSink(out / f"{name}.txt")]
    if video:
        sinks.append(
            VideoSink(
                out / f"{name}.mp4",
                fps=fps,
                min_track_length=min_track_length,
                class_names=class_names,
                max_width=video_width,
            )
        )
    if show:
        sinks.append(ShowSink(min_track_length=min_track_length, class_names=class_names))
    sinks.append(CountsSink(out / "counts.csv", min_track_length=min_track_length))
    outputs = [p.name for p in (getattr(s, "path", None) for s in sinks) if p is not None]
    meta = {**(summary or {}), "outputs": [*outputs, SUMMARY]}
    _clear_earlier(out, meta["outputs"], overwrite)
    sinks.append(SummarySink(out / SUMMARY, min_track_length=min_track_length, meta=meta))
    return sinks


def feed(sinks: Sequence[Sink], frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
    """Give one frame to every sink. A Ctrl-C between two sinks is held until the last has the
    frame, so that the results, the video and the summary's frame count agree on a stop."""
    stopped = False
    for sink in sinks:
        try:
            sink.add(frame, image, tracks)
        except KeyboardInterrupt:
            stopped = True
    if stopped:
        raise KeyboardInterrupt


def _clear_earlier(out: Path, names: list[str], overwrite: bool) -> None:
    earlier = [n for n in names if (out / n).is_file()]
    if earlier and not overwrite:
        raise ConfigError(
            f"{out}: holds the results of an earlier run ({', '.join(earlier)}); "
            "pass --overwrite to replace them, or choose another --out"
        )
    for n in earlier:
        (out / n).unlink()
