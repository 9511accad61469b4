"""The appearance distance of track-detection pairs, as the association stages ask for it.

The cosine distance of a detection's feature to the nearest prototype of a track's bank
(croptrack.prototypes) or, under `appearance.metric: reranking`, the k-reciprocal re-ranked
distance (croptrack.reranking, the paper's eq. 5). Re-ranking needs the distances over the
joint set of detections and prototypes, in the first association and again, on what it left,
in the second: the frame's first call computes them, a later call on subsets of its detections
and tracks slices them instead of recomputing.
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from threadpoolctl import ThreadpoolController

from croptrack.notices import Notices
from croptrack.prototypes import gallery, min_over_prototypes, nearest_prototype, prototype_slots
from croptrack.reranking import original_distance, rerank
from croptrack.tracks import Tracks

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig

# Re-ranking's (n, n) matrices over a frame's detections and prototypes: a real frame has a few
# hundred samples (TexCot22: about 25 boxes and 50 tracks of 3 prototypes); at 2048 re-ranking
# peaks at 63 MB (tracemalloc, 1000 boxes and 1048 prototypes).
RERANK_MAX_SAMPLES = 2048


class FrameGram(NamedTuple):
    """The original distances over [detections; prototypes] computed at one frame."""

    frame_id: int
    det_idx: np.ndarray  # the detection rows, sorted
    rows: np.ndarray  # the track row owning each prototype entry
    dist: np.ndarray  # (len(det_idx) + len(rows), same)


class AppearanceCost:
    """`cost(...)`: the appearance distance of the pairs that can match; nan elsewhere."""

    def __init__(self, config: TrackerConfig, notices: Notices, blas_threads: int | None = 1):
        self.gate = config.appearance.gate
        self.reranking = config.appearance.metric == "reranking"
        self.k1, self.k2, self.lambda_r = (
            config.appearance.k1,
            config.appearance.k2,
            config.appearance.lambda_r,
        )
        self.n_prototypes = len(config.appearance.alphas)
        self.distinct_prototypes = config.appearance.distinct_prototypes
        self.notices = notices
        # Re-ranking's matrices are a few hundred rows: multi-threaded BLAS spends more on
        # synchronising threads than it saves (1.7 vs 2.1 ms/frame measured on TexCot22), and
        # batch runs put one tracker on each core anyway. None leaves BLAS as it is.
        self._blas = ThreadpoolController() if blas_threads is not None else None
        self._blas_threads = blas_threads
        self.gram: FrameGram | None = None  # this frame's re-ranking distances

    def reset(self) -> None:
        self.gram = None

    def cost(
        self,
        t: Tracks,
        tracks: np.ndarray,
        det_idx: np.ndarray,
        feats: np.ndarray | None,
        pairs: np.ndarray,
        has_feature: np.ndarray,
        frame_id: int,
    ) -> np.ndarray:
        """(tracks, dets) appearance distance for the `pairs` that can match; nan elsewhere.

        Nan also marks a pair whose appearance is unknown or uninformative: its cosine distance is
        over `appearance.gate`, so unrelated features (a weak or random embedder) leave the
        decision to motion. Re-ranking runs on all detections and tracks of this association step
        (its neighbourhoods need them) but scores only the requested pairs. `has_feature`: which
        detection rows carry a feature (an all-zero row, e.g. a box outside the frame, does not).
        """
        if feats is None or not pairs.any():
            return np.full((len(tracks), len(det_idx)), np.nan)
        known = has_feature[det_idx]
        if known.all():
            return self._known(t, tracks, det_idx, feats, pairs, frame_id)
        out = np.full((len(tracks), len(det_idx)), np.nan)
        out[:, known] = self._known(t, tracks, det_idx[known], feats, pairs[:, known], frame_id)
        return out

    def _known(
        self,
        t: Tracks,
        tracks: np.ndarray,
        det_idx: np.ndarray,
        feats: np.ndarray,
        pairs: np.ndarray,
        frame_id: int,
    ) -> np.ndarray:
        """`cost` for detections that all carry a feature."""
        out = np.full((len(tracks), len(det_idx)), np.nan)
        ti, di = np.nonzero(pairs)
        cosine = nearest_prototype(t.banks, t.n_features, tracks[ti], feats[det_idx[di]])
        informative = cosine <= self.gate
        ti, di, cosine = ti[informative], di[informative], cosine[informative]
        if len(ti) == 0:
            return out
        if self.reranking and self._rerank_fits(t, tracks, det_idx, frame_id):
            wanted = np.zeros((len(det_idx), len(tracks)), bool)
            wanted[di, ti] = True
            with self._blas_limit():
                dist, owner = self.joint_distance(t, tracks, det_idx, feats, frame_id)
                rer = rerank(dist, len(det_idx), self.k1, self.k2, self.lambda_r, wanted[:, owner])
            slots = prototype_slots(owner, len(tracks), self.n_prototypes)
            out[ti, di] = min_over_prototypes(rer, slots)[ti, di]
        else:
            out[ti, di] = cosine
        return out

    def _rerank_fits(
        self, t: Tracks, tracks: np.ndarray, det_idx: np.ndarray, frame_id: int
    ) -> bool:
        """Whether re-ranking's joint set (the detections and the tracks' prototypes) is at most
        RERANK_MAX_SAMPLES: its matrices are that set squared, so a degenerate frame (thousands
        of boxes and tracks) takes the cosine distance instead, said once."""
        n = len(det_idx) + np.count_nonzero(t.n_features[tracks]) * self.n_prototypes
        if n <= RERANK_MAX_SAMPLES:
            return True
        self.notices.warning(
            "rerank",
            f"re-ranking {n} samples at frame {frame_id} would build {n} x {n} matrices: "
            "used the cosine distance instead",
        )
        return False

    def _blas_limit(self) -> contextlib.AbstractContextManager:
        """BLAS limited to `blas_threads` around re-ranking's matrix products (the only ones
        big enough to thread); entering the limit costs more than any smaller step."""
        if self._blas is None:
            return contextlib.nullcontext()
        return self._blas.limit(limits=self._blas_threads, user_api="blas")

    def joint_distance(
        self, t: Tracks, tracks: np.ndarray, det_idx: np.ndarray, feats: np.ndarray, frame_id: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Original distances over [detections; prototypes of `tracks`] and each entry's owner:
        sliced from this frame's `gram` where it holds them, else computed (the new `gram`)."""
        if self.gram is not None and self.gram.frame_id == frame_id:
            sliced = _slice_gram(self.gram, tracks, det_idx, t)
            if sliced is not None:
                return sliced
        owner, protos = gallery(t.n_features[tracks], self.n_prototypes, self.distinct_prototypes)
        p, dim = t.banks.shape[1:]
        joint = np.empty((len(det_idx) + len(owner), dim), np.float32)
        # mode="clip": the indices are valid, and take(out=) with mode="raise" copies via a buffer
        np.take(feats, det_idx, axis=0, out=joint[: len(det_idx)], mode="clip")
        flat = t.banks.reshape(-1, dim)  # a view: prototype slot r of track i is row i*P + r
        np.take(flat, tracks[owner] * p + protos, axis=0, out=joint[len(det_idx) :], mode="clip")
        dist = original_distance(joint, joint)
        self.gram = FrameGram(frame_id, det_idx, tracks[owner], dist)
        return dist, owner


def _slice_gram(
    gram: FrameGram, tracks: np.ndarray, det_idx: np.ndarray, t: Tracks
) -> tuple[np.ndarray, np.ndarray] | None:
    """The cached distances restricted to `det_idx` and the prototypes of `tracks`, with each
    entry's owner; None unless all of these are in the cache (the caller then recomputes)."""
    if len(gram.det_idx) == 0:
        return None
    qpos = np.minimum(np.searchsorted(gram.det_idx, det_idx), len(gram.det_idx) - 1)
    position = np.full(len(t), -1)
    position[tracks] = np.arange(len(tracks))
    epos = (position[gram.rows] >= 0).nonzero()[0]
    owner = position[gram.rows[epos]]
    banked = np.count_nonzero(t.n_features[tracks])
    if not np.array_equal(gram.det_idx[qpos], det_idx) or len(np.unique(owner)) < banked:
        return None
    keep = np.concatenate([qpos, len(gram.det_idx) + epos])
    return gram.dist[np.ix_(keep, keep)], owner
