"""Camera motion from the detections alone: the common shift of the frame's boxes.

A user with a det.txt and no images still has the camera's motion in it: crops stand still, so
between two frames most boxes move by the same vector. This estimator finds the translation
that carries the most predicted tracks onto a detection (each track counted once), searched
around the previous frame's shift, and refines it by the mean of its inliers. When fewer than
`min_inliers` tracks, or less than `min_fraction` of the matchable ones, agree (0, 1 or 2 boxes,
all-new boxes, a frame of outliers) it has no estimate: for up to `hold` frames the camera is
taken to keep its last motion (a robot or drone does not stop dead), after that it returns None
and the tracker keeps the Kalman prediction alone.

Holding matters because the warp carries the camera's motion and the Kalman velocities only
the objects' own (near zero for crops): a frame without a warp would leave every prediction
behind. On aiwei_1 (real strawberry tracks, <= 10 boxes per frame, a third of frames with
fewer than 3) holding for 30 frames took motion-only HOTA at one third of the frame rate from
47.2 to 51.9 (level A) and IDsw from 65 to 40; `min_inliers` 3 rather than 2 cut IDsw at level A
30 fps from 21 to 14.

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

    uses_frames = False

    def __init__(
        self,
        radius: float = 4.0,
        tolerance: float = 0.3,
        min_inliers: int = 3,
        min_fraction: float = 0.3,
        max_hypotheses: int = 64,
        max_tracks: int = 64,
        hold: int = 30,
    ) -> None:
        self.radius = radius
        self.tolerance = tolerance
        self.min_inliers = min_inliers
        self.min_fraction = min_fraction
        self.max_hypotheses = max_hypotheses
        self.max_tracks = max_tracks
        self.hold = hold
        self.reset()

    def reset(self) -> None:
        self.prior = np.zeros(2)  # the last accepted shift: where this frame's search starts
        self._since = 0  # frames since it was accepted

    def remember(self, shift: np.ndarray) -> None:
        """Take `shift` (from another source, e.g. the frames) as the camera's last motion."""
        self.prior, self._since = np.asarray(shift, dtype=np.float64), 0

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
        """The (2,) common displacement of `tracks` onto `dets` (x1y1x2y2 rows), or None.

        Points are complex numbers (x + iy), so every distance is one `abs` over an array
        instead of a sum over a length-2 axis (several times faster in numpy).
        """
        n_t, n_d = len(tracks), len(dets)
        if min(n_t, n_d) < self.min_inliers:
            return None
        if n_t > self.max_tracks:  # a camera's shift needs dozens of boxes, not hundreds
            tracks = tracks[np.linspace(0, n_t - 1, self.max_tracks).astype(np.intp)]
        wh = np.concatenate([dets[:, 2:4] - dets[:, :2], tracks[:, 2:4] - tracks[:, :2]])
        size = float(np.median(np.sqrt(np.clip(wh[:, 0] * wh[:, 1], 0.0, None))))
        if size <= 0:
            return None
        ct = _complex((tracks[:, :2] + tracks[:, 2:4]) / 2.0)
        cd = _complex((dets[:, :2] + dets[:, 2:4]) / 2.0)
        prior = complex(*self.prior)
        shifts = cd[None, :] - ct[:, None]  # (T, N)
        ti, di = np.nonzero(np.abs(shifts - prior) <= self.radius * size)  # sorted by track
        starts = np.flatnonzero(np.r_[True, ti[1:] != ti[:-1]])  # first pair of each track
        if len(starts) < self.min_inliers:
            return None
        pair = shifts[ti, di]  # (K,)
        hyp = pair[:: max(1, len(pair) // self.max_hypotheses)]  # (H,)
        tol = self.tolerance * size
        close = np.abs(hyp[:, None] - pair[None, :]) <= tol  # (H, K)
        votes = np.logical_or.reduceat(close, starts, axis=1).sum(axis=1)  # tracks per hyp
        # Most tracks first; among equals, the shift nearest the previous one (self-similar rows
        # of crops alias at one plant spacing, and the camera does not jump).
        best = np.lexsort((np.abs(hyp - prior), -votes))[0]
        shift, inliers = self._refine(hyp[best], pair, ti, starts, tol)
        if inliers < max(self.min_inliers, self.min_fraction * min(n_t, n_d)):
            return None
        return np.array([shift.real, shift.imag])

    @staticmethod
    def _refine(
        shift: complex, pair: np.ndarray, ti: np.ndarray, starts: np.ndarray, tol: float
    ) -> tuple[complex, int]:
        """Mean of each inlier track's best pair shift, twice (least squares on the inliers);
        returns it with the number of inlier tracks."""
        inliers = 0
        for _ in range(2):
            resid = np.abs(pair - shift)
            best = np.minimum.reduceat(resid, starts)
            keep = (resid <= np.repeat(best, np.diff(np.r_[starts, len(pair)]))) & (resid <= tol)
            # One pair per track (the first of its ties), so a track counts once.
            first = np.r_[True, ti[keep][1:] != ti[keep][:-1]]
            chosen = pair[keep][first]
            if len(chosen) == 0:
                break
            shift, inliers = complex(chosen.mean()), len(chosen)
        return shift, inliers


def _complex(points: np.ndarray) -> np.ndarray:
    return points[:, 0] + 1j * points[:, 1]


@register("detections")
def _detection_shift() -> DetectionShift:
    return DetectionShift()
