"""The motion-model seam: how a track's state is started, predicted, corrected and warped.

Every model keeps the state `Tracks` holds: `mean` (T, 8) centre x, y, aspect ratio, height and
their velocities, `cov` (T, 3, 4) the covariance blocks of kalman.py. Boxes come back out with
`kalman.xyah_to_xyxy(mean)`, so the engine, the association stages and the outputs never ask
which model moved the tracks. A model changes the state in place, over all tracks at once. The
box a run writes is the `written` state's: `mean` itself, or a model's own second estimate
(`Tracks.out_mean`, the constant-velocity filter's smoother one).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from croptrack.tracks import Tracks


class MotionModel(Protocol):
    """What `CropTrack` asks of a motion model; built as `Model(config)` (motion.MOTION_MODELS)."""

    def reset(self) -> None:
        """Forget what was learnt over the run (adapted noise, the previous frame)."""

    def initiate(self, boxes: np.ndarray, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        """(mean, cov) of new tracks from their (N, 4) x1y1x2y2 detection boxes; `tracks`: the
        tracks already there, updated this frame (a model may start new ones as they move)."""

    def predict(self, tracks: Tracks, frame: np.ndarray | None) -> None:
        """Move every track (tracked and lost) one frame ahead; `frame` for image-based models."""

    def update(self, tracks: Tracks, rows: np.ndarray, dets: np.ndarray, frame_id: int) -> None:
        """Correct the tracks `rows` with their matched detections, (len(rows), >= 5)
        x1, y1, x2, y2, score."""

    def warp(self, tracks: Tracks, homography: np.ndarray) -> None:
        """Move every track's predictions by the camera's motion (3 x 3, previous frame -> this
        one)."""

    def written(self, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        """(mean, cov), (T, 8) and (T, 3, 4): the state whose box a run writes (and smooths)."""

    def gate(self, tracks: Tracks, rows: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """(len(rows), N) bool: where each track's prediction could have produced each box."""
