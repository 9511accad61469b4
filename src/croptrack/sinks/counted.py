"""The counted tracks of a run (<name>.counted.txt): the counting stage on the whole run's rows.

Written beside the frame-by-frame result file, never instead of it, so that the tracks and
their metrics stay as they are; each id of this file is one counted object.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from croptrack.counting.config import CountingConfig
from croptrack.counting.counter import ObjectCounter
from croptrack.counting.looks import DetectionLooks
from croptrack.counting.stitch import count_objects
from croptrack.io.mot import write_results
from croptrack.sinks.mot import MotSink


class CountedSink:
    """Writes `count_objects` of the run's result rows (those its MotSink, `source`, collected)
    on close, also after a stop: the objects of the frames tracked so far. `detections` (the
    run's det.txt rows) let the stage count objects the tracker never confirmed, and, where the
    run has frames, weigh links and tell a noisy detector's false boxes by how they look
    (`DetectionLooks`); with a detector, whose boxes come as the run goes, each frame's are
    `detected` (an `ObjectCounter` keeps them, and their looks). `config` holds its thresholds
    (the defaults: None)."""

    def __init__(
        self,
        path: str | Path,
        frame_rate: float,
        source: MotSink,
        detections: np.ndarray | None = None,
        config: CountingConfig | None = None,
    ) -> None:
        self.path, self.frame_rate, self.source = Path(path), frame_rate, source
        self.config = config
        self.detections = detections
        self.looks = DetectionLooks(detections) if detections is not None else None
        self._last = 0
        self._boxes: np.ndarray | None = None  # a detector's boxes of the frame to come
        self._live = ObjectCounter(frame_rate, config) if detections is None else None
        self.counted: np.ndarray | None = None  # the stage's rows, once closed

    def detected(self, frame: int, detections: np.ndarray) -> None:  # noqa: ARG002 (`add` has it)
        """The boxes the tracker was given in the frame `add` gets next (a detector's)."""
        if self._live is not None:
            self._boxes = detections

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        self._last = frame
        if self.looks is not None:
            self.looks.add(frame, image)
        if self._live is not None and self._boxes is not None:
            self._live.update(tracks, self._boxes, frame, image)
            self._boxes = None

    def close(self, interrupted: bool = False) -> None:  # noqa: ARG002 (Sink protocol)
        if self._live is not None and self._live.frame:  # a detector's run: its boxes kept
            self.counted = self._live.objects()
            write_results(self.path, self.counted)
            return
        dets, looks = self.detections, None
        if dets is not None:  # those of the frames tracked (all but after a stop)
            seen = dets[:, 0] <= self._last
            dets = dets[seen]
            looks = self.looks.values[seen] if self.looks is not None else None
        self.counted = count_objects(
            self.source.rows,
            frame_rate=self.frame_rate,
            detections=dets,
            last_frame=self._last or None,
            looks=looks,
            det_index=self.source.det_index,
            config=self.config,
        )
        write_results(self.path, self.counted)
