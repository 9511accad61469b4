"""NTrack's motion model: each track's centre moves by the dense optical flow in its box.

The flow (croptrack.cmc.flow, OpenCV: imported only when this model is built) replaces the
centre's own velocity; the size, and every track on a frame-less call, move as the inner model
says (constant velocity).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from croptrack import kalman
from croptrack.motion.constant_velocity import ConstantVelocity
from croptrack.notices import Notices
from croptrack.tracks import Tracks

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig


class DenseFlowMotion:
    """The inner model's prediction with each centre shifted by the flow instead."""

    def __init__(self, config: TrackerConfig) -> None:
        from croptrack.cmc.flow import DenseFlow

        self.flow = DenseFlow()
        self.inner = ConstantVelocity(config, own_output=False)  # `mean` moves by the flow
        self.notices = Notices()  # said as the tracker says its other notes, once a run

    def reset(self) -> None:
        self.inner.reset()
        self.flow.reset()
        self.notices.reset()

    def initiate(self, boxes: np.ndarray, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.initiate(boxes, tracks)

    def predict(self, tracks: Tracks, frame: np.ndarray | None = None) -> None:
        shifts = self._shifts(tracks, frame)  # before any track moves: flow starts at their boxes
        if len(tracks) == 0:
            return
        mean = self.inner.moving(tracks)
        if shifts is not None:
            mean[:, 4:6] = 0.0  # the flow, not the track's velocity, moves its centre
        tracks.mean, tracks.cov = self.inner.step(mean, tracks.cov)
        if shifts is not None:
            tracks.mean[:, :2] += shifts

    def _shifts(self, tracks: Tracks, frame: np.ndarray | None) -> np.ndarray | None:
        """Each track's displacement by the flow in its box; None without a frame (the inner
        model then moves it, said once)."""
        if frame is None:
            self.notices.info("no-frames", "the dense flow needs frames and got none: motion only")
            return None
        return self.flow.shifts(frame, kalman.xyah_to_xyxy(tracks.mean))

    def update(self, tracks: Tracks, rows: np.ndarray, dets: np.ndarray, frame_id: int) -> None:
        self.inner.update(tracks, rows, dets, frame_id)

    def warp(self, tracks: Tracks, homography: np.ndarray) -> None:
        self.inner.warp(tracks, homography)

    def written(self, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.written(tracks)

    def gate(self, tracks: Tracks, rows: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return self.inner.gate(tracks, rows, boxes)
