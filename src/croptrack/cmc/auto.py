"""`auto`: camera motion from the frames when there are frames, else from the detections."""

from __future__ import annotations

import numpy as np

from croptrack.cmc import register
from croptrack.cmc.detections import DetectionShift
from croptrack.cmc.frames import SparseFlowMotion


class AutoMotion:
    """Sparse optical flow on frames (exact to a fraction of a pixel), the detections' common
    shift when a frame is missing or registration fails (a blank or textureless frame)."""

    uses_frames = True  # when there are frames; boxes alone otherwise

    def __init__(self, frame_rate: float = 30.0) -> None:
        self.frames = SparseFlowMotion()
        self.boxes = DetectionShift(frame_rate=frame_rate)

    def reset(self) -> None:
        self.frames.reset()
        self.boxes.reset()

    def estimate(
        self, frame: np.ndarray | None, dets: np.ndarray, tracks: np.ndarray
    ) -> np.ndarray | None:
        warp = self.frames.estimate(frame, dets, tracks) if frame is not None else None
        if warp is None:
            return self.boxes.estimate(frame, dets, tracks)
        # Keep the box estimator's memory of the camera in step, for frames that lack images.
        self.boxes.remember(warp[:2, 2] / warp[2, 2])
        return warp


@register("auto")
def _auto(frame_rate: float = 30.0) -> AutoMotion:
    return AutoMotion(frame_rate)
