"""The paper's motion model: ByteTrack's constant-velocity Kalman filter with NSA noise.

The math is kalman.py's (batched, block covariance); this class adds what the tracker chose
around it: how a lost track moves (`motion.lost_motion`), the aspect ratio's process noise, the
process noise adapted to the video (kalman.NoiseScale) and, for the box written out, a second
filter of the same model on the same detections whose noise may fall further
(`motion.output_noise_min`): the association needs a filter that follows an object as it turns,
the written box one that weighs a jittery detector's box by the boxes around it.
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

    def __init__(self, config: TrackerConfig, *, own_output: bool = True) -> None:
        """`own_output` False: the written box is the association's filter's whatever the
        configuration (a model that moves `mean` by other means, croptrack.motion.dense_flow)."""
        motion = config.motion
        self.nsa = motion.nsa
        self.aspect_std = motion.aspect_noise
        self.lost_motion = motion.lost_motion
        self.birth_motion = motion.birth_motion
        self._noise = (motion.noise_adaptation, motion.noise_scale_min, motion.noise_scale_max)
        # the written box's own filter: where its noise adapts, and to another floor
        own = own_output and not config.unread(["motion.output_noise_min"])
        self._out_noise = (
            (motion.noise_adaptation, motion.output_noise_min, motion.noise_scale_max)
            if own and motion.output_noise_min != motion.noise_scale_min
            else None
        )
        self.reset()

    def reset(self) -> None:
        self.noise = kalman.NoiseScale(*self._noise)
        self.out_noise = kalman.NoiseScale(*self._out_noise) if self._out_noise else None

    def initiate(self, boxes: np.ndarray, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        mean, cov = kalman.initiate(kalman.xyxy_to_xyah(boxes))
        if self.birth_motion == "neighbours" and len(mean):
            # measured: confirmed, matched this frame, with two velocity updates since (re)birth
            measured = (tracks.det_index >= 0) & tracks.activated & (tracks.length >= 2)
            if measured.any():
                mean[:, 4:6] = neighbour_velocity(mean[:, :2], tracks.mean[measured])
        return mean, cov

    def predict(self, tracks: Tracks, frame: np.ndarray | None = None) -> None:  # noqa: ARG002
        if len(tracks) == 0:
            return
        if self.out_noise is not None:
            moving = self.moving(tracks, tracks.out_mean)
            tracks.out_mean, tracks.out_cov = self.step(moving, tracks.out_cov, self.out_noise)
        tracks.mean, tracks.cov = self.step(self.moving(tracks), tracks.cov)

    def moving(self, tracks: Tracks, state: np.ndarray | None = None) -> np.ndarray:
        """A copy of the tracks' state (`state`: another estimate of it, `out_mean`) holding
        the velocity each moves by in this step."""
        mean = (tracks.mean if state is None else state).copy()
        lost = tracks.state != TRACKED
        mean[lost, 7] = 0.0  # ByteTrack: a lost track's height stops changing
        if self.lost_motion == "static":
            mean[lost, 4:] = 0.0  # crops stand still; the camera's motion is the warp's
        elif self.lost_motion == "neighbours" and lost.any() and not lost.all():
            mean[lost, 4:6] = neighbour_velocity(mean[lost, :2], mean[~lost])
        return mean

    def step(
        self, mean: np.ndarray, cov: np.ndarray, noise: kalman.NoiseScale | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One constant-velocity prediction of `mean` (already holding its velocities), with
        `noise`'s scale (None: the association filter's)."""
        scale = (self.noise if noise is None else noise).scale
        return kalman.multi_predict(mean, cov, self.aspect_std, scale)

    def update(self, tracks: Tracks, rows: np.ndarray, dets: np.ndarray, frame_id: int) -> None:
        measurement = kalman.xyxy_to_xyah(dets[:, :4])
        consecutive = tracks.last_frame[rows] == frame_id - 1  # (a new track's row: nan)
        filters = [(tracks.mean, tracks.cov, tracks.innovation, self.noise)]
        if self.out_noise is not None:
            filters.append((tracks.out_mean, tracks.out_cov, tracks.out_innovation, self.out_noise))
        for means, covs, innovations, noise in filters:
            mean, cov = means[rows], covs[rows]
            plain = None  # R without NSA, computed once for both uses
            if noise.rate:  # the process noise follows consecutive innovations' correlation
                plain = kalman.measurement_noise(mean)
                innovation = kalman.normalised_innovation(mean, cov, measurement, plain)
                noise.observe(innovations[rows[consecutive]], innovation[consecutive])
                innovations[rows] = innovation
            means[rows], covs[rows] = kalman.multi_update(
                mean, cov, measurement, dets[:, 4], self.nsa, plain
            )
        if self.out_noise is not None:  # found again: the written box starts where the other is
            again = rows[~consecutive]
            tracks.out_mean[again], tracks.out_cov[again] = tracks.mean[again], tracks.cov[again]

    def warp(self, tracks: Tracks, homography: np.ndarray) -> None:
        tracks.mean, tracks.cov = kalman.warp(tracks.mean, tracks.cov, homography)
        if self.out_noise is not None:
            tracks.out_mean, tracks.out_cov = kalman.warp(
                tracks.out_mean, tracks.out_cov, homography
            )

    def written(self, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:
        if self.out_noise is not None:
            return tracks.out_mean, tracks.out_cov
        return tracks.mean, tracks.cov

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
