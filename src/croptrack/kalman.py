"""Constant-velocity Kalman filter on (x, y, a, h), batched over tracks, with NSA noise.

State: centre x, y, aspect ratio a = w / h, height h, and their velocities. Noise weights
are ByteTrack's (position 1/20, velocity 1/160 of the box height), except that the aspect
ratio's process noise is a parameter (`multi_predict(aspect_std=)`, from
`TrackerConfig.motion.aspect_noise`): ByteTrack's 0.01 a frame holds a walking person's shape and is
too stiff for a crop's box. The noise scale adaptive (NSA) variant from StrongSORT shrinks the
measurement noise of confident detections: R' = (1 - c) R (the paper's formula). The authors'
public code scales the standard deviation by 1 / max(c, 0.1) instead; that is `nsa="reference"`.
`NoiseScale` (not in the paper) scales the position and velocity process noise to the video:
down for a jittery detector, up (where allowed) where the filter lags.

With this motion model and diagonal noise (ByteTrack's), the 8-d filter is exactly four
independent (value, velocity) filters: the covariance never couples two coordinates. So a
track's covariance is stored as its four 2 x 2 blocks, `cov` (T, 3, 4) holding the value
variance, value-velocity covariance and velocity variance of x, y, a, h, and every step is a
few elementwise operations over all tracks. `full_covariance` gives the 8 x 8 matrices.

Camera motion (`warp`) keeps that form. ByteTrack's noise is the same for x and y, so every
track's x-y block is isotropic (sigma^2 I, and likewise for the velocity and cross terms): a
rotation leaves it unchanged and a uniform scale s multiplies it by s^2, so the block form is
exact for the similarity warps that consecutive frames of a moving camera are. For a warp with
shear the block kept is the isotropic matrix nearest (Frobenius) to J sigma^2 I J^T, sigma^2
tr(J J^T) / 2. A full 8 x 8 covariance would cost an 8 x 8 matrix product per track per step for
a difference no estimator here can produce (partial affine = similarity).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

NSAMode = Literal["off", "paper", "reference"]

STD_WEIGHT_POSITION = 1.0 / 20.0
STD_WEIGHT_VELOCITY = 1.0 / 160.0
ASPECT_STD = 1e-2  # ByteTrack's process noise of the aspect ratio a frame (a pedestrian's)
VAR, COV, VEL_VAR = 0, 1, 2  # rows of the (T, 3, 4) covariance
SHRINK_LIMIT = 0.5  # the largest share of its size a box may lose in one prediction


# Both conversions write their columns into one output array: called several times a frame on
# a few dozen rows, np.stack's own overhead was most of their cost.
def xyxy_to_xyah(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) corners to centre x, centre y, aspect w / h, height."""
    out = np.empty((len(boxes), 4))
    w = boxes[:, 2] - boxes[:, 0]
    h = np.subtract(boxes[:, 3], boxes[:, 1], out=out[:, 3])
    np.add(boxes[:, 0], w / 2, out=out[:, 0])
    np.add(boxes[:, 1], h / 2, out=out[:, 1])
    np.divide(w, h, out=out[:, 2])
    return out


def xyah_to_xyxy(xyah: np.ndarray) -> np.ndarray:
    """(N, >=4) centre, aspect, height to corners."""
    out = np.empty((len(xyah), 4))
    h = xyah[:, 3]
    w = xyah[:, 2] * h
    x1 = np.subtract(xyah[:, 0], w / 2, out=out[:, 0])
    y1 = np.subtract(xyah[:, 1], h / 2, out=out[:, 1])
    np.add(x1, w, out=out[:, 2])
    np.add(y1, h, out=out[:, 3])
    return out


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


# multi_predict's process-noise std over the height, of x, y, a, h (a's is set apart): values,
# then velocities
_PROCESS_WEIGHTS = np.array([[STD_WEIGHT_POSITION] * 4, [STD_WEIGHT_VELOCITY] * 4])


def _stds(h: np.ndarray, weight: float, aspect_std: float) -> np.ndarray:
    """(T, 4) standard deviations: weight * h for x, y, h and a constant for the aspect ratio."""
    std = h[:, None] * np.array([weight, weight, 0.0, weight])
    std[:, 2] = aspect_std
    return std


