"""CropTrack.update(): Algorithm 1 of the paper, top to bottom.

The engine over named parts, each chosen by the configuration: the motion model
(croptrack.motion), the association stages (croptrack.stages), the track life and its optional
occlusion restoration (croptrack.lifecycle, croptrack.occlusion). This module keeps what the
parts share a frame: the checked inputs, the IoU and appearance costs, and the outputs.
"""

from __future__ import annotations

import contextlib
import logging

import numpy as np
from threadpoolctl import ThreadpoolController

from croptrack import kalman
from croptrack.appearance import Embedder
from croptrack.association import (
    iou_distance,
    within_gate,
)
from croptrack.cmc import as_homography, get_camera_motion
from croptrack.config import TrackerConfig
from croptrack.errors import ConfigError
from croptrack.io.mot import MAX_COORD
from croptrack.lifecycle import TrackLifecycle
from croptrack.motion import build_motion_model
from croptrack.prototypes import (
    gallery,
    min_over_prototypes,
    nearest_prototype,
    new_banks,
    prototype_slots,
    unit_features,
    update_banks,
)
from croptrack.reranking import original_distance, rerank
from croptrack.stages import Frame, associate, stages_for
from croptrack.track import Tracks, TrackState

log = logging.getLogger(__name__)

# Re-ranking's (n, n) matrices over a frame's detections and prototypes: a real frame has a few
# hundred samples (TexCot22: about 25 boxes and 50 tracks of 3 prototypes); at 2048 re-ranking
# peaks at 63 MB (tracemalloc, 1000 boxes and 1048 prototypes).
RERANK_MAX_SAMPLES = 2048

# Plain ints: comparing int8 arrays with IntEnum members is slow on the hot path.
TRACKED, LOST, REMOVED = int(TrackState.TRACKED), int(TrackState.LOST), int(TrackState.REMOVED)


