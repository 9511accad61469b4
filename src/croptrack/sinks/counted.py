"""The counted tracks of a run (<name>.counted.txt): the counting stage on the whole run's rows.

Written beside the frame-by-frame result file, never instead of it, so that the tracks and
their metrics stay as they are; each id of this file is one counted object.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from croptrack.counting.config import CountingConfig
from croptrack.counting.counter import ObjectCounter
from croptrack.io.mot import write_results


class CountedSink:
    """Writes the counting stage's objects of a run on close, also after a stop: those of the
    frames tracked so far. Each frame's tracks come with the boxes the tracker was given
    (`detected`, det.txt's or a detector's) and the frame, and an `ObjectCounter` keeps them:
    the stage counts the objects the tracker never confirmed, and where there are frames weighs
    links and tells a noisy detector's false boxes by how they look. `config` holds its
    thresholds (the defaults: None)."""

    def __init__(self, path: str | Path, frame_rate: float, config: CountingConfig | None = None):
        self.path = Path(path)
        self.counter = ObjectCounter(frame_rate, config)
        self._boxes: np.ndarray | None = None  # the boxes of the frame `add` gets next
        self.counted: np.ndarray | None = None  # the stage's rows, once closed

    def detected(self, frame: int, detections: np.ndarray) -> None:  # noqa: ARG002 (`add` has it)
        """The boxes the tracker was given in the frame `add` gets next."""
        self._boxes = detections

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        boxes, self._boxes = self._boxes, None
        self.counter.update(tracks, boxes, frame, image if boxes is not None else None)

    def close(self, interrupted: bool = False) -> None:  # noqa: ARG002 (Sink protocol)
        self.counted = self.counter.objects()
        write_results(self.path, self.counted)
