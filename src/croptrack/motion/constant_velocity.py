"""The paper's motion model: ByteTrack's constant-velocity Kalman filter with NSA noise.

The math is kalman.py's (batched, block covariance); this class adds what the tracker chose
around it: how a lost track moves (`motion.lost_motion`), the aspect ratio's process noise and the
process noise adapted to the video (kalman.NoiseScale).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from croptrack import kalman
from croptrack.tracks import Tracks, TrackState

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig

TRACKED = int(TrackState.TRACKED)


class ConstantVelocity:
    """x, y, a, h move by their own velocities; a lost track by `motion.lost_motion`'s choice."""

    def __init__(self, config: TrackerConfig) -> None:
        self.nsa = config.motion.nsa
        self.aspect_std = config.motion.aspect_noise
        self.lost_motion = config.motion.lost_motion
        self.birth_motion = config.motion.birth_motion
        self._noise = (
            config.motion.noise_adaptation,
            config.motion.noise_scale_min,
            config.motion.noise_scale_max,
        )
        self.reset()

    def reset(self) -> None:
        self.noise = kalman.NoiseScale(*self._noise)

    def initiate(self, boxes: np.ndarray, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        mean, cov = kalman.initiate(kalman.xyxy_to_xyah(boxes))
        if self.birth_motion == "neighbours" and len(mean):
            # measured: confirmed, matched this frame, with two velocity updates since (re)birth
            measured = (tracks.det_index >= 0) & tracks.activated & (tracks.length >= 2)
            if measured.any():
                mean[:, 4:6] = neighbour_velocity(mean[:, :2], tracks.mean[measured])
        return mean, cov

    def predict(self, tracks: Tracks, frame: np.ndarray | None = None) -> None:  # noqa: ARG002
        if len(tracks):
            tracks.mean, tracks.cov = self.step(self.moving(tracks), tracks.cov)

    def moving(self, tracks: Tracks) -> np.ndarray:
        """A copy of the tracks' state holding the velocity each moves by in this step."""
        mean = tracks.mean.copy()
        lost = tracks.state != TRACKED
        mean[lost, 7] = 0.0  # ByteTrack: a lost track's height stops changing
        if self.lost_motion == "static":
            mean[lost, 4:] = 0.0  # crops stand still; the camera's motion is the warp's
        elif self.lost_motion == "neighbours" and lost.any() and not lost.all():
            mean[lost, 4:6] = neighbour_velocity(mean[lost, :2], mean[~lost])
        return mean

    def step(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One constant-velocity prediction of `mean` (already holding its velocities)."""
        return kalman.multi_predict(mean, cov, self.aspect_std, self.noise.scale)

    def update(self, tracks: Tracks, rows: np.ndarray, dets: np.ndarray, frame_id: int) -> None:
        measurement = kalman.xyxy_to_xyah(dets[:, :4])
        mean, cov = tracks.mean[rows], tracks.cov[rows]
        plain = None  # R without NSA, computed once for both uses
        if self.noise.rate:  # the process noise follows consecutive innovations' correlation
            plain = kalman.measurement_noise(mean)
            innovation = kalman.normalised_innovation(mean, cov, measurement, plain)
            consecutive = tracks.last_frame[rows] == frame_id - 1  # (a new track's row: nan)
            self.noise.observe(tracks.innovation[rows[consecutive]], innovation[consecutive])
            tracks.innovation[rows] = innovation
        tracks.mean[rows], tracks.cov[rows] = kalman.multi_update(
            mean, cov, measurement, dets[:, 4], self.nsa, plain
        )

    def warp(
        self, mean: np.ndarray, cov: np.ndarray, homography: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return kalman.warp(mean, cov, homography)

    def gate(self, tracks: Tracks, rows: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """DeepSORT's gate: squared Mahalanobis distance within the chi-square 95 % point."""
        d2 = kalman.gating_distance(tracks.mean[rows], tracks.cov[rows], kalman.xyxy_to_xyah(boxes))
        return d2 <= kalman.CHI2_95_4DOF


def neighbour_velocity(centres: np.ndarray, neighbours: np.ndarray, k: int = 5) -> np.ndarray:
    """NTrack's idea: a track moves as its neighbours do. The median velocity (x, y) of the k
    nearest of `neighbours` (M >= 1 rows of the state) to each of the (N, 2) `centres`: a lost
    track's, not its own velocity from before it was lost; a new track's, not none."""
    d2 = np.sum((centres[:, None, :] - neighbours[None, :, :2]) ** 2, axis=2)
    k = min(k, len(neighbours))
    nearest = np.argpartition(d2, k - 1, axis=1)[:, :k]
    return np.median(neighbours[:, 4:6][nearest], axis=1)
