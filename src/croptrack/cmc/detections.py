"""Camera motion from the detections alone: the common shift of the frame's boxes.

A user with a det.txt and no images still has the camera's motion in it: crops stand still, so
between two frames most boxes move by the same vector. This estimator finds the translation
that carries the most predicted tracks onto a detection (each track counted once), searched
around the previous frame's shift, and refines it by the mean of its inliers. It returns None
(the tracker then keeps the Kalman prediction alone) when fewer than `min_inliers` tracks, or
less than `min_fraction` of the matchable ones, agree: 0, 1 or 2 boxes, all-new boxes and a
frame of outliers all end there.

Vectorised over candidate pairs: the hypotheses are the shifts of (track, detection) pairs
inside the search window (at most `max_hypotheses` of them), each scored against all pairs in
one (H, K) array. No peer tracker has this; it is what makes a moving camera trackable from
boxes alone (NTrack's and AgriSORT's camera models need images).
"""

from __future__ import annotations

import numpy as np

from croptrack.cmc import register


class DetectionShift:
    """Camera translation from boxes: RANSAC-style voting over track-detection pair shifts.

    Sizes are in units of the frame's median box size (sqrt of the area), so the same values
    fit 4K cotton and 720p strawberries: `radius` is how far from the previous shift a shift is
    searched, `tolerance` how close a track must land to a detection to count as an inlier.
    """

    needs_frames = False

    def __init__(
        self,
        radius: float = 4.0,
        tolerance: float = 0.3,
        min_inliers: int = 2,
        min_fraction: float = 0.3,
        max_hypotheses: int = 256,
        hold: int = 0,
    ) -> None:
        self.radius = radius
        self.tolerance = tolerance
        self.min_inliers = min_inliers
        self.min_fraction = min_fraction
        self.max_hypotheses = max_hypotheses
        self.hold = hold
        self.reset()

    def reset(self) -> None:
        self.prior = np.zeros(2)  # the last accepted shift: where this frame's search starts
        self._since = 0  # frames since it was accepted

    def estimate(
        self, frame: np.ndarray | None, dets: np.ndarray, tracks: np.ndarray
    ) -> np.ndarray | None:
        shift = self.shift(dets[:, :4], tracks)
        if shift is None:
            # Too little evidence: the camera keeps its last motion for `hold` frames.
            self._since += 1
            if self._since > self.hold or not self.prior.any():
                return None
            shift = self.prior
        else:
            self.prior, self._since = shift, 0
        out = np.eye(3)
        out[:2, 2] = shift
        return out

    def shift(self, dets: np.ndarray, tracks: np.ndarray) -> np.ndarray | None:
        """The (2,) common displacement of `tracks` onto `dets` (x1y1x2y2 rows), or None."""
        n_t, n_d = len(tracks), len(dets)
        if min(n_t, n_d) < self.min_inliers:
            return None
        ct = (tracks[:, :2] + tracks[:, 2:4]) / 2.0
        cd = (dets[:, :2] + dets[:, 2:4]) / 2.0
        wh = np.concatenate([dets[:, 2:4] - dets[:, :2], tracks[:, 2:4] - tracks[:, :2]])
        size = float(np.median(np.sqrt(np.clip(wh[:, 0] * wh[:, 1], 0.0, None))))
        if size <= 0:
            return None
        shifts = cd[None, :, :] - ct[:, None, :]  # (T, N, 2)
        near = np.sum((shifts - self.prior) ** 2, axis=2) <= (self.radius * size) ** 2
        ti, di = np.nonzero(near)  # candidate pairs, sorted by track
        if len(np.unique(ti)) < self.min_inliers:
            return None
        pair = shifts[ti, di]  # (K, 2)
        step = max(1, len(pair) // self.max_hypotheses)
        hyp = pair[::step]  # (H, 2)
        tol2 = (self.tolerance * size) ** 2
        close = np.sum((hyp[:, None, :] - pair[None, :, :]) ** 2, axis=2) <= tol2  # (H, K)
        starts = np.flatnonzero(np.r_[True, ti[1:] != ti[:-1]])  # first pair of each track
        votes = np.logical_or.reduceat(close, starts, axis=1).sum(axis=1)  # tracks per hyp
        # Most tracks first; among equals, the shift nearest the previous one (self-similar rows
        # of crops alias at one plant spacing, and the camera does not jump).
        dist = np.sum((hyp - self.prior) ** 2, axis=1)
        best = np.lexsort((dist, -votes))[0]
        shift = self._refine(hyp[best], pair, ti, starts, tol2)
        inliers = self._inliers(shift, pair, starts, tol2)
        if inliers < max(self.min_inliers, self.min_fraction * min(n_t, n_d)):
            return None
        return shift

    @staticmethod
    def _closest(shift: np.ndarray, pair: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Per track (K pairs grouped by `starts`), the squared residual of its best pair."""
        return np.minimum.reduceat(np.sum((pair - shift) ** 2, axis=1), starts)

    def _inliers(self, shift: np.ndarray, pair: np.ndarray, starts: np.ndarray, tol2: float) -> int:
        return int(np.count_nonzero(self._closest(shift, pair, starts) <= tol2))

    def _refine(
        self, shift: np.ndarray, pair: np.ndarray, ti: np.ndarray, starts: np.ndarray, tol2: float
    ) -> np.ndarray:
        """Mean of each inlier track's best pair shift, twice (least squares on the inliers)."""
        for _ in range(2):
            resid = np.sum((pair - shift) ** 2, axis=1)
            best = np.minimum.reduceat(resid, starts)
            is_best = resid <= np.repeat(best, np.diff(np.r_[starts, len(pair)]))
            keep = is_best & (resid <= tol2)
            # One pair per track (the first of its ties), so a track counts once.
            first = np.r_[True, ti[keep][1:] != ti[keep][:-1]]
            chosen = pair[keep][first]
            if len(chosen) == 0:
                break
            shift = chosen.mean(axis=0)
        return shift


@register("detections")
def _detection_shift() -> DetectionShift:
    return DetectionShift()
