"""What `CropTrack.update` is given, checked once: detections, features, and the work bound.

Each problem is one ValueError saying what is wrong with which row. Work is bounded whatever
the input: at most `detections.max_per_frame` rows a frame are tracked (the highest scores), and the
caller's row number of each is kept, so that `det_index` still names the caller's rows.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from croptrack.io.mot import MAX_COORD
from croptrack.notices import Notices
from croptrack.prototypes import unit_features

if TYPE_CHECKING:
    from croptrack.appearance import Embedder
    from croptrack.config import TrackerConfig

NO_ROWS = np.empty(0, bool)


class FrameInput(NamedTuple):
    """One frame's input as the tracker uses it."""

    dets: np.ndarray  # (N, 6) float64 x1, y1, x2, y2, score, cls
    feats: np.ndarray | None  # (N, D) unit float32 features, None: motion only
    has_feature: np.ndarray  # (N,) bool: the rows whose feature is not all zero
    kept: np.ndarray | None  # the caller's row of each row; None: every row, in order


class InputCheck:
    """The checks on one frame's input, with the `detections.max_per_frame` cap (`__call__`)."""

    def __init__(self, config: TrackerConfig, notices: Notices) -> None:
        self.max_per_frame = config.detections.max_per_frame
        self.floor = config.detections.low_thresh
        self.appearance = config.appearance.metric != "none"
        self.notices = notices

    def __call__(
        self,
        dets: np.ndarray,
        features: np.ndarray | None,
        frame: np.ndarray | None,
        embedder: Embedder | None,
        frame_id: int,
    ) -> FrameInput:
        """The frame's rows to track and their unit features (None: motion only), the
        embedder's on `frame` where no features are given."""
        dets = checked_dets(dets)
        if features is not None:
            features = checked_features(features, len(dets))
        kept = self._kept(dets, frame_id)
        if kept is not None:
            dets, features = dets[kept], features[kept] if features is not None else None
        if not self.appearance:
            return FrameInput(dets, None, NO_ROWS, kept)
        if features is None and frame is not None and embedder is not None:
            embedded = embedder.embed(frame, dets[:, :4])
            source = f"embedder {type(embedder).__name__}'s features"
            features = checked_features(embedded, len(dets), source)
        if features is None:
            self.notices.info(
                "motion-only", "no appearance features given, running motion-only (IoU)"
            )
            return FrameInput(dets, None, NO_ROWS, kept)
        return FrameInput(dets, *unit_features(features), kept)

    def _kept(self, dets: np.ndarray, frame_id: int) -> np.ndarray | None:
        """The `detections.max_per_frame` highest-scoring rows (ties: the first), in input order;
        None where all are. Said once when a dropped row could have been tracked (scored above
        `detections.low_thresh`)."""
        cap = self.max_per_frame
        if len(dets) <= cap:
            return None
        kept = np.sort(np.argsort(-dets[:, 4], kind="stable")[:cap])
        dropped = np.ones(len(dets), bool)
        dropped[kept] = False
        if (dets[dropped, 4] > self.floor).any():
            self.notices.warning(
                "cap",
                f"frame {frame_id} has {len(dets)} boxes: tracked the "
                f"detections.max_per_frame={cap} highest-scoring (raise it to track more)",
            )
        return kept


def checked_dets(dets: np.ndarray) -> np.ndarray:
    """`dets` as (N, 6) float64 x1, y1, x2, y2, score, cls (cls 0 when not given); ValueError
    for another shape, a value that is not finite or a coordinate beyond MAX_COORD."""
    dets = np.asarray(dets, dtype=np.float64)
    if dets.size == 0:
        dets = np.empty((0, 6))
    if dets.ndim != 2 or dets.shape[1] not in (5, 6):
        raise ValueError(
            f"dets must be (N, 5) or (N, 6) x1, y1, x2, y2, score[, cls]; got {dets.shape}"
        )
    if dets.shape[1] == 5:  # cls 0 (np.column_stack costs several times more)
        dets = np.concatenate([dets, np.zeros((len(dets), 1))], axis=1)
    if not np.isfinite(dets).all():
        bad = int(np.flatnonzero(~np.isfinite(dets).all(axis=1))[0])  # an error: not hot
        raise ValueError(f"dets row {bad} is not finite: {dets[bad].tolist()}")
    if len(dets) and np.abs(dets[:, :4]).max() > MAX_COORD:
        bad = int(np.argmax(np.abs(dets[:, :4]).max(axis=1) > MAX_COORD))
        raise ValueError(
            f"dets row {bad} has a coordinate beyond +-{MAX_COORD} px: {dets[bad, :4].tolist()}"
        )
    if (dets[:, 2:4] <= dets[:, :2]).any():  # one test for the usual frame with none
        # Zero-area boxes cannot be tracked (aspect ratio undefined): give them no score so
        # that the split drops them, keeping row numbers intact for det_index.
        degenerate = (dets[:, 2] <= dets[:, 0]) | (dets[:, 3] <= dets[:, 1])
        dets = dets.copy()
        dets[degenerate, 4] = -1.0
    return dets


def checked_features(features: np.ndarray, n: int, what: str = "features") -> np.ndarray:
    """`features` as (n, D) float32, every value finite; ValueError saying what is wrong.

    BoxMOT's `update(dets, img)` puts the frame here: an image is named as such, with the
    argument it belongs to. Checked in float32: a float64 above 3.4e38 becomes inf there.
    """
    raw = np.asarray(features)
    image = raw.ndim == 3 or (raw.ndim == 2 and raw.dtype == np.uint8 and len(raw) != n)
    if image:
        raise ValueError(
            f"features must be (N, D), one row per detection; got {raw.shape} {raw.dtype}, "
            "which looks like an image: pass it as frame= (update(dets, frame=image))"
        )
    if raw.ndim != 2 or len(raw) != n:
        raise ValueError(
            f"{what} must be (N, D) with one row per detection (N = {n}); got {raw.shape}"
        )
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"{what} must be real numbers, got dtype {raw.dtype}")
    if raw.dtype == np.float32:  # nothing to cast, no errstate (it costs more than the cast)
        feats = raw
    else:
        with np.errstate(over="ignore", invalid="ignore"):
            feats = raw.astype(np.float32)
    finite = np.isfinite(feats).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        why = "a value beyond float32's range (3.4e38)" if np.isfinite(raw[row]).all() else ""
        raise ValueError(f"{what} row {row} has {why or 'NaN or inf'} (they must be finite)")
    return feats
