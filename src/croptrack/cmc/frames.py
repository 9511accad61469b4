"""Camera motion from the images: `sparse-flow` (corners + Lucas-Kanade) and `orb` (ORB matches).

Both follow BoT-SORT's global motion compensation: work on a downscaled grey frame, search for
features only outside the detection boxes (objects may move; the background is the camera),
fit a RANSAC partial affine (a similarity: rotation, uniform scale, shift, what a camera
moving over a field mostly does, and what `kalman.warp` keeps exactly) between the previous
frame's features and this frame's, and scale it back to full-resolution pixels.

Every failure is a None, never a guess: the first frame, a frame of another size (resets),
a textureless frame, too few RANSAC inliers or too small a share of them, or a warp no camera
makes between two frames.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import cv2
import numpy as np

from croptrack.errors import ConfigError

log = logging.getLogger(__name__)
_EMPTY_PTS = np.empty((0, 1, 2), dtype=np.float32)


class _FrameMotion:
    """Shared parts: frame preparation, the detection mask, the fit and its sanity checks."""

    uses_frames = True

    def __init__(
        self,
        *,
        downscale: float = 4.0,
        min_side: int = 320,
        min_inliers: int = 15,
        min_inlier_ratio: float = 0.3,
        max_shift: float = 0.25,
        ransac_threshold: float = 2.0,
        full_affine: bool = False,
        box_margin: float = 0.05,
        border: float = 0.02,
    ) -> None:
        """The settings both estimators share, with sparse-flow's defaults (ORB changes two).

        `downscale`: divide both frame sides by it before any search, but keep the longer
        side at least `min_side` pixels (small videos are not shrunk to nothing).
        `ransac_threshold` is in full-resolution pixels. `max_shift`: largest feature motion, a
        fraction of the frame's longer side. `box_margin`: each masked box grows by this
        fraction of its size. `border`: fraction of each side kept free of features.
        """
        if not downscale >= 1.0:
            raise ConfigError(f"downscale must be >= 1, got {downscale}")
        if min_side < 0:
            raise ConfigError(f"min_side must be >= 0, got {min_side}")
        if min_inliers < 3:
            raise ConfigError(f"min_inliers must be >= 3, got {min_inliers}")
        if not 0.0 <= min_inlier_ratio <= 1.0:
            raise ConfigError(f"min_inlier_ratio must be in [0, 1], got {min_inlier_ratio}")
        if not 0.0 < max_shift <= 1.0:
            raise ConfigError(f"max_shift must be in (0, 1], got {max_shift}")
        if not ransac_threshold > 0.0:
            raise ConfigError(f"ransac_threshold must be > 0, got {ransac_threshold}")
        if box_margin < 0.0:
            raise ConfigError(f"box_margin must be >= 0, got {box_margin}")
        if not 0.0 <= border < 0.5:
            raise ConfigError(f"border must be in [0, 0.5), got {border}")
        self.downscale = float(downscale)
        self.min_side = int(min_side)
        self.min_inliers = int(min_inliers)
        self.min_inlier_ratio = float(min_inlier_ratio)
        self.max_shift = float(max_shift)
        self.ransac_threshold = float(ransac_threshold)
        self.full_affine = bool(full_affine)
        self.box_margin = float(box_margin)
        self.border = float(border)
        self._full_shape: tuple[int, int] | None = None  # (H, W) of the previous frame
        self._said_no_frame = False

    def reset(self) -> None:
        """Forget the previous frame (a new video starts)."""
        self._full_shape = None
        self._forget()

    def _forget(self) -> None:  # pragma: no cover - each estimator drops its own state
        raise NotImplementedError

    def estimate(
        self,
        frame: np.ndarray | None,
        dets: np.ndarray,
        tracks: np.ndarray,  # noqa: ARG002 (CameraMotion protocol; masks dets, not tracks)
    ) -> np.ndarray | None:
        """3x3 warp from the previous frame's pixels to this frame's, or None if unknown."""
        if frame is None:
            return self._no_frame()
        return self._register(self._prepare(frame), dets)

    def _register(  # pragma: no cover - each estimator registers its own way
        self, grey: np.ndarray, dets: np.ndarray
    ) -> np.ndarray | None:
        """The warp onto this frame's downscaled grey image, given its detections."""
        raise NotImplementedError

    def _no_frame(self) -> None:
        """No image to register: no warp (motion only), said once per estimator."""
        if not self._said_no_frame:
            log.info("camera motion %r needs frames and got none: motion only", type(self).__name__)
            self._said_no_frame = True

    def _setup(self, h: int, w: int) -> None:
        """Plan the downscaling for frames of (h, w): halvings, then one bilinear step.

        The factor is `downscale`, less if that would make the longer side under `min_side`.

        cv2.resize's INTER_AREA is fast for an exact factor of 2 (measured: one 4x reduction
        costs ~10x one halving, a 3x one ~20x), so halve while the factor left is >= 2,
        cropping an odd row or column, and cover the remainder (< 2, little aliasing)
        bilinearly. `_to_small` maps full-resolution pixel coordinates to the downscaled
        image's (pixel centres).
        """
        self._full_shape = (h, w)
        factor = min(self.downscale, max(1.0, max(h, w) / max(self.min_side, 1)))
        tw, th = max(1, round(w / factor)), max(1, round(h / factor))
        a = np.array([1.0, 1.0])  # x_small = a * x + b, per axis
        b = np.array([0.0, 0.0])
        cw, ch = w, h
        self._halvings: list[tuple[int, int]] = []
        while cw // 2 >= tw and ch // 2 >= th and cw >= 2 and ch >= 2:
            cw, ch = cw // 2, ch // 2
            self._halvings.append((cw, ch))
            a, b = a / 2, (b + 0.5) / 2 - 0.5
        self._final = (tw, th) if (tw, th) != (cw, ch) else None
        if self._final is not None:
            f = np.array([tw / cw, th / ch])
            a, b = a * f, (b + 0.5) * f - 0.5
        self._small_size = (tw, th)
        self._to_small = np.array([[a[0], 0.0, b[0]], [0.0, a[1], b[1]], [0.0, 0.0, 1.0]])
        self._from_small = np.linalg.inv(self._to_small)
        self._base_mask = np.zeros((th, tw), dtype=np.uint8)
        bx, by = round(self.border * tw), round(self.border * th)
        self._base_mask[by : th - by, bx : tw - bx] = 255

    def _prepare(self, frame: np.ndarray) -> np.ndarray:
        """The downscaled grey image (never a view of `frame`, which the caller may reuse); a
        frame of a new size resets the state first."""
        if frame.dtype != np.uint8:
            raise ValueError(f"frame must be uint8, got {frame.dtype}")
        channels = 1 if frame.ndim == 2 else frame.shape[2] if frame.ndim == 3 else 0
        if channels not in (1, 3, 4):
            raise ValueError(f"frame must be (H, W), (H, W, 3) or (H, W, 4), got {frame.shape}")
        h, w = frame.shape[:2]
        if (h, w) != self._full_shape:
            self.reset()
            self._setup(h, w)
        if channels == 3:
            grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        elif channels == 4:
            grey = cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
        elif self._halvings or self._final is not None:
            grey = frame.reshape(h, w)  # resized below: a new array
        else:
            grey = frame.reshape(h, w).copy()  # C order
        for cw, ch in self._halvings:
            grey = cv2.resize(grey[: 2 * ch, : 2 * cw], (cw, ch), interpolation=cv2.INTER_AREA)
        if self._final is not None:
            grey = cv2.resize(grey, self._final, interpolation=cv2.INTER_LINEAR)
        return grey

    def _mask(self, dets: np.ndarray | None) -> np.ndarray:
        """255 where features may be searched: inside the border, outside every (grown) box."""
        if dets is None or len(dets) == 0:
            return self._base_mask
        boxes = np.asarray(dets, dtype=np.float64).reshape(len(dets), -1)[:, :4]
        grow = self.box_margin * (boxes[:, 2:4] - boxes[:, :2])
        scale = self._to_small[[0, 1], [0, 1]]
        lo = np.floor((boxes[:, :2] - grow) * scale).astype(np.intp)
        hi = np.ceil((boxes[:, 2:4] + grow) * scale).astype(np.intp)
        mask = self._base_mask.copy()
        for x1, y1, x2, y2 in np.hstack([lo.clip(0), hi.clip(0)]).tolist():
            mask[y1:y2, x1:x2] = 0
        return mask

    def _fit(
        self, prev_pts: np.ndarray, pts: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """RANSAC warp scaled to a full-res 3x3 and the inlier flags, or (None, None) if unsound.

        Matches moving more than `max_shift` are dropped first. The estimate stands only with
        `min_inliers` inliers that are also `min_inlier_ratio` of the matches: flow into a
        textureless frame or a scene change gives scattered matches that RANSAC would still fit.
        """
        prev_pts = prev_pts.reshape(-1, 2)
        pts = pts.reshape(-1, 2)
        step = pts - prev_pts
        limit = self.max_shift * max(self._small_size)
        near = np.einsum("ij,ij->i", step, step) <= limit * limit
        n = int(near.sum())
        if n < self.min_inliers:
            return None, None
        fit = cv2.estimateAffine2D if self.full_affine else cv2.estimateAffinePartial2D
        warp, flags = fit(
            prev_pts[near],
            pts[near],
            method=cv2.RANSAC,
            ransacReprojThreshold=self.ransac_threshold * self._to_small[0, 0],
            maxIters=2000,
            confidence=0.995,
            refineIters=10,
        )
        if warp is None or flags is None:
            return None, None
        inliers = np.zeros(len(pts), dtype=bool)
        inliers[near] = flags.reshape(-1).astype(bool)
        count = int(inliers.sum())
        if count < self.min_inliers or count < self.min_inlier_ratio * n:
            return None, None
        small = np.vstack([warp, [0.0, 0.0, 1.0]])
        full = self._from_small @ small @ self._to_small
        return (full, inliers) if self._plausible(full) else (None, None)

    def _plausible(self, h: np.ndarray) -> bool:
        """A warp a camera makes between two frames: finite, scale 0.5..2, no fold or big
        shear, and the frame centre moved no more than `max_shift` allows the features."""
        if not np.isfinite(h).all():
            return False
        (a, b, tx), (c, d, ty) = h[:2].tolist()
        det = a * d - b * c
        if det <= 0.0:
            return False
        q = a * a + b * b + c * c + d * d  # singular values s1 >= s2: s1^2 + s2^2 = q
        s1 = math.sqrt((q + math.sqrt(max(q * q - 4.0 * det * det, 0.0))) / 2.0)
        s2 = det / s1
        if s2 < 0.5 or s1 > 2.0 or s1 > 1.5 * s2:
            return False
        assert self._full_shape is not None
        hh, ww = self._full_shape
        cx, cy = (ww - 1) / 2, (hh - 1) / 2
        moved = math.hypot(a * cx + b * cy + tx - cx, c * cx + d * cy + ty - cy)
        return moved <= 1.5 * self.max_shift * max(hh, ww)


class SparseFlowMotion(_FrameMotion):
    """Corners (goodFeaturesToTrack) followed into the next frame by pyramidal Lucas-Kanade.

    Sub-pixel flow makes it the more accurate and the faster of the two. The RANSAC inliers
    that land outside this frame's boxes are followed on into the next frame; corners are
    searched afresh (the costlier step) only when fewer than `min_tracked` of `max_corners`
    survive, every `redetect_every` frames (to cover what came into view), or after a failure.
    `redetect_every=1` searches every frame, as BoT-SORT does.

    Defaults from benchmarks/cmc_speed.py (1280 x 720, one OpenCV thread, the 2-core dev
    machine): downscale 4 (a 320 x 180 search image) with corners searched every 10th frame
    costs ~4.3 ms/frame of CPU for a ~0.07 px mean corner error; downscale 2 gives ~0.03 px for
    ~5.3 ms, and searching corners every frame ~6.8 ms. Both errors are far below a detector's
    box noise, so the speed decides. Partial affine: on that (similarity) camera motion full
    affine's extra freedom only adds error (~0.09 px).
    """

    def __init__(
        self,
        *,
        max_corners: int = 150,
        quality_level: float = 0.01,
        min_distance: float = 5.0,
        block_size: int = 3,
        win_size: int = 9,
        pyramid_levels: int = 3,
        lk_iterations: int = 10,
        redetect_every: int = 10,
        min_tracked: float = 0.5,
        **registration: Any,
    ) -> None:
        """`min_distance` (between corners) and the LK `win_size` are in downscaled pixels.
        `registration`: `_FrameMotion`'s settings (downscale, min_side, min_inliers, ...)."""
        super().__init__(**registration)
        if max_corners < self.min_inliers:
            raise ConfigError(f"max_corners ({max_corners}) must be >= min_inliers")
        if redetect_every < 1 or not 0.0 <= min_tracked <= 1.0:
            raise ConfigError("redetect_every must be >= 1 and min_tracked in [0, 1]")
        self.max_corners = int(max_corners)
        self.quality_level = float(quality_level)
        self.min_distance = float(min_distance)
        self.block_size = int(block_size)
        self.redetect_every = int(redetect_every)
        self.min_tracked = float(min_tracked)
        self.lk_params = {
            "winSize": (int(win_size), int(win_size)),
            "maxLevel": int(pyramid_levels),
            "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, int(lk_iterations), 0.03),
        }
        self._forget()

    def _forget(self) -> None:
        self._prev_grey: np.ndarray | None = None
        self._prev_pts = _EMPTY_PTS
        self._age = 0  # frames since the corners were searched

    def _corners(self, grey: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Corners outside the boxes; if the boxes hide nearly all of the background, the
        corners anywhere (field crops stand still: their texture moves with the camera)."""
        for m in (mask, self._base_mask):
            pts = cv2.goodFeaturesToTrack(
                grey,
                maxCorners=self.max_corners,
                qualityLevel=self.quality_level,
                minDistance=self.min_distance,
                mask=m,
                blockSize=self.block_size,
            )
            if pts is not None and len(pts) >= self.min_inliers:
                return pts
        return _EMPTY_PTS

    def _register(self, grey: np.ndarray, dets: np.ndarray) -> np.ndarray | None:
        mask = self._mask(dets)
        warp, kept = None, _EMPTY_PTS
        if self._prev_grey is not None and len(self._prev_pts) >= self.min_inliers:
            moved, status, _ = cv2.calcOpticalFlowPyrLK(
                self._prev_grey, grey, self._prev_pts, None, **self.lk_params
            )
            ok = status.reshape(-1) == 1
            moved = moved[ok]
            warp, inliers = self._fit(self._prev_pts[ok], moved)
            if inliers is not None:
                kept = moved[inliers]
                xy = np.rint(kept.reshape(-1, 2)).astype(np.intp)
                sh, sw = mask.shape
                inside = (xy[:, 0] >= 0) & (xy[:, 0] < sw) & (xy[:, 1] >= 0) & (xy[:, 1] < sh)
                kept, xy = kept[inside], xy[inside]
                kept = kept[mask[xy[:, 1], xy[:, 0]] > 0]
        self._age += 1
        if (
            warp is None
            or self._age >= self.redetect_every
            or len(kept) < max(self.min_inliers, self.min_tracked * self.max_corners)
        ):
            kept, self._age = self._corners(grey, mask), 0
        self._prev_grey, self._prev_pts = grey, kept
        return warp

    @property
    def last_grey(self) -> np.ndarray | None:
        """The last frame's downscaled grey image (for a fallback estimator on the same pair)."""
        return self._prev_grey


class OrbMotion(_FrameMotion):
    """ORB keypoints matched by Hamming distance (Lowe's ratio test) between consecutive frames.

    Slower and coarser than `sparse-flow` (keypoints sit on whole pixels of a pyramid level),
    but matching by descriptor has no convergence radius: it holds for larger jumps. Downscale
    2 by default: at 4 its corner error grows past 1 px (benchmarks/cmc_speed.py).
    """

    def __init__(
        self,
        *,
        n_features: int = 500,
        fast_threshold: int = 20,
        pyramid_levels: int = 1,
        ratio: float = 0.8,
        downscale: float = 2.0,
        ransac_threshold: float = 3.0,
        **registration: Any,
    ) -> None:
        """`ratio`: keep a match if best / second-best Hamming distance is below it.
        `pyramid_levels` 1: consecutive frames differ in scale by a few percent, so ORB's scale
        pyramid (twice the time) buys nothing. `registration`: the rest of `_FrameMotion`'s
        settings, as SparseFlowMotion."""
        super().__init__(downscale=downscale, ransac_threshold=ransac_threshold, **registration)
        if not 0.0 < ratio <= 1.0:
            raise ConfigError(f"ratio must be in (0, 1], got {ratio}")
        if n_features < self.min_inliers:
            raise ConfigError(f"n_features ({n_features}) must be >= min_inliers")
        self.ratio = float(ratio)
        self._orb = cv2.ORB_create(
            nfeatures=int(n_features),
            scaleFactor=1.2,
            nlevels=int(pyramid_levels),
            edgeThreshold=15,
            patchSize=15,
            fastThreshold=int(fast_threshold),
        )
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self._forget()

    def _forget(self) -> None:
        self._prev_pts = np.empty((0, 2), dtype=np.float32)
        self._prev_desc: np.ndarray | None = None

    def _features(self, grey: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Keypoints outside the boxes, or anywhere if the boxes leave too few (see
        SparseFlowMotion._corners)."""
        for m in (mask, self._base_mask):
            keypoints, desc = self._orb.detectAndCompute(grey, m)
            if len(keypoints) >= self.min_inliers:
                return cv2.KeyPoint_convert(keypoints).reshape(-1, 2), desc
        return np.empty((0, 2), dtype=np.float32), None

    def _register(self, grey: np.ndarray, dets: np.ndarray) -> np.ndarray | None:
        pts, desc = self._features(grey, self._mask(dets))
        prev_pts, prev_desc = self._prev_pts, self._prev_desc
        self._prev_pts, self._prev_desc = pts, desc
        return self._match(prev_pts, prev_desc, pts, desc)

    def between(
        self, prev_grey: np.ndarray, prev_dets: np.ndarray, grey: np.ndarray, dets: np.ndarray
    ) -> np.ndarray | None:
        """The warp between two downscaled grey images of this estimator's scale (see
        `size_for`) and their detections, without having followed the frames: the fallback
        of another estimator, on the images it made."""
        prev_pts, prev_desc = self._features(prev_grey, self._mask(prev_dets))
        pts, desc = self._features(grey, self._mask(dets))
        return self._match(prev_pts, prev_desc, pts, desc)

    def size_for(self, frame: np.ndarray) -> None:
        """Plan the downscaling for `frame`'s size (what `between`'s images were made with)."""
        if frame.shape[:2] != self._full_shape:
            self.reset()
            self._setup(*frame.shape[:2])

    def _match(
        self,
        prev_pts: np.ndarray,
        prev_desc: np.ndarray | None,
        pts: np.ndarray,
        desc: np.ndarray | None,
    ) -> np.ndarray | None:
        if prev_desc is None or desc is None:
            return None
        pairs = self._matcher.knnMatch(prev_desc, desc, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < self.ratio * p[1].distance]
        if len(good) < self.min_inliers:
            return None
        src = prev_pts[[m.queryIdx for m in good]]
        dst = pts[[m.trainIdx for m in good]]
        return self._fit(src, dst)[0]


def sparse_flow(frame_rate: float = 30.0) -> SparseFlowMotion:
    """The default frame estimator: corners + Lucas-Kanade, partial affine (any frame rate:
    registration compares two frames)."""
    del frame_rate
    return SparseFlowMotion()


def orb(frame_rate: float = 30.0) -> OrbMotion:
    """ORB matching, partial affine (any frame rate)."""
    del frame_rate
    return OrbMotion()


def agrisort_flow(frame_rate: float = 30.0) -> SparseFlowMotion:
    """AgriSORT's flow (Lio320/AgriSORT, tracker.py): 200 corners searched every frame at full
    resolution (quality 0.01, 10 px apart), Lucas-Kanade 21 x 21 over 3 levels, a full affine
    by RANSAC at 5 px. Detection boxes are masked out, which AgriSORT does not do."""
    del frame_rate
    return SparseFlowMotion(
        downscale=1.0,
        max_corners=200,
        min_distance=10.0,
        win_size=21,
        lk_iterations=30,
        redetect_every=1,
        ransac_threshold=5.0,
        full_affine=True,
    )