def multi_predict(
    mean: np.ndarray, cov: np.ndarray, aspect_std: float = ASPECT_STD, noise_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """One constant-velocity step for every track (P <- F P F^T + Q, Q scaled by height;
    `aspect_std` is the aspect ratio's process noise, which sets how fast it follows boxes;
    `noise_scale` multiplies the position and velocity noise std of x, y, h: `NoiseScale`)."""
    h = mean[:, 3]
    new_mean = mean.copy()
    # A size (aspect ratio, height) never loses more than half in one step: a velocity that
    # would shrink it so is dropped, as SORT drops an area velocity that would make the area
    # negative. Only a coasting track gets there (its velocity extrapolates a noisy detector's
    # shrinking boxes: FastTracker's occluded tracks coast 10 frames), and sizes then stay
    # positive however long it coasts; a measurement only pulls them towards a positive box.
    size_velocity = new_mean[:, 6:8]  # a view: zeroed in place
    size_velocity[size_velocity < -SHRINK_LIMIT * mean[:, 2:4]] = 0.0
    new_mean[:, :4] += new_mean[:, 4:]
    p, pv, v = cov[:, VAR], cov[:, COV], cov[:, VEL_VAR]
    # Q's position and velocity variances as one (T, 2, 4) array, and every sum written in
    # place: a frame's few dozen tracks make the number of numpy calls the cost.
    q = h[:, None, None] * (_PROCESS_WEIGHTS * noise_scale)
    q[:, :, 2] = aspect_std, 1e-5
    q *= q
    new_cov = np.empty_like(cov)
    var = np.multiply(pv, 2, out=new_cov[:, VAR])  # p + 2 pv + v + Q, in that order
    var += p
    var += v
    var += q[:, 0]
    np.add(pv, v, out=new_cov[:, COV])
    np.add(v, q[:, 1], out=new_cov[:, VEL_VAR])
    return new_mean, new_cov


def position_predict(
    mean: np.ndarray, cov: np.ndarray, aspect_std: float = ASPECT_STD, noise_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """One constant-position step (AgriSORT: crops stand still, the camera's warp moves them):
    the means stay, velocities and their variances are zero, and only the position noise of
    `multi_predict` is added (P <- P + Q), so the uncertainty grows by a box's own jitter and
    not by an unknown velocity's."""
    h = mean[:, 3]
    new_mean = mean.copy()
    new_mean[:, 4:] = 0.0
    new_cov = np.zeros_like(cov)
    new_cov[:, VAR] = cov[:, VAR] + _stds(h, STD_WEIGHT_POSITION * noise_scale, aspect_std) ** 2
    return new_mean, new_cov


def innovation_variance(
    mean: np.ndarray, cov: np.ndarray, plain: np.ndarray | None = None
) -> np.ndarray:
    """(T, 4) variance of a measurement about each prediction, P + R (R without NSA: `plain`,
    `measurement_noise(mean)`, where the caller has it)."""
    return cov[:, VAR] + (measurement_noise(mean) if plain is None else plain)


def normalised_innovation(
    mean: np.ndarray, cov: np.ndarray, measurements: np.ndarray, plain: np.ndarray | None = None
) -> np.ndarray:
    """(T, 2) centre residuals of matched measurements, each over its predicted std."""
    std = np.sqrt(innovation_variance(mean, cov, plain)[:, :2])
    return (measurements[:, :2] - mean[:, :2]) / std


WHITENESS_MEMORY = 0.98  # the correlation's sums forget 2 % a frame (about 50 frames' memory)


class NoiseScale:
    """Process noise that adapts to the video, by keeping the innovations white.

    A Kalman filter whose noise is right has innovations uncorrelated from one frame to the
    next (Mehra, IEEE TAC 1970). Too little process noise (exact boxes, or objects that
    accelerate: at 10 fps, or along a real robot's row) and the filter lags, so consecutive
    innovations of a track point the same way (correlation > 0); too much for a jittery
    detector and the filter chases the jitter, so they alternate (< 0). The scale's logarithm
    integrates the running correlation of consecutive innovations over all tracks, `rate` a
    frame per unit of correlation, within [min_scale, max_scale]. `rate` 0 keeps ByteTrack's
    fixed noise.
    """

    def __init__(self, rate: float, min_scale: float, max_scale: float) -> None:
        self.rate = rate
        self.bounds = float(np.log(min_scale)), float(np.log(max_scale))
        self.log_scale = 0.0
        self._products = 0.0  # running sum of consecutive innovations' dot products
        self._squares = 0.0  # running sum of their mean squared norm

    @property
    def scale(self) -> float:
        return float(np.exp(self.log_scale))

    def observe(self, previous: np.ndarray, current: np.ndarray) -> None:
        """Consecutive normalised innovations (N, 2) of N tracks matched in both frames; rows
        that are not finite (a degenerate box) are left out, so they cannot poison the scale."""
        if self.rate == 0.0 or len(current) == 0:
            return
        squares, products = _sums(previous, current)
        if not math.isfinite(squares + products):  # rare: find the rows, leave them out
            finite = np.isfinite(previous).all(axis=1) & np.isfinite(current).all(axis=1)
            squares, products = _sums(previous[finite], current[finite])
        if squares == 0.0:
            return
        self._products = WHITENESS_MEMORY * self._products + products
        self._squares = WHITENESS_MEMORY * self._squares + squares
        correlation = self._products / self._squares
        low, high = self.bounds
        self.log_scale = min(max(self.log_scale + self.rate * correlation, low), high)


def _sums(previous: np.ndarray, current: np.ndarray) -> tuple[float, float]:
    """Half the sum of both innovations' squares, and the sum of their products."""
    return 0.5 * float((previous**2).sum() + (current**2).sum()), float((previous * current).sum())


def measurement_noise(
    mean: np.ndarray,
    scores: np.ndarray | None = None,
    nsa: NSAMode = "off",
    plain: np.ndarray | None = None,
) -> np.ndarray:
    """Measurement noise variances (T, 4) of x, y, a, h, scaled by confidence under NSA
    (`plain`: this function's result without NSA, where the caller has it already)."""
    var = _stds(mean[:, 3], STD_WEIGHT_POSITION, 1e-1) ** 2 if plain is None else plain
    if nsa == "off":
        return var
    if scores is None:
        raise ValueError("NSA needs the detection scores")
    c = np.minimum(np.maximum(np.asarray(scores, dtype=np.float64), 0.0), 1.0)[:, None]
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
    plain: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman correction of T tracks with their matched (T, 4) xyah measurements (`plain`:
    `measurement_noise(mean)`, where the caller has it)."""
    p, pv = cov[:, VAR], cov[:, COV]
    s = p + measurement_noise(mean, scores, nsa, plain)  # innovation variance, per coordinate
    gain = cov[:, :2] / s[:, None]  # (T, 2, 4): the value's gain, the velocity's
    innovation = measurements - mean[:, :4]
    new_mean = mean.copy()
    new_mean.reshape(-1, 2, 4)[:] += gain * innovation[:, None]  # values, then velocities
    new_cov = np.empty_like(cov)
    np.subtract(cov[:, :2], gain[:, :1] * cov[:, :2], out=new_cov[:, :2])  # p, pv less gain_p p, pv
    np.subtract(cov[:, VEL_VAR], gain[:, 1] * pv, out=new_cov[:, VEL_VAR])
    return new_mean, new_cov


def gating_distance(
    mean: np.ndarray,
    cov: np.ndarray,
    measurements: np.ndarray,
) -> np.ndarray:
    """(T, N) squared Mahalanobis distance of N xyah measurements to T predicted tracks.

    The innovation covariance is diagonal here (see the module docstring), so this is a sum of
    four squared, variance-scaled residuals; compare with the chi-square 95 % point for 4
    degrees of freedom (9.4877) as DeepSORT does.
    """
    resid = measurements[None, :, :] - mean[:, None, :4]
    return np.einsum("tnk,tk->tn", resid**2, 1.0 / innovation_variance(mean, cov))


CHI2_95_4DOF = 9.4877


def project(
    centres: np.ndarray, homography: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, 2) centres through a 3 x 3 homography: (moved, depth, folded). A centre on or beyond
    its horizon line (depth <= 0) has no image in this frame (no camera images a point there):
    `folded`, with its depth taken as 1."""
    depth = centres @ homography[2, :2] + homography[2, 2]  # 1 for an affine warp
    folded = ~(depth > 0.0)
    depth[folded] = 1.0
    moved = (centres @ homography[:2, :2].T + homography[:2, 2]) / depth[:, None]
    return moved, depth, folded


def warp(
    mean: np.ndarray, cov: np.ndarray, homography: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Move T predicted tracks by the camera's motion (3 x 3 homography, frame t-1 -> t).

    The centre goes through the homography; velocities, the height and its velocity through its
    local linear part J at the centre (J = the 2 x 2 block for an affine warp), whose scale
    s = sqrt(|det J|) also scales the height; the aspect ratio is kept. Covariances scale by
    tr(J J^T) / 2 (s^2 for a similarity; see the module docstring).
    """
    if len(mean) == 0:
        return mean, cov
    h = np.asarray(homography, dtype=np.float64)
    (a, b, _), (c, d, _), last = h.tolist()  # plain floats: tested every frame
    if a == d == 1.0 and b == c == 0.0 and last == [0.0, 0.0, 1.0]:
        # A pure shift (the detection estimator's warp): J = I, so only the centres move.
        new_mean = mean.copy()
        new_mean[:, :2] += h[:2, 2]
        return new_mean, cov
    moved, w, folded = project(mean[:, :2], h)  # a folded track keeps its prediction
    # Jacobian of the projective map at each centre: (A - moved h3^T) / w, (T, 2, 2).
    jac = (h[None, :2, :2] - moved[:, :, None] * h[None, 2, None, :2]) / w[:, None, None]
    det = np.abs(jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0])
    scale = np.sqrt(det)
    new_mean = mean.copy()
    new_mean[:, :2] = moved
    new_mean[:, 4:6] = np.einsum("tij,tj->ti", jac, mean[:, 4:6])
    new_mean[:, 3] *= scale
    new_mean[:, 7] *= scale
    iso = np.einsum("tij,tij->t", jac, jac) / 2.0  # tr(J J^T) / 2
    new_cov = cov.copy()
    new_cov[:, :, :2] *= iso[:, None, None]
    new_cov[:, :, 3] *= (scale**2)[:, None]
    if folded.any():
        new_mean[folded], new_cov[folded] = mean[folded], cov[folded]
    return new_mean, new_cov


def full_covariance(cov: np.ndarray) -> np.ndarray:
    """The (T, 8, 8) covariance matrices of the (T, 3, 4) block form."""
    full = np.zeros((len(cov), 8, 8))
    i = np.arange(4)
    full[:, i, i] = cov[:, VAR]
    full[:, i, i + 4] = full[:, i + 4, i] = cov[:, COV]
    full[:, i + 4, i + 4] = cov[:, VEL_VAR]
    return full
