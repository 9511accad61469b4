"""Camera motion from the detections alone: the common shift of the frame's boxes.

A user with a det.txt and no images still has the camera's motion in it: crops stand still, so
between two frames most boxes move by the same vector. This estimator finds the translation
that carries the most predicted tracks onto a detection (each track counted once), searched
around the previous frame's shift, and refines it by the median of its inliers. When fewer than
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

An estimate is also pulled towards the last shift, which counts as `prior_weight` (3, at
every frame rate) more inliers: a frame with three noisy boxes moves the camera less than one
with thirty. On aiwei_1, motion only, HOTA / IDsw at 30 fps went from 76.71 / 14 to 78.03 / 6
(level B), 83.55 / 13 to 83.66 / 10 (C), 93.78 / 9 to 93.81 / 6 (D). Scaled down with the frame
rate (1 at 10 fps, 0.5 at 5) it gained rendered grapes at 5 fps under an earlier default (65.87
to 66.79 HOTA) but lost aiwei_1 level A at 15 fps (58.43 to 57.12): the vote needs its anchor
most among a noisy detector's boxes. After a reset there is no last motion, and the first
estimate is the boxes' own: taken as a camera at rest, zero pulled it 3 inliers' worth short
(a drone moving 14 px a frame was estimated at 10), the tracks' velocities took up the rest for
good (the vote sees only what they leave), and HOTA / IDF1 / IDsw went, without that pull, from
81.67 / 94.05 / 9 to 82.16 / 94.78 / 7 on aiwei_1 10 fps level B, 90.51 / 95.62 / 9 to 90.71 /
96.06 / 8 at 30 fps level C, 81.52 / 94.88 / 67 to 81.70 / 95.01 / 58 on rendered grapes from a
drone at 5 fps, boxes only, and 77.32 / 87.92 / 11 to 77.59 / 88.42 / 10 at its level R; within
0.02 on the other aiwei_1 sets and the walkers (2026-12-24).

The vote itself prefers shifts near the last one: a hypothesis loses `jump_penalty` (3) votes
times its squared distance from the last shift over the squared search radius, so a shift at
the window's edge needs three more tracks than one at its centre. Self-similar crops alias at
one plant spacing, and with a few noisy boxes an aliased shift can gather one vote more than the
true one. On aiwei_1 level A at 10 fps, motion only, one such frame (a shift of -48 px voted
over the true +59) dragged the camera estimate for twenty frames: HOTA / IDF1 / IDsw 54.22 /
69.31 / 44 -> 55.08 / 70.60 / 34 with the penalty. It changed no other of the 14 benchmark sets
nor the 9 held-out ones (the six rendered sets run from their boxes alone included), and 3 to 30
all gave these same results.

Vectorised over candidate pairs: the hypotheses are the shifts of (track, detection) pairs
inside the search window, each scored against all pairs in one (H, K) array. They are each
track's pair nearest the last shift and a stride over the pairs, `max_hypotheses` in all (the
stride at least a quarter). The stride alone missed the camera on a drone's boxes: with 15
tracks and 15 boxes inside a window of 4 box sides, the ~10 true pairs of ~200 fell between the
strided ones on some frames, and a shift 100-150 px off won on its 5 votes (the true one had 10).
On rendered grapes seen from a drone, boxes only, HOTA / IDF1 / IDsw went from 70.84 / 78.63 /
55 to 77.38 / 89.67 / 24 at level A (30 fps), 74.54 / 84.81 / 20 -> 77.32 / 87.92 / 11 at level
R and 80.92 / 94.24 / 78 -> 81.52 / 94.88 / 67 at 5 fps; aiwei_1 (<= 10 boxes a frame, few
enough pairs for any stride) was identical and the walkers within 0.01 (2026-12-24).

No peer tracker has this; it is what makes a moving camera trackable from
boxes alone (NTrack's and AgriSORT's camera models need images).
"""

from __future__ import annotations

import numpy as np

