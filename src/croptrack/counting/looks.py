"""How each detection looks, for the counting stage: a colour histogram of its box in its frame.

A noisy detector's persistent false boxes (a leaf, a shadow) are tracked like objects and score
like them, but they do not look like them: on rendered cotton at level R the mean histogram of
each short counted track that is false has cosine 0.60-0.86 to the mean of the long tracks,
that of each short true one 0.80-0.98 (grapes from a drone: 0.65-0.96 against 0.89-0.99;
2026-12-24). The stage weighs that beside the scores (`evidence._scored_as_false`) where frames
exist. The histograms are the `hsv` embedder's (no model) of one stripe on a 32 x 32 crop, 36
numbers a detection kept as float16: about 1 ms a 1920 x 1080 frame of 22 boxes.
"""

from __future__ import annotations

import numpy as np

from croptrack.appearance.hsv import HSVEmbedder
from croptrack.io.mot import frame_index, tlwh_to_xyxy

__all__ = ["DetectionLooks"]


class DetectionLooks:
    """Collects, frame by frame, the look of every detection of `det` (det.txt rows): `add`
    each frame's image as the run reaches it (a sink: `add(frame, image, tracks)`); `values`
    (len(det), 36), NaN for a detection whose frame was not seen."""

    def __init__(self, det: np.ndarray) -> None:
        self.det = det
        self._by_frame = frame_index(det[:, 0]) if len(det) else {}
        self._embedder = HSVEmbedder(stripes=1, crop_size="32x32")
        self._values = np.full((len(det), self._embedder.dim), np.nan, np.float16)

    def add(self, frame: int, image: np.ndarray | None, tracks: object = None) -> None:  # noqa: ARG002 (Sink protocol)
        rows = self._by_frame.get(frame)
        if image is None or rows is None:
            return
        looks = self._embedder.embed(image, tlwh_to_xyxy(self.det[rows, 2:6]))
        self._values[rows] = looks.astype(np.float16)

    def close(self, interrupted: bool = False) -> None:  # noqa: ARG002 (Sink protocol)
        """Nothing to write: the counting stage reads `values`."""

    @property
    def values(self) -> np.ndarray:
        return self._values.astype(np.float32)
