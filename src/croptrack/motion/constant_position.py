"""AgriSORT's motion model: crops stand still, only the camera's motion (the warp) moves them.

A constant-position Kalman filter of its own: no velocity in the state (zero, with zero
variance), the position's variance grown by the position noise alone each frame
(`kalman.position_predict`). A lost track stays where it was last seen, so `motion.lost_motion`
is not read (the configuration says so).
"""

from __future__ import annotations

import numpy as np

from croptrack import kalman
from croptrack.motion.constant_velocity import ConstantVelocity
from croptrack.tracks import Tracks


class ConstantPosition(ConstantVelocity):
    """Every track keeps its box from frame to frame (before the camera's warp); the NSA
    update, the gate and the adapted noise are the constant-velocity filter's."""

    def initiate(self, boxes: np.ndarray, tracks: Tracks) -> tuple[np.ndarray, np.ndarray]:  # noqa: ARG002
        mean, cov = kalman.initiate(kalman.xyxy_to_xyah(boxes))
        cov[:, kalman.VEL_VAR] = 0.0
        return mean, cov

    def moving(self, tracks: Tracks, state: np.ndarray | None = None) -> np.ndarray:
        return (tracks.mean if state is None else state).copy()  # `step` zeroes the velocity

    def step(
        self, mean: np.ndarray, cov: np.ndarray, noise: kalman.NoiseScale | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        scale = (self.noise if noise is None else noise).scale
        return kalman.position_predict(mean, cov, self.aspect_std, scale)