from croptrack.errors import ConfigError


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
        max_hypotheses: int = 32,
        max_tracks: int = 64,
        hold: int = 30,
        prior_weight: float = 3.0,
        jump_penalty: float = 3.0,
    ) -> None:
        for name, value in (("radius", radius), ("tolerance", tolerance)):
            if not value > 0:
                raise ConfigError(f"DetectionShift {name} must be > 0, got {value!r}")
        for name, value in (("min_inliers", min_inliers), ("max_hypotheses", max_hypotheses)):
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"DetectionShift {name} must be an integer >= 1, got {value!r}")
        if not (isinstance(max_tracks, int) and max_tracks >= 2) or not 0 <= min_fraction <= 1:
            raise ConfigError("DetectionShift max_tracks must be >= 2, min_fraction in [0, 1]")
        if not (isinstance(hold, int) and hold >= 0):
            raise ConfigError(f"DetectionShift hold must be an integer >= 0, got {hold!r}")
        for name, value in (("prior_weight", prior_weight), ("jump_penalty", jump_penalty)):
            if not value >= 0:
                raise ConfigError(f"DetectionShift {name} must be >= 0, got {value!r}")
        self.radius = radius
        self.tolerance = tolerance
        self.min_inliers = min_inliers
        self.min_fraction = min_fraction
        self.max_hypotheses = max_hypotheses
        self.max_tracks = max_tracks
        self.hold = hold
        self.prior_weight = prior_weight  # the same at every frame rate (module docstring)
        self.jump_penalty = jump_penalty
        self.reset()

    def reset(self) -> None:
        self.prior = np.zeros(2)  # the last accepted shift: where this frame's search starts
        self._since = 0  # frames since it was accepted
        self._known = False  # whether there is one (the search starts at zero regardless)

    def remember(self, shift: np.ndarray) -> None:
        """Take `shift` (from another source, e.g. the frames) as the camera's last motion."""
        self.prior, self._since = np.asarray(shift, dtype=np.float64), 0
        self._known = True

    def estimate(
        self,
        frame: np.ndarray | None,  # noqa: ARG002 (CameraMotion protocol; boxes only)
        dets: np.ndarray,
        tracks: np.ndarray,
    ) -> np.ndarray | None:
        shift = self.shift(dets[:, :4], tracks)
        if shift is None:
            # Too little evidence: the camera keeps its last motion for `hold` frames.
            self._since += 1
            if self._since > self.hold or not self.prior.any():
                return None
            shift = self.prior
        else:
            self.prior, self._since, self._known = shift, 0, True
        sx, sy = shift.tolist()  # a literal: np.eye and a slice write cost more than the rest
        return np.array([[1.0, 0.0, sx], [0.0, 1.0, sy], [0.0, 0.0, 1.0]])

    def shift(self, dets: np.ndarray, tracks: np.ndarray) -> np.ndarray | None:
        """The (2,) common displacement of `tracks` onto `dets` (x1y1x2y2 rows), or None.

        Squared distances on separate x and y arrays throughout: at 24 boxes a frame the cost
        is in the number of numpy calls, and complex `abs` (hypot) or a sum over a length-2
        axis are several times slower than two products and an add.
        """
        n_t, n_d = len(tracks), len(dets)
        if min(n_t, n_d) < self.min_inliers:
            return None
        if n_t > self.max_tracks:  # a camera's shift needs dozens of boxes, not hundreds
            tracks = tracks[np.linspace(0, n_t - 1, self.max_tracks).astype(np.intp)]
        wh = dets[:, 2:4] - dets[:, :2]
        size = float(np.sqrt(np.maximum(wh[:, 0] * wh[:, 1], 0.0)).sum()) / n_d  # mean box size
        if size <= 0:
            return None
        # twice the centres (x and y in one call) of the boxes and of the tracks
        twice_d, twice_t = dets[:, :2] + dets[:, 2:4], tracks[:, :2] + tracks[:, 2:4]
        sx = (twice_d[:, 0] - twice_t[:, 0:1]) / 2.0  # (T, N)
        sy = (twice_d[:, 1] - twice_t[:, 1:2]) / 2.0
        px, py = self.prior.tolist()  # floats: unpacking the array makes numpy scalars
        window = (sx - px) ** 2 + (sy - py) ** 2 <= (self.radius * size) ** 2
        pairs = window.ravel().nonzero()[0]  # (K,) flat indices, track-major
        ti = pairs // n_d  # each pair's track (sorted)
        first = _starts(ti)  # the first pair of each track
        starts = first.nonzero()[0]
        if len(starts) < self.min_inliers:
            return None
        kx, ky = sx.take(pairs), sy.take(pairs)  # (K,) candidate shifts
        rank = first.cumsum() - 1  # each pair's track, 0 .. tracks - 1
        # (H,) hypotheses: each track's pair nearest the last shift (its likeliest detection
        # while the camera moves smoothly), which a stride over hundreds of pairs can miss
        # every one of, and a stride over the pairs for a sudden motion, filling the rest of
        # max_hypotheses (at least a quarter of them)
        moved = (kx - px) ** 2 + (ky - py) ** 2
        nearest = (moved <= np.minimum.reduceat(moved, starts)[rank]).nonzero()[0]
        nearest = nearest[_starts(ti[nearest])]  # one pair per track
        strided = max(self.max_hypotheses - len(nearest), self.max_hypotheses // 4, 1)
        step = max(1, len(kx) // strided)
        hx = np.concatenate((kx[::step], kx[nearest]))  # np.r_ costs ten times as much
        hy = np.concatenate((ky[::step], ky[nearest]))
        tol2 = (self.tolerance * size) ** 2
        dx, dy = hx[:, None] - kx[None, :], hy[:, None] - ky[None, :]
        close = dx * dx + dy * dy <= tol2  # (H, K)
        votes = np.logical_or.reduceat(close, starts, axis=1).sum(axis=1)  # tracks per hyp
        # Most tracks, less the jump penalty (self-similar rows of crops alias at one plant
        # spacing, and the camera does not jump); among equals, the shift nearest the last one.
        dist = (hx - px) ** 2 + (hy - py) ** 2
        penalty = self.jump_penalty * dist / (self.radius * size) ** 2
        tie = 1e-3 * dist / (dist.max() + 1.0)  # with no penalty: equal votes go to the nearest
        best = int((votes - penalty - tie).argmax())
        shift, inliers = self._refine(hx[best], hy[best], kx, ky, ti, starts, rank, tol2)
        if inliers < max(self.min_inliers, self.min_fraction * min(n_t, n_d)):
            return None
        # The camera's last motion counts as `prior_weight` more inliers:
        # the motion changes smoothly, and a frame with 3 noisy boxes should move it less than
        # one with 30.
        w = self.prior_weight if self._known else 0.0  # after a reset: no last motion yet
        return (inliers * shift + w * self.prior) / (inliers + w)

    @staticmethod
    def _refine(
        x: float,
        y: float,
        kx: np.ndarray,
        ky: np.ndarray,
        ti: np.ndarray,
        starts: np.ndarray,
        rank: np.ndarray,
        tol2: float,
    ) -> tuple[np.ndarray, int]:
        """Median of each inlier track's best pair shift, with the number of inlier tracks.

        The median, not the mean: most inliers land within a pixel or two of the camera's
        shift and a few a third of a box off (a jittered box, an object turning on its own),
        and each of those moves a mean by its error over the number of inliers, every frame.
        """
        resid = (kx - x) ** 2 + (ky - y) ** 2
        best = np.minimum.reduceat(resid, starts)
        keep = (resid <= np.minimum(best[rank], tol2)).nonzero()[0]
        keep = keep[_starts(ti[keep])]  # one pair per track
        if len(keep) == 0:
            return np.array([x, y]), 0
        ordered = np.sort(np.stack((kx[keep], ky[keep])), axis=1)  # np.median costs 3x as much
        n = len(keep)
        return (ordered[:, (n - 1) // 2] + ordered[:, n // 2]) / 2.0, n


def _starts(sorted_ids: np.ndarray) -> np.ndarray:
    """Mask of each run's first element (np.diff with prepend costs a concatenation)."""
    first = np.empty(len(sorted_ids), bool)
    first[:1] = True
    np.not_equal(sorted_ids[1:], sorted_ids[:-1], out=first[1:])
    return first


def detection_shift(frame_rate: float = 30.0) -> DetectionShift:
    """The `detections` factory (croptrack.cmc.CAMERA_MOTION)."""
    del frame_rate  # the same estimator at every frame rate
    return DetectionShift()
