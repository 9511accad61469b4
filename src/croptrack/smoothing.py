"""Fixed-lag smoothing: a run that holds results back writes each box of a track as the Kalman
filter would have placed it knowing the next few frames (Rauch-Tung-Striebel).

The filter's box at frame t weighs the detections up to t only; a jittered detection pulls it,
and the next frames' boxes say by how much. A run that writes files holds each frame back
anyway (croptrack.backfill), so before a frame is written its tracks' states are corrected
backwards from the frames held after it: over a run of consecutive matches, from its last
state within `lag` frames, smoothed = filtered + C (smoothed next - predicted next), with
C = P F^T P_next^-1 per coordinate (the covariance is four 2 x 2 blocks, kalman.py). The
filter's noise (NSA's trust in a box's score, the process noise adapted to the video) is in P,
so a clean box stays where it is and a jittered one moves. The camera's warp is in the
predicted state; its scaling of the covariance is taken as part of P_next, which is exact for
the shift the detection-based estimator gives. A live loop, which cannot wait, smooths nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from croptrack import kalman
from croptrack.kalman import COV, VAR, VEL_VAR


@dataclass(frozen=True)
class FilterStates:
    """The Kalman states of the tracks one update matched: ids (K,), the predicted (prior)
    and corrected (posterior) means (K, 8) and covariance blocks (K, 3, 4)."""

    ids: np.ndarray
    prior_mean: np.ndarray
    prior_cov: np.ndarray
    mean: np.ndarray
    cov: np.ndarray

    @classmethod
    def empty(cls) -> FilterStates:
        return cls(
            np.empty(0),
            np.empty((0, 8)),
            np.empty((0, 3, 4)),
            np.empty((0, 8)),
            np.empty((0, 3, 4)),
        )


NO_STATES = FilterStates.empty()


class Smoother:
    """Smoothed boxes of a released frame's rows from the states of the frames held after it
    (constant-velocity model; `lag` frames at most)."""

    def __init__(self, lag: int) -> None:
        if lag < 1:
            raise ValueError(f"lag must be >= 1, got {lag}")
        self.lag = lag

    def boxes(self, rows: np.ndarray, now: FilterStates, later: list[FilterStates]) -> np.ndarray:
        """(M, 4) x1y1x2y2 boxes for `rows` (M, 8; ids in column 4) of a frame whose matched
        tracks' states are `now`, `later` those of the frames after it in order: smoothed where
        the row's track was matched then and in the next frame, the row's own box elsewhere."""
        out = rows[:, :4].copy()
        at = _index(now.ids, rows[:, 4])
        chain = [at]  # each row's index in each later frame while its matches run on
        for states in later[: self.lag]:
            nxt = _index(states.ids, rows[:, 4])
            nxt[chain[-1] < 0] = -1
            if not (nxt >= 0).any():
                break
            chain.append(nxt)
        if len(chain) == 1:
            return out
        frames = [now, *later]
        mean = np.zeros((len(rows), 8))
        for step in range(len(chain) - 1, -1, -1):  # from the last state back to this frame
            k, states = chain[step], frames[step]
            has = k >= 0
            if step == len(chain) - 1:
                mean[has] = states.mean[k[has]]
                continue
            nk, nxt = chain[step + 1], frames[step + 1]
            go = has & (nk >= 0)  # smoothed from the next frame
            mean[has & ~go] = states.mean[k[has & ~go]]
            if go.any():
                mean[go] = _back(
                    states.mean[k[go]],
                    states.cov[k[go]],
                    nxt.prior_mean[nk[go]],
                    nxt.prior_cov[nk[go]],
                    mean[go],
                )
        smoothed = (at >= 0) & (chain[1] >= 0)
        out[smoothed] = kalman.xyah_to_xyxy(mean[smoothed])
        return out


def _index(ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Where each of `wanted` is in `ids`, -1 where it is not."""
    if len(ids) == 0:
        return np.full(len(wanted), -1, np.intp)
    order = np.argsort(ids, kind="stable")
    pos = np.minimum(np.searchsorted(ids, wanted, sorter=order), len(ids) - 1)
    found = order[pos]
    return np.where(ids[found] == wanted, found, -1)


def _back(
    mean: np.ndarray,
    cov: np.ndarray,
    prior_mean: np.ndarray,
    prior_cov: np.ndarray,
    smoothed_next: np.ndarray,
) -> np.ndarray:
    """One Rauch-Tung-Striebel step per coordinate, (K, 8) states; F = [[1, 1], [0, 1]]."""
    p, pv, v = cov[:, VAR], cov[:, COV], cov[:, VEL_VAR]
    a, b, d = prior_cov[:, VAR], prior_cov[:, COV], prior_cov[:, VEL_VAR]
    # P F^T = [[p + pv, pv], [pv + v, v]]; times the inverse of [[a, b], [b, d]]
    det = a * d - b * b
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    m00, m01, m10, m11 = p + pv, pv, pv + v, v
    c00, c01 = (m00 * d - m01 * b) / det, (m01 * a - m00 * b) / det
    c10, c11 = (m10 * d - m11 * b) / det, (m11 * a - m10 * b) / det
    dv = smoothed_next[:, :4] - prior_mean[:, :4]
    dw = smoothed_next[:, 4:] - prior_mean[:, 4:]
    out = mean.copy()
    out[:, :4] += c00 * dv + c01 * dw
    out[:, 4:] += c10 * dv + c11 * dw
    return out