class CropTrack:
    """Multiple-object tracker with re-identification for self-similar crops.

    `update(dets, features=None, frame=None)` takes one frame's detections, (N, 5) or (N, 6)
    x1, y1, x2, y2, score[, cls], and returns the confirmed tracks of that frame as (M, 8)
    x1, y1, x2, y2, id, score, cls, det_index (det_index = the input row that updated the track).
    Features (N, D), one per detection row, drive the appearance steps; without them (and without
    an embedder and a frame) every appearance step falls back to IoU. Work is bounded whatever
    the input: at most `max_detections` rows a frame are tracked (the highest scores).
    """

    def __init__(
        self,
        config: TrackerConfig | None = None,
        embedder: Embedder | None = None,
        blas_threads: int | None = 1,
    ):
        self.config = config if config is not None else TrackerConfig()
        self.embedder = embedder
        # Re-ranking's matrices are a few hundred rows: multi-threaded BLAS spends more on
        # synchronising threads than it saves (1.7 vs 2.1 ms/frame measured on TexCot22), and
        # batch runs put one tracker on each core anyway. None leaves BLAS as it is.
        self._blas = ThreadpoolController() if blas_threads is not None else None
        self._blas_threads = blas_threads
        self._alphas = np.asarray(self.config.alphas, dtype=np.float32)
        self.camera = get_camera_motion(self.config.camera_motion, self.config.frame_rate)
        self.motion = build_motion_model(self.config)
        self.life = TrackLifecycle(self.config)
        self.stages = stages_for(self.config)
        self._births_from_low = any(stage.births_from_low for stage in self.stages)
        self.reset()

    def reset(self) -> None:
        """Forget all tracks; ids start again from 1."""
        self.tracks = Tracks.empty(len(self._alphas), history=self.life.history)
        self.frame_id = 0
        self._next_id = 1
        self._said_motion_only = False
        self._said: set[str] = set()  # the warnings given once a run (`_warn_once`)
        self._kept: np.ndarray | None = None  # input rows of this frame's dets, None: all
        self._frame_gram: _FrameGram | None = None  # this frame's re-ranking distances
        # Per-frame state, set again by every update: the IoU distance of each predicted track
        # box to each detection, and which detections carry a feature (not an all-zero row).
        self._iou = np.empty((0, 0))
        self._has_feature = np.empty(0, bool)
        self.last_warp: np.ndarray | None = None  # the camera motion applied this frame
        if self.camera is not None:
            self.camera.reset()
        self.motion.reset()

    @property
    def backfill_window(self) -> int:
        """Frames a run that writes files holds each frame back, to show the tracks confirmed
        meanwhile from their first match (`tentative` rows; croptrack.backfill); 0: none."""
        return self.config.confirm_window if self.config.backfill else 0

    @property
    def tentative(self) -> np.ndarray:
        """The last frame's rows, as `update` returns them, of the tracks matched but not yet
        confirmed (`min_hits`): what a run that writes files shows once they are
        (croptrack.backfill). Computed when asked, so `update` alone pays nothing for it."""
        t = self.tracks
        waiting = (t.state == TRACKED) & ~t.activated & (t.last_frame == self.frame_id)
        return self._rows(waiting.nonzero()[0])

    @property
    def frame_embedder(self) -> Embedder | None:
        """The embedder `update` runs on a frame's boxes given no features (None: none, or
        appearance off): the frame loop may run it ahead, on a thread (croptrack.loop)."""
        return self.embedder if self.config.appearance_metric != "none" else None

    # ------------------------------------------------------------------ Algorithm 1
    def update(
        self,
        dets: np.ndarray,
        features: np.ndarray | None = None,
        frame: np.ndarray | None = None,
        warp: np.ndarray | None = None,
    ) -> np.ndarray:
        """Track one frame (Algorithm 1, one iteration of the outer loop).

        `warp` (2 x 3 affine or 3 x 3 homography, previous frame's pixels to this frame's) is the
        camera's motion when the caller knows it (odometry); otherwise the configured
        `camera_motion` estimator supplies it from `frame` or from the detections. One that no
        camera makes between two frames (cmc.as_homography) is a ConfigError.
        """
        if warp is not None:
            warp = as_homography(warp)
        cfg = self.config
        dets, feats = self._check_inputs(dets, features, frame)
        self.frame_id += 1
        scores = dets[:, 4]

        # Lines 3-10: split by the score threshold tau (below the floor: dropped, as ByteTrack).
        d_high = (scores > cfg.track_high_thresh).nonzero()[0]
        d_low = ((scores > cfg.track_low_thresh) & (scores <= cfg.track_high_thresh)).nonzero()[0]

        # Lines 11-13: predict new locations of all tracks, tracked and lost, then move the
        # predictions by the camera's motion (CMC; not in the paper, see cmc/).
        self.motion.predict(self.tracks, frame)
        self._compensate(dets, frame, warp)
        t = self.tracks
        t.det_index[:] = -1
        pool, unconfirmed = self.life.pools(t)
        self._iou = self._predicted_iou(dets)

        # Lines 14-20 and the trackers' additions: each stage matches among what is left.
        free_t, free_d = np.ones(len(t), bool), np.ones(len(dets), bool)
        state = Frame(t, dets, feats, d_high, d_low, pool, unconfirmed, free_t, free_d, self)
        matched_t, matched_d = associate(self.stages, state)
        # Track management: update matched tracks (motion model, appearance prototypes).
        self._update_matched(
            matched_t, matched_d, dets, feats, is_high=scores > cfg.track_high_thresh
        )

        # Lines 22-23: unmatched tracks go lost; unconfirmed ones and expired lost ones are removed.
        unmatched = np.ones(len(t), bool)
        unmatched[matched_t] = False
        self.life.missed(t, unmatched, matched_t, self.frame_id)
        self._bound_unmatched(unmatched)

        # Lines 25-27: initialise new tracks from the remaining high-score detections (and, with
        # the leftover stage, the low ones it left), unless they sit on an alive track.
        left = state.free_high()
        if self._births_from_low:
            left = np.concatenate([left, state.free_low()])
        self._start_tracks(self.life.births(t, left, dets), dets, feats)
        self.life.remove_duplicates(self.tracks, self.frame_id)
        alive = self.tracks.state != REMOVED
        if not alive.all():
            self.tracks = self.tracks.take(alive)
        return self._output()

    # ------------------------------------------------------------------ costs (stages.Costs)
    def _predicted_iou(self, dets: np.ndarray) -> np.ndarray:
        """IoU distance of every predicted track box to every detection (other classes gated
        out), computed once a frame and sliced by each stage (`motion_cost`)."""
        cfg = self.config
        t = self.tracks
        iou = iou_distance(
            _grow(kalman.xyah_to_xyxy(t.mean), cfg.iou_buffer), _grow(dets[:, :4], cfg.iou_buffer)
        )
        if cfg.class_aware:
            iou[t.cls[:, None] != dets[None, :, 5]] = np.inf
        return iou

    def motion_cost(self, tracks: np.ndarray, det_idx: np.ndarray) -> np.ndarray:
        """IoU distance of predicted track boxes to detections (other classes gated out)."""
        return self._iou.take(tracks, axis=0).take(det_idx, axis=1)  # np.ix_ costs more

    def appearance_cost(
        self,
        tracks: np.ndarray,
        det_idx: np.ndarray,
        feats: np.ndarray | None,
        pairs: np.ndarray,
    ) -> np.ndarray:
        """(tracks, dets) appearance distance for the `pairs` that can match; nan elsewhere.

        Nan also marks a pair whose appearance is unknown or uninformative: its cosine distance is
        over `appearance_gate`, so unrelated features (a weak or random embedder) leave the
        decision to motion. Re-ranking runs on all detections and tracks of this association step
        (its neighbourhoods need them) but scores only the requested pairs.
        """
        cfg = self.config
        out = np.full((len(tracks), len(det_idx)), np.nan)
        if feats is None or not pairs.any():
            return out
        known = self._has_feature[det_idx]
        if not known.all():  # all-zero rows (e.g. boxes outside the frame) carry no appearance
            out[:, known] = self.appearance_cost(tracks, det_idx[known], feats, pairs[:, known])
            return out
        t = self.tracks
        ti, di = np.nonzero(pairs)
        cosine = nearest_prototype(t.banks, t.n_features, tracks[ti], feats[det_idx[di]])
        informative = cosine <= cfg.appearance_gate
        ti, di, cosine = ti[informative], di[informative], cosine[informative]
        if len(ti) == 0:
            return out
        if cfg.appearance_metric == "reranking" and self._rerank_fits(tracks, det_idx):
            wanted = np.zeros((len(det_idx), len(tracks)), bool)
            wanted[di, ti] = True
            with self._blas_limit():
                dist, owner = self._joint_distance(tracks, det_idx, feats)
                rer = rerank(dist, len(det_idx), cfg.k1, cfg.k2, cfg.lambda_r, wanted[:, owner])
            slots = prototype_slots(owner, len(tracks), len(self._alphas))
            out[ti, di] = min_over_prototypes(rer, slots)[ti, di]
        else:
            out[ti, di] = cosine
        return out

    def _rerank_fits(self, tracks: np.ndarray, det_idx: np.ndarray) -> bool:
        """Whether re-ranking's joint set (the detections and the tracks' prototypes) is at most
        RERANK_MAX_SAMPLES: its matrices are that set squared, so a degenerate frame (thousands
        of boxes and tracks) takes the cosine distance instead, said once."""
        n = len(det_idx) + np.count_nonzero(self.tracks.n_features[tracks]) * len(self._alphas)
        if n <= RERANK_MAX_SAMPLES:
            return True
        self._warn_once(
            "rerank",
            f"re-ranking {n} samples at frame {self.frame_id} would build {n} x {n} matrices: "
            "used the cosine distance instead",
        )
        return False

    def _blas_limit(self) -> contextlib.AbstractContextManager:
        """BLAS limited to `blas_threads` around re-ranking's matrix products (the only ones
        big enough to thread); entering the limit costs more than any smaller step."""
        if self._blas is None:
            return contextlib.nullcontext()
        return self._blas.limit(limits=self._blas_threads, user_api="blas")

    def near(
        self, tracks: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, delta: float
    ) -> np.ndarray:
        """Paper eq. 5's spatial gate: detection centre within delta px of the predicted centre."""
        centres = (dets[det_idx, :2] + dets[det_idx, 2:4]) / 2.0
        return within_gate(self.tracks.mean[tracks, :2], centres, delta)

    def _joint_distance(
        self, tracks: np.ndarray, det_idx: np.ndarray, feats: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Original distances over [detections; prototypes of `tracks`] and each entry's owner.

        Re-ranking needs them in the first association and again, on what it left, in the
        second: the frame's first call computes the Gram matrix, a call on subsets of its
        detections and tracks slices it instead of recomputing.
        """
        t = self.tracks
        cache = self._frame_gram
        if cache is not None and cache[0] == self.frame_id:
            sliced = _slice_gram(cache, tracks, det_idx, t)
            if sliced is not None:
                return sliced
        owner, protos = gallery(
            t.n_features[tracks], len(self._alphas), self.config.distinct_prototypes
        )
        p, dim = t.banks.shape[1:]
        joint = np.empty((len(det_idx) + len(owner), dim), np.float32)
        # mode="clip": the indices are valid, and take(out=) with mode="raise" copies via a buffer
        np.take(feats, det_idx, axis=0, out=joint[: len(det_idx)], mode="clip")
        flat = t.banks.reshape(-1, dim)  # a view: prototype slot r of track i is row i*P + r
        np.take(flat, tracks[owner] * p + protos, axis=0, out=joint[len(det_idx) :], mode="clip")
        dist = original_distance(joint, joint)
        self._frame_gram = (self.frame_id, det_idx, tracks[owner], dist)
        return dist, owner

    # ------------------------------------------------------------------ track management
    def _compensate(
        self, dets: np.ndarray, frame: np.ndarray | None, warp: np.ndarray | None
    ) -> None:
        """Apply the camera's motion (given, or estimated) to every track's prediction."""
        t = self.tracks
        if warp is None and self.camera is not None:
            valid = dets[:, 4] > self.config.track_low_thresh
            tracked = t.state == TRACKED
            warp = self.camera.estimate(frame, dets[valid], kalman.xyah_to_xyxy(t.mean[tracked]))
            warp = self._possible(warp)
        self.last_warp = warp
        if warp is not None and len(t):
            t.mean, t.cov = self.motion.warp(t.mean, t.cov, warp)

    def _possible(self, warp: np.ndarray | None) -> np.ndarray | None:
        """An estimator's warp, or None (this frame not compensated, said once) where it is
        one no camera makes (`as_homography`): a plug-in's, or a degenerate fit's."""
        if warp is None:
            return None
        try:
            return as_homography(warp)
        except ConfigError as exc:
            self._warn_once(
                "warp",
                f"camera motion {self.config.camera_motion!r} estimated an impossible warp "
                f"at frame {self.frame_id} ({exc}); such frames are not compensated",
            )
            return None

    def _update_matched(
        self,
        tracks: np.ndarray,
        det_idx: np.ndarray,
        dets: np.ndarray,
        feats: np.ndarray | None,
        is_high: np.ndarray,
    ) -> None:
        cfg = self.config
        t = self.tracks
        if len(tracks) == 0:
            return
        self.motion.update(t, tracks, dets[det_idx, :4], dets[det_idx, 4], self.frame_id)
        self.life.matched(t, tracks, self.frame_id)
        t.box[tracks] = dets[det_idx, :4]
        t.score[tracks] = dets[det_idx, 4]
        t.cls[tracks] = dets[det_idx, 5]
        t.det_index[tracks] = det_idx
        if feats is None:
            return
        use = is_high[det_idx] | cfg.update_bank_on_low
        use &= self._has_feature[det_idx]
        tracks, det_idx = tracks[use], det_idx[use]
        fresh = t.n_features[tracks] == 0
        t.banks[tracks[fresh]] = new_banks(feats[det_idx[fresh]], len(self._alphas))
        old, new = tracks[~fresh], det_idx[~fresh]
        t.banks[old] = update_banks(
            t.banks[old], feats[new], self._alphas, cfg.renormalise_prototypes
        )
        t.n_features[tracks] += 1

    def _bound_unmatched(self, unmatched: np.ndarray) -> None:
        """The lifecycle's bound on the tracks waiting unmatched, said once when it removes."""
        waiting = self.life.bound(self.tracks, unmatched)
        if waiting:
            self._warn_once(
                "lost",
                f"{waiting} tracks unmatched at frame {self.frame_id}: kept the "
                f"max_detections={self.config.max_detections} most recently matched",
            )

    def _warn_once(self, key: str, message: str) -> None:
        """A one-line warning the first time `key` happens in a run (not once a frame)."""
        if key not in self._said:
            self._said.add(key)
            log.warning("CropTrack: %s (said once a run)", message)

    def _start_tracks(
        self, det_idx: np.ndarray, dets: np.ndarray, feats: np.ndarray | None
    ) -> None:
        n = len(det_idx)
        if n == 0:
            return
        new = Tracks.born(
            dets[det_idx],
            det_idx,
            *self.motion.initiate(dets[det_idx, :4]),
            first_id=self._next_id,
            frame_id=self.frame_id,
            activated=self.life.confirmed_at_birth(self.frame_id),
            n_prototypes=len(self._alphas),
            dim=self.tracks.banks.shape[2],
            history=self.life.history,
        )
        self._next_id += n
        if feats is not None:
            has = self._has_feature[det_idx]
            new.banks[has] = new_banks(feats[det_idx[has]], len(self._alphas))
            new.n_features[has] = 1
        self.tracks = self.tracks.extend(new)

    def _output(self) -> np.ndarray:
        """The confirmed tracks' rows (the unconfirmed ones: `tentative`)."""
        t = self.tracks
        show = (t.state == TRACKED) & t.activated
        if self.config.output_box == "detection":  # a track coasting unmatched has no detection
            show &= t.last_frame == self.frame_id
        return self._rows(show.nonzero()[0])

    def _rows(self, show: np.ndarray) -> np.ndarray:
        t = self.tracks
        out = np.empty((len(show), 8))
        if self.config.output_box == "kalman":
            out[:, :4] = kalman.xyah_to_xyxy(t.mean[show])
            # The filter keeps sizes positive (kalman.multi_predict); a box that rounding
            # still left empty (a tiny box far from the origin) is the last detection's box.
            empty = ~(np.isfinite(out[:, :4]).all(axis=1) & (out[:, 2:4] > out[:, :2]).all(axis=1))
            if empty.any():
                out[empty, :4] = t.box[show[empty]]
                self._warn_once("box", "a Kalman box came out empty: wrote its detection's box")
        else:
            out[:, :4] = t.box[show]
        out[:, 4], out[:, 5], out[:, 6] = t.ids[show], t.score[show], t.cls[show]
        det_index = t.det_index[show]
        if self._kept is not None:  # rows of the capped frame -> rows of the caller's dets
            det_index = np.where(det_index >= 0, self._kept[det_index], -1)
        out[:, 7] = det_index
        return out

    # ------------------------------------------------------------------ input checks
    def _check_inputs(
        self, dets: np.ndarray, features: np.ndarray | None, frame: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(N, 6) float64 detections, at most `max_detections`, and (N, D) unit float32
        features (or None)."""
        dets = _checked_dets(dets)
        if features is not None:
            features = _checked_features(features, len(dets))
        dets, features = self._cap(dets, features)
        if self.config.appearance_metric == "none":
            return dets, None
        if features is None and frame is not None and self.embedder is not None:
            embedded = self.embedder.embed(frame, dets[:, :4])
            source = f"embedder {type(self.embedder).__name__}'s features"
            features = _checked_features(embedded, len(dets), source)
        if features is None:
            if not self._said_motion_only:
                log.info("CropTrack: no appearance features given, running motion-only (IoU)")
                self._said_motion_only = True
            return dets, None
        if len(features):
            self.tracks.with_feature_dim(features.shape[1])
        feats, self._has_feature = unit_features(features)
        return dets, feats

    def _cap(
        self, dets: np.ndarray, features: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The `max_detections` highest-scoring rows (ties: the first), in input order; their
        input row numbers are kept for det_index. Said once when a dropped row could have been
        tracked (scored above `track_low_thresh`)."""
        cap = self.config.max_detections
        self._kept = None
        if len(dets) <= cap:
            return dets, features
        self._kept = np.sort(np.argsort(-dets[:, 4], kind="stable")[:cap])
        dropped = np.ones(len(dets), bool)
        dropped[self._kept] = False
        if (dets[dropped, 4] > self.config.track_low_thresh).any():
            self._warn_once(
                "cap",
                f"frame {self.frame_id + 1} has {len(dets)} boxes: tracked the "
                f"max_detections={cap} highest-scoring (raise it to track more)",
            )
        return dets[self._kept], features[self._kept] if features is not None else None


def _checked_dets(dets: np.ndarray) -> np.ndarray:
    """`dets` as (N, 6) float64 x1, y1, x2, y2, score, cls (cls 0 when not given); ValueError
    for another shape, a value that is not finite or a coordinate beyond MAX_COORD."""
    dets = np.asarray(dets, dtype=np.float64)
    if dets.size == 0:
        dets = np.empty((0, 6))
    if dets.ndim != 2 or dets.shape[1] not in (5, 6):
        raise ValueError(
            f"dets must be (N, 5) or (N, 6) x1, y1, x2, y2, score[, cls]; got {dets.shape}"
        )
    if dets.shape[1] == 5:
        dets = np.column_stack([dets, np.zeros(len(dets))])
    if not np.isfinite(dets).all():
        bad = int(np.flatnonzero(~np.isfinite(dets).all(axis=1))[0])  # an error: not hot
        raise ValueError(f"dets row {bad} is not finite: {dets[bad].tolist()}")
    if len(dets) and np.abs(dets[:, :4]).max() > MAX_COORD:
        bad = int(np.argmax(np.abs(dets[:, :4]).max(axis=1) > MAX_COORD))
        raise ValueError(
            f"dets row {bad} has a coordinate beyond +-{MAX_COORD} px: {dets[bad, :4].tolist()}"
        )
    degenerate = (dets[:, 2] <= dets[:, 0]) | (dets[:, 3] <= dets[:, 1])
    if degenerate.any():
        # Zero-area boxes cannot be tracked (aspect ratio undefined): give them no score so
        # that the split drops them, keeping row numbers intact for det_index.
        dets = dets.copy()
        dets[degenerate, 4] = -1.0
    return dets


def _checked_features(features: np.ndarray, n: int, what: str = "features") -> np.ndarray:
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
    with np.errstate(over="ignore", invalid="ignore"):
        feats = raw.astype(np.float32, copy=False)
    finite = np.isfinite(feats).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        why = "a value beyond float32's range (3.4e38)" if np.isfinite(raw[row]).all() else ""
        raise ValueError(f"{what} row {row} has {why or 'NaN or inf'} (they must be finite)")
    return feats


_FrameGram = tuple[int, np.ndarray, np.ndarray, np.ndarray]  # frame, dets, entry rows, distances


def _slice_gram(
    cache: _FrameGram, tracks: np.ndarray, det_idx: np.ndarray, t: Tracks
) -> tuple[np.ndarray, np.ndarray] | None:
    """The cached distances restricted to `det_idx` and the prototypes of `tracks`, with each
    entry's owner; None unless all of these are in the cache (the caller then recomputes)."""
    _, all_dets, all_rows, all_dist = cache
    if len(all_dets) == 0:
        return None
    qpos = np.minimum(np.searchsorted(all_dets, det_idx), len(all_dets) - 1)
    position = np.full(len(t), -1)
    position[tracks] = np.arange(len(tracks))
    epos = (position[all_rows] >= 0).nonzero()[0]
    owner = position[all_rows[epos]]
    banked = np.count_nonzero(t.n_features[tracks])
    if not np.array_equal(all_dets[qpos], det_idx) or len(np.unique(owner)) < banked:
        return None
    keep = np.concatenate([qpos, len(all_dets) + epos])
    return all_dist[np.ix_(keep, keep)], owner


def _grow(boxes: np.ndarray, buffer: float) -> np.ndarray:
    """C-BIoU (Yang et al. 2023): boxes enlarged by `buffer` of their width and height per side,
    so that a box that moved further than its own size between frames still overlaps."""
    if buffer == 0.0:
        return boxes
    pad = (boxes[:, 2:4] - boxes[:, :2]) * buffer
    return np.concatenate([boxes[:, :2] - pad, boxes[:, 2:4] + pad], axis=1)
