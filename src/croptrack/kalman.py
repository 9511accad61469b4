"""Constant-velocity Kalman filter on (x, y, a, h), batched over tracks, with NSA noise.

State: centre x, y, aspect ratio a = w / h, height h, and their velocities. Noise weights
are ByteTrack's (position 1/20, velocity 1/160 of the box height). The noise scale adaptive
(NSA) variant from StrongSORT shrinks the measurement noise of confident detections:
R' = (1 - c) R (the paper's formula). The authors' public code scales the standard deviation
by 1 / max(c, 0.1) instead; that is `nsa="reference"`.

With this motion model and diagonal noise (ByteTrack's), the 8-d filter is exactly four
independent (value, velocity) filters: the covariance never couples two coordinates. So a
track's covariance is stored as its four 2 x 2 blocks, `cov` (T, 3, 4) holding the value
variance, value-velocity covariance and velocity variance of x, y, a, h, and every step is a
few elementwise operations over all tracks. `full_covariance` gives the 8 x 8 matrices.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

NSAMode = Literal["off", "paper", "reference"]

STD_WEIGHT_POSITION = 1.0 / 20.0
STD_WEIGHT_VELOCITY = 1.0 / 160.0
VAR, COV, VEL_VAR = 0, 1, 2  # rows of the (T, 3, 4) covariance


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
    cov = np.zeros((n, 3, 4))
    cov[:, VAR] = _stds(h, 2 * STD_WEIGHT_POSITION, 1e-2) ** 2
    cov[:, VEL_VAR] = _stds(h, 10 * STD_WEIGHT_VELOCITY, 1e-5) ** 2
    return mean, cov


def _stds(h: np.ndarray, weight: float, aspect_std: float) -> np.ndarray:
    """(T, 4) standard deviations: weight * h for x, y, h and a constant for the aspect ratio."""
    std = np.repeat((weight * h)[:, None], 4, axis=1)
    std[:, 2] = aspect_std
    return std


def multi_predict(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One constant-velocity step for every track (P <- F P F^T + Q, Q scaled by height)."""
    h = mean[:, 3]
    new_mean = mean.copy()
    new_mean[:, :4] += mean[:, 4:]
    p, pv, v = cov[:, VAR], cov[:, COV], cov[:, VEL_VAR]
    new_cov = np.empty_like(cov)
    new_cov[:, VAR] = p + 2 * pv + v + _stds(h, STD_WEIGHT_POSITION, 1e-2) ** 2
    new_cov[:, COV] = pv + v
    new_cov[:, VEL_VAR] = v + _stds(h, STD_WEIGHT_VELOCITY, 1e-5) ** 2
    return new_mean, new_cov


def measurement_noise(
    mean: np.ndarray, scores: np.ndarray | None = None, nsa: NSAMode = "off"
) -> np.ndarray:
    """Measurement noise variances (T, 4) of x, y, a, h, scaled by confidence under NSA."""
    var = _stds(mean[:, 3], STD_WEIGHT_POSITION, 1e-1) ** 2
    if nsa == "off":
        return var
    if scores is None:
        raise ValueError("NSA needs the detection scores")
    c = np.clip(np.asarray(scores, dtype=np.float64), 0.0, 1.0)[:, None]
    if nsa == "paper":
        return var * (1.0 - c)
    if nsa == "reference":
        return var / np.maximum(c, 0.1) ** 2
    raise ValueError(f"unknown NSA mode {nsa!r}")


def multi_update(
    mean: np.ndarray,
    cov: np.ndarray,
    measurements: np.ndarray,
    scores: np.ndarray | None = None,
    nsa: NSAMode = "off",
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman correction of T tracks with their matched (T, 4) xyah measurements."""
    p, pv, v = cov[:, VAR], cov[:, COV], cov[:, VEL_VAR]
    s = p + measurement_noise(mean, scores, nsa)  # innovation variance, per coordinate
    gain_p, gain_v = p / s, pv / s
    innovation = measurements - mean[:, :4]
    new_mean = mean.copy()
    new_mean[:, :4] += gain_p * innovation
    new_mean[:, 4:] += gain_v * innovation
    new_cov = np.empty_like(cov)
    new_cov[:, VAR] = p - gain_p * p
    new_cov[:, COV] = pv - gain_p * pv
    new_cov[:, VEL_VAR] = v - gain_v * pv
    return new_mean, new_cov


def gating_distance(
    mean: np.ndarray,
    cov: np.ndarray,
    measurements: np.ndarray,
    scores: np.ndarray | None = None,
    nsa: NSAMode = "off",
) -> np.ndarray:
    """(T, N) squared Mahalanobis distance of N xyah measurements to T predicted tracks.

    The innovation covariance is diagonal here (see the module docstring), so this is a sum of
    four squared, variance-scaled residuals; compare with the chi-square 95 % point for 4
    degrees of freedom (9.4877) as DeepSORT does.
    """
    var = cov[:, VAR] + measurement_noise(mean, None, "off")  # (T, 4)
    resid = measurements[None, :, :] - mean[:, None, :4]
    return np.einsum("tnk,tk->tn", resid**2, 1.0 / var)


CHI2_95_4DOF = 9.4877


def full_covariance(cov: np.ndarray) -> np.ndarray:
    """The (T, 8, 8) covariance matrices of the (T, 3, 4) block form."""
    full = np.zeros((len(cov), 8, 8))
    i = np.arange(4)
    full[:, i, i] = cov[:, VAR]
    full[:, i, i + 4] = full[:, i + 4, i] = cov[:, COV]
    full[:, i + 4, i + 4] = cov[:, VEL_VAR]
    return full
