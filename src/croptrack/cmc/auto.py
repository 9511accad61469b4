"""`auto`: camera motion from the frames when there are frames, else from the detections."""

from __future__ import annotations

import numpy as np

from croptrack.cmc.detections import DetectionShift
from croptrack.cmc.frames import OrbMotion, SparseFlowMotion


class AutoMotion:
    """Sparse optical flow on frames (exact to a fraction of a pixel); where it fails, ORB
    matching of the same two frames; the detections' common shift when a frame is missing or
    both fail (a blank or textureless frame).

    Lucas-Kanade follows corners only so far: on rendered grapes seen from a drone at 5 fps
    (jumps of ~140 px) it failed on 112 of 149 frames, where ORB (descriptors, no convergence
    radius) failed on 1 with a 5 px median error. ORB runs only on the frames flow fails on,
    on the images the flow made (downscaled 4x), so the other frames cost nothing more.
    """

    uses_frames = True  # when there are frames; boxes alone otherwise

    def __init__(self) -> None:
        self.frames = SparseFlowMotion()
        # ORB on the flow's own downscaled images: no image of its own to make every frame
        self.orb = OrbMotion(downscale=self.frames.downscale, min_side=self.frames.min_side)
        self.boxes = DetectionShift()
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # ORB's grey image, boxes

    def reset(self) -> None:
        self.frames.reset()
        self.orb.reset()
        self.boxes.reset()
        self._previous = None

    def estimate(
        self, frame: np.ndarray | None, dets: np.ndarray, tracks: np.ndarray
    ) -> np.ndarray | None:
        warp = None
        if frame is not None:
            warp = self.frames.estimate(frame, dets, tracks)
            grey = self.frames.last_grey
            if warp is None and self._previous is not None and grey is not None:
                prev_grey, prev_dets = self._previous
                if prev_grey.shape == grey.shape:
                    self.orb.size_for(frame)
                    warp = self.orb.between(prev_grey, prev_dets, grey, dets)
            self._previous = (grey, dets) if grey is not None else None
        else:
            self._previous = None
        if warp is None:
            return self.boxes.estimate(frame, dets, tracks)
        # Keep the box estimator's memory of the camera in step, for frames that lack images.
        self.boxes.remember(warp[:2, 2] / warp[2, 2])
        return warp


def auto(frame_rate: float = 30.0) -> AutoMotion:
    """The `auto` factory (croptrack.cmc.CAMERA_MOTION)."""
    del frame_rate  # the same estimator at every frame rate
    return AutoMotion()
