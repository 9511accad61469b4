"""Constant-velocity Kalman filter on (x, y, a, h), batched over tracks, with NSA noise.

State: centre x, y, aspect ratio a = w / h, height h, and their velocities. Noise weights
are ByteTrack's (position 1/20, velocity 1/160 of the box height). The noise scale adaptive
(NSA) variant from StrongSORT shrinks the measurement noise of confident detections:
R' = (1 - c) R (the paper's formula). The authors' public code scales the standard deviation
by 1 / max(c, 0.1) instead; that is `nsa="reference"`.

Every function works on a stack of tracks: means (T, 8), covariances (T, 8, 8), so that one
call predicts or updates all tracks of a frame.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

NSAMode = Literal["off", "paper", "reference"]

STD_WEIGHT_POSITION = 1.0 / 20.0
STD_WEIGHT_VELOCITY = 1.0 / 160.0

_F = np.eye(8)
_F[:4, 4:] = np.eye(4)  # x_{k+1} = x_k + v_k (one frame)
_H = np.eye(4, 8)


def xyxy_to_xyah(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) corners to centre x, centre y, aspect w / h, height."""
    w = boxes[:, 2] - boxes[:, 0]
    h = boxes[:, 3] - boxes[:, 1]
    return np.stack([boxes[:, 0] + w / 2, boxes[:, 1] + h / 2, w / h, h], axis=1)


def xyah_to_xyxy(xyah: np.ndarray) -> np.ndarray:
    """(N, >=4) centre, aspect, height to corners."""
    h = xyah[:, 3]
    w = xyah[:, 2] * h
    x1 = xyah[:, 0] - w / 2
    y1 = xyah[:, 1] - h / 2
    return np.stack([x1, y1, x1 + w, y1 + h], axis=1)


def initiate(measurements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New tracks from (N, 4) xyah measurements: zero velocity, ByteTrack's initial spread."""
    n = len(measurements)
    mean = np.zeros((n, 8))
    mean[:, :4] = measurements
    h = measurements[:, 3]
    std = np.stack(
        [
            2 * STD_WEIGHT_POSITION * h,
            2 * STD_WEIGHT_POSITION * h,
            np.full(n, 1e-2),
            2 * STD_WEIGHT_POSITION * h,
            10 * STD_WEIGHT_VELOCITY * h,
            10 * STD_WEIGHT_VELOCITY * h,
            np.full(n, 1e-5),
            10 * STD_WEIGHT_VELOCITY * h,
        ],
        axis=1,
    )
    cov = np.zeros((n, 8, 8))
    idx = np.arange(8)
    cov[:, idx, idx] = std**2
    return mean, cov


def multi_predict(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One constant-velocity step for every track; process noise scales with box height."""
    if len(mean) == 0:
        return mean.copy(), cov.copy()
    h = mean[:, 3]
    n = len(mean)
    std = np.stack(
        [
            STD_WEIGHT_POSITION * h,
            STD_WEIGHT_POSITION * h,
            np.full(n, 1e-2),
            STD_WEIGHT_POSITION * h,
            STD_WEIGHT_VELOCITY * h,
            STD_WEIGHT_VELOCITY * h,
            np.full(n, 1e-5),
            STD_WEIGHT_VELOCITY * h,
        ],
        axis=1,
    )
    new_mean = mean @ _F.T
    new_cov = _F @ cov @ _F.T
    idx = np.arange(8)
    new_cov[:, idx, idx] += std**2
    return new_mean, new_cov


def measurement_noise(
    mean: np.ndarray, scores: np.ndarray | None = None, nsa: NSAMode = "off"
) -> np.ndarray:
    """Diagonal measurement noise R (T, 4, 4), scaled by detection confidence under NSA."""
    h = mean[:, 3]
    n = len(mean)
    var = (
        np.stack(
            [
                STD_WEIGHT_POSITION * h,
                STD_WEIGHT_POSITION * h,
                np.full(n, 1e-1),
                STD_WEIGHT_POSITION * h,
            ],
            axis=1,
        )
        ** 2
    )
    if nsa != "off":
        if scores is None:
            raise ValueError("NSA needs the detection scores")
        c = np.clip(np.asarray(scores, dtype=np.float64), 0.0, 1.0)
        if nsa == "paper":
            var = var * (1.0 - c)[:, None]
        elif nsa == "reference":
            var = var / np.maximum(c, 0.1)[:, None] ** 2
        else:
            raise ValueError(f"unknown NSA mode {nsa!r}")
    r = np.zeros((n, 4, 4))
    idx = np.arange(4)
    r[:, idx, idx] = var
    return r


def multi_update(
    mean: np.ndarray,
    cov: np.ndarray,
    measurements: np.ndarray,
    scores: np.ndarray | None = None,
    nsa: NSAMode = "off",
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman correction of T tracks with their matched (T, 4) xyah measurements."""
    if len(mean) == 0:
        return mean.copy(), cov.copy()
    r = measurement_noise(mean, scores, nsa)
    projected_cov = cov[:, :4, :4] + r  # H P H^T + R
    cross = cov[:, :, :4]  # P H^T, (T, 8, 4)
    # K = P H^T S^-1, solved as S K^T = (P H^T)^T since S is symmetric.
    gain = np.linalg.solve(projected_cov, np.swapaxes(cross, 1, 2))  # (T, 4, 8) = K^T
    innovation = measurements - mean[:, :4]
    new_mean = mean + np.einsum("tij,ti->tj", gain, innovation)
    new_cov = cov - np.einsum("tki,tkj->tij", gain, projected_cov @ gain)
    return new_mean, new_cov
