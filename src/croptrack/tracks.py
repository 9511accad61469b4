"""Track lifecycle: new -> tracked <-> lost -> removed, held for all tracks as arrays.

A track is a row of `Tracks`. Keeping the tracks as columns (struct of arrays) rather than one
object per track lets every step of a frame (predict, cost matrices, updates) run as a few
numpy calls over all tracks at once.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import IntEnum

import numpy as np


class TrackState(IntEnum):
    """ByteTrack's states. A new track is TRACKED but not yet `activated` (unconfirmed)."""

    TRACKED = 1
    LOST = 2
    REMOVED = 3


@dataclass
class Tracks:
    """Columns of per-track state; row i of every array is track i."""

    ids: np.ndarray  # (T,) int64, from 1 per tracker instance
    state: np.ndarray  # (T,) int8 TrackState
    activated: np.ndarray  # (T,) bool: confirmed (matched in two frames, or born in frame 1)
    mean: np.ndarray  # (T, 8) Kalman state x, y, a, h and velocities
    cov: np.ndarray  # (T, 3, 4) Kalman covariance blocks (see kalman.py)
    box: np.ndarray  # (T, 4) x1y1x2y2 of the last matched detection
    score: np.ndarray  # (T,) score of the last matched detection
    cls: np.ndarray  # (T,) class of the last matched detection
    det_index: np.ndarray  # (T,) input row matched in the current frame, -1 if none
    start_frame: np.ndarray  # (T,) frame of birth
    last_frame: np.ndarray  # (T,) frame of the last match
    lost_from: np.ndarray  # (T,) frame a revived track's loss counts from until it holds, 0: none
    length: np.ndarray  # (T,) frames matched since (re)activation
    banks: np.ndarray  # (T, P, D) float32 EMA prototypes (D = 0 until features arrive)
    n_features: np.ndarray  # (T,) bank updates so far
    misses: np.ndarray  # (T,) consecutive frames unmatched
    occluded_at: np.ndarray  # (T,) frame an occlusion began, 0 if not occluded
    last_occluded: np.ndarray  # (T,) last frame the track was occluded, 0 if never
    velocities: np.ndarray  # (T, K, 4) velocities after the last K updates, oldest first
    innovation: np.ndarray  # (T, 2) normalised centre innovation of the last match (nan: none)
    # The written box's filter, where the motion model keeps one of its own (`MotionModel.written`)
    out_mean: np.ndarray  # (T, 8) as `mean`
    out_cov: np.ndarray  # (T, 3, 4) as `cov`
    out_innovation: np.ndarray  # (T, 2) as `innovation`

    @classmethod
    def empty(cls, n_prototypes: int, dim: int = 0, history: int = 0) -> Tracks:
        """No tracks; `history` velocities kept per track (for occlusion roll-back)."""
        return cls(
            ids=np.empty(0, np.int64),
            state=np.empty(0, np.int8),
            activated=np.empty(0, bool),
            mean=np.empty((0, 8)),
            cov=np.empty((0, 3, 4)),
            box=np.empty((0, 4)),
            score=np.empty(0),
            cls=np.empty(0),
            det_index=np.empty(0, np.int64),
            start_frame=np.empty(0, np.int64),
            last_frame=np.empty(0, np.int64),
            lost_from=np.empty(0, np.int64),
            length=np.empty(0, np.int64),
            banks=np.empty((0, n_prototypes, dim), np.float32),
            n_features=np.empty(0, np.int64),
            misses=np.empty(0, np.int64),
            occluded_at=np.empty(0, np.int64),
            last_occluded=np.empty(0, np.int64),
            velocities=np.empty((0, history, 4)),
            innovation=np.empty((0, 2)),
            out_mean=np.empty((0, 8)),
            out_cov=np.empty((0, 3, 4)),
            out_innovation=np.empty((0, 2)),
        )

    @classmethod
    def born(
        cls,
        dets: np.ndarray,
        det_idx: np.ndarray,
        mean: np.ndarray,
        cov: np.ndarray,
        *,
        first_id: int,
        frame_id: int,
        activated: bool | np.ndarray,
        n_prototypes: int,
        dim: int,
        history: int,
    ) -> Tracks:
        """New tracks, ids from `first_id`, from the (N, 6) detections `dets` (input rows
        `det_idx`) and their motion model's state; empty banks of `dim` features."""
        n = len(dets)
        return cls(
            ids=np.arange(first_id, first_id + n, dtype=np.int64),
            state=np.full(n, TrackState.TRACKED, np.int8),
            activated=np.broadcast_to(np.asarray(activated, bool), (n,)).copy(),
            mean=mean,
            cov=cov,
            box=dets[:, :4].copy(),
            score=dets[:, 4].copy(),
            cls=dets[:, 5].copy(),
            det_index=det_idx.astype(np.int64),
            start_frame=np.full(n, frame_id, np.int64),
            last_frame=np.full(n, frame_id, np.int64),
            lost_from=np.zeros(n, np.int64),
            length=np.zeros(n, np.int64),
            banks=np.zeros((n, n_prototypes, dim), np.float32),
            n_features=np.zeros(n, np.int64),
            misses=np.zeros(n, np.int64),
            occluded_at=np.zeros(n, np.int64),
            last_occluded=np.zeros(n, np.int64),
            velocities=np.zeros((n, history, 4)),
            innovation=np.full((n, 2), np.nan),
            out_mean=mean.copy(),
            out_cov=cov.copy(),
            out_innovation=np.full((n, 2), np.nan),
        )

    def __len__(self) -> int:
        return len(self.ids)

    def take(self, index: np.ndarray) -> Tracks:
        """The rows `index` (integer or boolean), as a new Tracks."""
        index = np.asarray(index)
        if index.dtype == bool:  # one nonzero, not one per column
            index = index.nonzero()[0]
        return Tracks(**{name: getattr(self, name).take(index, axis=0) for name in _COLUMNS})

    def extend(self, other: Tracks) -> Tracks:
        """These rows followed by `other`'s."""
        if len(other) == 0:
            return self
        if self.banks.shape[2] != other.banks.shape[2]:
            dim = max(self.banks.shape[2], other.banks.shape[2])
            a, b = _widen(self.banks, dim), _widen(other.banks, dim)
        else:
            a, b = self.banks, other.banks
        merged = {
            name: np.concatenate([getattr(self, name), getattr(other, name)])
            for name in _COLUMNS
            if name != "banks"
        }
        return Tracks(**merged, banks=np.concatenate([a, b]))

    def with_feature_dim(self, dim: int) -> None:
        """Give feature-less banks their width the first time features arrive."""
        if self.banks.shape[2] == 0:
            self.banks = _widen(self.banks, dim)
        elif self.banks.shape[2] != dim:
            raise ValueError(
                f"features have {dim} dimensions but earlier frames had {self.banks.shape[2]}"
            )


_COLUMNS = tuple(f.name for f in fields(Tracks))  # dataclasses.fields costs a call each time


def _widen(banks: np.ndarray, dim: int) -> np.ndarray:
    if banks.shape[2] == dim:
        return banks
    if banks.shape[2] != 0:
        raise ValueError(f"features have {dim} dimensions but earlier frames had {banks.shape[2]}")
    return np.zeros((banks.shape[0], banks.shape[1], dim), np.float32)
