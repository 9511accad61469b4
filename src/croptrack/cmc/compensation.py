"""Camera-motion compensation as the tracker applies it, once a frame, to every prediction.

The warp is the caller's (`update(warp=)`, e.g. odometry) or the configured estimator's. An
estimator's warp that no camera makes (`as_homography`: a plug-in's, or a degenerate fit's)
leaves its frame uncompensated, said once: one such frame would send every track off its object.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from croptrack.cmc import as_homography, get_camera_motion
from croptrack.errors import ConfigError
from croptrack.kalman import xyah_to_xyxy
from croptrack.notices import Notices
from croptrack.tracks import Tracks, TrackState

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig
    from croptrack.motion import MotionModel

TRACKED = int(TrackState.TRACKED)


class CameraCompensation:
    """The configured estimator (None: `camera_motion: none`) and the warp's application."""

    def __init__(self, config: TrackerConfig, notices: Notices) -> None:
        self.name = config.motion.camera
        self.floor = config.detections.low_thresh  # the boxes an estimator sees: those tracked
        self.estimator = get_camera_motion(config.motion.camera, config.frame_rate)
        self.notices = notices

    def reset(self) -> None:
        if self.estimator is not None:
            self.estimator.reset()

    def apply(
        self,
        t: Tracks,
        motion: MotionModel,
        dets: np.ndarray,
        frame: np.ndarray | None,
        warp: np.ndarray | None,
        frame_id: int,
    ) -> np.ndarray | None:
        """Move every track's prediction by `warp` (a checked homography), or by the
        estimator's from `frame` or the boxes where none is given; the warp applied, or None."""
        if warp is None and self.estimator is not None:
            boxes = dets[dets[:, 4] > self.floor]
            predicted = xyah_to_xyxy(t.mean[t.state == TRACKED])
            warp = self._possible(self.estimator.estimate(frame, boxes, predicted), frame_id)
        if warp is not None and len(t):
            motion.warp(t, warp)
        return warp

    def _possible(self, warp: np.ndarray | None, frame_id: int) -> np.ndarray | None:
        """An estimator's warp as a homography, or None where it is one no camera makes."""
        if warp is None:
            return None
        try:
            return as_homography(warp)
        except ConfigError as exc:
            self.notices.warning(
                "warp",
                f"camera motion {self.name!r} estimated an impossible warp "
                f"at frame {frame_id} ({exc}); such frames are not compensated",
            )
            return None
