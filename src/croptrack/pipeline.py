"""The frame loop and the run service under one name, the import path users know.

`croptrack.pipeline.track_stream` and the rest stay where user code imports them; the code is in
`croptrack.loop` (detections, frames and features through a tracker: `track_stream`) and
`croptrack.runs` (a source through the loop into output writers: `track_to_folder`), with
sources opened by `croptrack.io.source.open_source`.
"""

from __future__ import annotations

from croptrack.io.source import Source, has_images, open_source
from croptrack.loop import (
    NO_TRACKS,
    EmbedsAhead,
    FrameResult,
    FrameTracker,
    HoldsBack,
    detection_streams,
    embed_detections,
    frame_detections,
    results_rows,
    track_stream,
)
from croptrack.runs import (
    EMBEDDER_THREADS,
    RunStats,
    TrackOptions,
    check_embeddable,
    run_sinks,
    source_features,
    track_sequence,
    track_source,
    track_to_folder,
)
from croptrack.sinks import output_sinks

__all__ = [
    "EMBEDDER_THREADS",
    "NO_TRACKS",
    "EmbedsAhead",
    "FrameResult",
    "FrameTracker",
    "HoldsBack",
    "RunStats",
    "Source",
    "TrackOptions",
    "check_embeddable",
    "detection_streams",
    "embed_detections",
    "frame_detections",
    "has_images",
    "open_source",
    "output_sinks",
    "results_rows",
    "run_sinks",
    "source_features",
    "track_sequence",
    "track_source",
    "track_stream",
    "track_to_folder",
]
