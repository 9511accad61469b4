"""CropTrack.update(): Algorithm 1 of the paper, top to bottom.

Every preset of the ablation ladder (bytetrack -> reid -> reranking -> greedy -> croptrack) is
this one class with different `TrackerConfig` switches.
"""

from __future__ import annotations

import contextlib
import logging

import numpy as np
from threadpoolctl import ThreadpoolController

from croptrack import kalman
from croptrack.appearance import Embedder
from croptrack.association import (
    Matches,
    coverage,
    diou_distance,
    fuse_costs,
    fuse_score,
    greedy_match,
    iou_distance,
    linear_assignment,
    within_gate,
)
from croptrack.cmc import as_homography, get_camera_motion
from croptrack.config import TrackerConfig
from croptrack.errors import ConfigError
from croptrack.io.mot import MAX_COORD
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
        self.flow = None
        if self.config.track_flow:
            from croptrack.cmc.flow import DenseFlow  # OpenCV: only when asked for

            self.flow = DenseFlow()
        # Velocities kept per track for the occlusion roll-back (none when occlusion is off).
        occlusion = self.config.occlusion_cover < 1.0
        self._history = self.config.occlusion_rollback if occlusion else 0
        self.reset()

    def reset(self) -> None:
        """Forget all tracks; ids start again from 1."""
        self.tracks = Tracks.empty(len(self._alphas), history=self._history)
        self.frame_id = 0
        self._next_id = 1
        cfg = self.config
        self.noise = kalman.NoiseScale(
            cfg.noise_adaptation, cfg.noise_scale_min, cfg.noise_scale_max
        )
        self._said_motion_only = False
        self._said_no_frames = False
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
        if self.flow is not None:
            self.flow.reset()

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
        self._predict(frame)
        self._compensate(dets, frame, warp)
        t = self.tracks
        t.det_index[:] = -1
        if cfg.unconfirmed_first:  # roboflow: new tracks compete with the others from the start
            pool, unconfirmed = np.arange(len(t)), np.empty(0, np.intp)
        else:  # ByteTrack: they only get the high detections the other steps left
            pool, unconfirmed = t.activated.nonzero()[0], (~t.activated).nonzero()[0]

        # IoU distance of every predicted track box to every detection, sliced by each step.
        self._iou = iou_distance(
            _grow(kalman.xyah_to_xyxy(t.mean), cfg.iou_buffer), _grow(dets[:, :4], cfg.iou_buffer)
        )
        if cfg.class_aware:
            self._iou[t.cls[:, None] != dets[None, :, 5]] = np.inf
        free_t = np.ones(len(t), bool)
        free_d = np.ones(len(dets), bool)

        # Line 14: first association, one-to-many candidates + greedy appearance resolution.
        t_match, d_match = self._first_association(pool, d_high, dets, feats)
        free_t[t_match], free_d[d_match] = False, False
        d_remain, t_remain = d_high[free_d[d_high]], pool[free_t[pool]]

        # Line 17: second association, fused appearance + motion cost, Hungarian.
        t_rematch, d_rematch = self._second_association(t_remain, d_remain, dets, feats)
        free_t[t_rematch], free_d[d_rematch] = False, False
        d_remain, t_re_remain = d_remain[free_d[d_remain]], t_remain[free_t[t_remain]]

        # Line 20: third association, remaining tracked (not lost) tracks vs D_low, IoU only.
        if not cfg.third_on_lost:
            t_re_remain = t_re_remain[t.state[t_re_remain] == TRACKED]
        t_low, d_low_match = self._iou_association(t_re_remain, d_low, dets, cfg.third_thresh)
        free_t[t_low], free_d[d_low_match] = False, False

        # Loose pass (not in the paper): tracks still unmatched take the high boxes left at the
        # looser gate a low frame rate needs. It comes after the low-score step so that a
        # neighbour's poorly overlapping confident box cannot take a track from its own weak one.
        d_remain = d_remain[free_d[d_remain]]
        t_loose, d_loose = self._iou_association(
            pool[free_t[pool]], d_remain, dets, cfg.loose_thresh
        )
        free_t[t_loose], free_d[d_loose] = False, False

        # ByteTrack: unconfirmed tracks get one chance at the high detections still unmatched.
        t_unc, d_unc = self._iou_association(
            unconfirmed, d_remain, dets, cfg.unconfirmed_thresh, cfg.fuse_score_first
        )
        free_t[t_unc], free_d[d_unc] = False, False
        d_remain = d_remain[free_d[d_remain]]

        # PineSORT's last stage: whatever is left, high and low, by DIoU (off by default).
        t_left, d_left = self._leftover_association(free_t, free_d, d_remain, d_low, dets)
        free_d[d_left] = False

        # Track management: update matched tracks (NSA Kalman filter, appearance prototypes).
        matched_t = np.concatenate([t_match, t_rematch, t_low, t_loose, t_unc, t_left])
        matched_d = np.concatenate([d_match, d_rematch, d_low_match, d_loose, d_unc, d_left])
        self._update_matched(
            matched_t, matched_d, dets, feats, is_high=scores > cfg.track_high_thresh
        )

        # Lines 22-23: unmatched tracks go lost; unconfirmed ones and expired lost ones are removed.
        unmatched = np.ones(len(t), bool)
        unmatched[matched_t] = False
        self._miss(unmatched, matched_t)
        self._bound_unmatched(unmatched)

        # Lines 25-27: initialise new tracks from the remaining high-score detections (and, with
        # the leftover stage, the low ones it left), unless they sit on an alive track.
        left = d_remain if cfg.leftover_thresh == 0.0 else np.concatenate([d_remain, d_low])
        left = left[free_d[left]]
        d_new = self._not_on_tracks(left[scores[left] >= cfg.new_track_thresh], dets)
        self._start_tracks(d_new, dets, feats)
        self._remove_duplicates()
        alive = self.tracks.state != REMOVED
        if not alive.all():
            self.tracks = self.tracks.take(alive)
        return self._output()

    # ------------------------------------------------------------------ associations
    def _first_association(
        self, tracks: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, feats: np.ndarray | None
    ) -> Matches:
        cfg = self.config
        motion = self._motion_cost(tracks, det_idx)
        if cfg.unconfirmed_margin:  # a new track must overlap clearly better to take a box
            motion = motion + cfg.unconfirmed_margin * ~self.tracks.activated[tracks, None]
        if cfg.first_association == "iou":
            if cfg.fuse_score_first:
                motion = fuse_score(motion, dets[det_idx, 4])
            return _lift(linear_assignment(motion, cfg.first_iou_thresh), tracks, det_idx)
        # One-to-many candidates: every pair under the IoU gate (and eq. 5's spatial gate);
        # their cost is fused with the re-ranked appearance distance.
        candidates = (motion < cfg.first_iou_thresh) & self._near(
            tracks, det_idx, dets, cfg.delta_first
        )
        candidates = _cap_candidates(candidates, motion)
        appearance = self._appearance_cost(tracks, det_idx, feats, candidates)
        cost = fuse_costs(appearance, motion, cfg.appearance_weight)
        valid = candidates & np.isfinite(cost)
        if cfg.first_association == "greedy":
            matches = greedy_match(cost, valid)
        else:
            matches = linear_assignment(np.where(valid, cost, np.inf), 1.0)
        return _lift(matches, tracks, det_idx)

    def _second_association(
        self, tracks: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, feats: np.ndarray | None
    ) -> Matches:
        cfg = self.config
        if cfg.appearance_metric == "none" or len(tracks) == 0 or len(det_idx) == 0:
            return _lift(_no_matches(), tracks, det_idx)
        # Pairs may match only inside the spatial gate and, by default, where the Kalman filter
        # can have taken the object (look-alikes elsewhere must not re-identify a lost track).
        allowed = self._near(tracks, det_idx, dets, cfg.delta_second)
        if cfg.second_gate == "mahalanobis":
            t = self.tracks
            d2 = kalman.gating_distance(
                t.mean[tracks], t.cov[tracks], kalman.xyxy_to_xyah(dets[det_idx, :4])
            )
            allowed &= d2 <= kalman.CHI2_95_4DOF
        if not allowed.any():
            return _lift(_no_matches(), tracks, det_idx)
        motion = self._motion_cost(tracks, det_idx)
        allowed = _cap_candidates(allowed, motion)
        appearance = self._appearance_cost(tracks, det_idx, feats, allowed)
        appearance[~allowed] = np.inf
        if cfg.fuse_score_second:
            appearance = fuse_score(appearance, dets[det_idx, 4])
        cost = fuse_costs(appearance, motion, cfg.appearance_weight)
        return _lift(linear_assignment(cost, cfg.second_thresh), tracks, det_idx)

    def _iou_association(
        self,
        tracks: np.ndarray,
        det_idx: np.ndarray,
        dets: np.ndarray,
        thresh: float,
        with_score: bool = False,
    ) -> Matches:
        cost = self._motion_cost(tracks, det_idx)
        if with_score:
            cost = fuse_score(cost, dets[det_idx, 4])
        return _lift(linear_assignment(cost, thresh), tracks, det_idx)

    def _leftover_association(
        self,
        free_t: np.ndarray,
        free_d: np.ndarray,
        d_high: np.ndarray,
        d_low: np.ndarray,
        dets: np.ndarray,
    ) -> Matches:
        """Every track and every detection (high or low) no step matched, by DIoU distance."""
        cfg = self.config
        tracks = free_t.nonzero()[0]
        det_idx = np.concatenate([d_high, d_low[free_d[d_low]]])
        if cfg.leftover_thresh == 0.0 or len(tracks) == 0 or len(det_idx) == 0:
            return _no_matches()
        cost = diou_distance(kalman.xyah_to_xyxy(self.tracks.mean[tracks]), dets[det_idx, :4])
        if cfg.class_aware:
            cost[self.tracks.cls[tracks, None] != dets[None, det_idx, 5]] = np.inf
        return _lift(linear_assignment(cost, cfg.leftover_thresh), tracks, det_idx)

    def _motion_cost(self, tracks: np.ndarray, det_idx: np.ndarray) -> np.ndarray:
        """IoU distance of predicted track boxes to detections (other classes gated out)."""
        return self._iou.take(tracks, axis=0).take(det_idx, axis=1)  # np.ix_ costs more

    def _appearance_cost(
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
            out[:, known] = self._appearance_cost(tracks, det_idx[known], feats, pairs[:, known])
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

    def _near(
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
    def _predict(self, frame: np.ndarray | None) -> None:
        t = self.tracks
        shifts = self._flow_shifts(frame)  # before any track moves: flow starts at their boxes
        if len(t) == 0:
            return
        mean = t.mean.copy()
        lost = t.state != TRACKED
        mean[lost, 7] = 0.0  # ByteTrack: a lost track's height stops changing
        if self.config.motion_model == "position":
            mean[:, 4:] = 0.0  # AgriSORT: crops stand still, only the camera moves them
        elif self.config.lost_motion == "static":
            mean[lost, 4:] = 0.0  # crops stand still; the camera's motion is the warp's
        elif self.config.lost_motion == "neighbours" and lost.any():
            mean[lost, 4:6] = _neighbour_velocity(mean, lost, ~lost)
        if shifts is not None:
            mean[:, 4:6] = 0.0  # NTrack: the flow, not the track's velocity, moves its centre
        t.mean, t.cov = kalman.multi_predict(
            mean, t.cov, self.config.aspect_noise, self.noise.scale
        )
        if shifts is not None:
            t.mean[:, :2] += shifts

    def _flow_shifts(self, frame: np.ndarray | None) -> np.ndarray | None:
        """Each track's displacement by the dense optical flow in its box, or None (no flow
        asked for, or no frame: the track's own velocity then moves it, said once)."""
        if self.flow is None:
            return None
        if frame is None:
            if not self._said_no_frames:
                log.info("CropTrack: track_flow needs frames and got none: motion only")
                self._said_no_frames = True
            return None
        return self.flow.shifts(frame, kalman.xyah_to_xyxy(self.tracks.mean))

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
            t.mean, t.cov = kalman.warp(t.mean, t.cov, warp)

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
        measurement = kalman.xyxy_to_xyah(dets[det_idx, :4])
        mean, cov = t.mean[tracks], t.cov[tracks]
        if self.noise.rate:  # the process noise follows consecutive innovations' correlation
            innovation = kalman.normalised_innovation(mean, cov, measurement)
            consecutive = t.last_frame[tracks] == self.frame_id - 1  # (a new track's row: nan)
            self.noise.observe(t.innovation[tracks[consecutive]], innovation[consecutive])
            t.innovation[tracks] = innovation
        t.mean[tracks], t.cov[tracks] = kalman.multi_update(
            mean, cov, measurement, dets[det_idx, 4], cfg.nsa
        )
        revived = (t.state[tracks] == LOST) & t.activated[tracks]
        t.length[tracks] = np.where(revived, 0, t.length[tracks] + 1)
        t.state[tracks] = TRACKED
        # matches so far: the birth and `length` more (a revived track was confirmed long ago)
        t.activated[tracks] |= t.length[tracks] + 1 >= cfg.min_hits
        t.last_frame[tracks] = self.frame_id
        t.misses[tracks] = 0
        t.occluded_at[tracks] = 0
        if self._history:
            t.velocities[tracks] = np.roll(t.velocities[tracks], -1, axis=1)
            t.velocities[tracks, -1] = t.mean[tracks, 4:]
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

    def _miss(self, unmatched: np.ndarray, matched: np.ndarray) -> None:
        """Unmatched tracks go lost (after `miss_grace` frames, or while occluded after
        `occlusion_frames`), unconfirmed ones are removed (or wait as lost for
        `unconfirmed_buffer` frames), and lost ones expire after the track buffer (unless
        recently occluded)."""
        cfg = self.config
        t = self.tracks
        going = unmatched & (t.state == TRACKED) & t.activated
        t.misses[unmatched] += 1
        if cfg.occlusion_cover < 1.0:
            self._occlude((going & (t.occluded_at == 0)).nonzero()[0], matched)
        stay = t.misses <= cfg.frames(cfg.miss_grace)
        occluded = t.occluded_at > 0
        stay |= occluded & (self.frame_id - t.occluded_at < cfg.frames(cfg.occlusion_frames))
        t.state[going & ~stay] = LOST
        if cfg.unconfirmed_buffer:
            t.state[unmatched & ~t.activated & (t.state == TRACKED)] = LOST
        else:
            t.state[unmatched & ~t.activated] = REMOVED
        waited = self.frame_id - t.last_frame
        expired = (t.state == LOST) & (waited > cfg.max_time_lost)
        if cfg.unconfirmed_buffer:
            expired |= (t.state == LOST) & ~t.activated & (waited > cfg.unconfirmed_wait)
        if cfg.occlusion_cover < 1.0:
            recent = t.last_occluded > 0
            recent &= self.frame_id - t.last_occluded <= cfg.frames(cfg.occlusion_window)
            expired &= ~recent
        t.state[expired] = REMOVED

    def _bound_unmatched(self, unmatched: np.ndarray) -> None:
        """At most `max_detections` tracks wait unmatched (coasting or lost); beyond, the
        longest unmatched are removed (said once). Births of hundreds of boxes a frame would
        otherwise grow the lost pool to births x `track_buffer`, and every cost matrix with it."""
        t = self.tracks
        waiting = (unmatched & (t.state != REMOVED)).nonzero()[0]
        cap = self.config.max_detections
        if len(waiting) <= cap:
            return
        recent_first = np.argsort(-t.last_frame[waiting], kind="stable")
        t.state[waiting[recent_first[cap:]]] = REMOVED
        self._warn_once(
            "lost",
            f"{len(waiting)} tracks unmatched at frame {self.frame_id}: kept the "
            f"max_detections={cap} most recently matched",
        )

    def _warn_once(self, key: str, message: str) -> None:
        """A one-line warning the first time `key` happens in a run (not once a frame)."""
        if key not in self._said:
            self._said.add(key)
            log.warning("CropTrack: %s (said once a run)", message)

    def _occlude(self, candidates: np.ndarray, matched: np.ndarray) -> None:
        """FastTracker: an unmatched track whose predicted box is mostly covered by a track
        matched this frame is occluded: its velocity goes back to that of `occlusion_rollback`
        updates ago (before the occluder pulled at it), is damped, and its box is enlarged once,
        so that it coasts to where the object will reappear and still overlaps it there."""
        cfg = self.config
        t = self.tracks
        occluders = matched[t.activated[matched] & (t.occluded_at[matched] == 0)]
        if len(candidates) == 0 or len(occluders) == 0:
            return
        boxes = kalman.xyah_to_xyxy
        cover = coverage(boxes(t.mean[candidates]), boxes(t.mean[occluders])).max(axis=1)
        hidden = candidates[cover > cfg.occlusion_cover]
        if len(hidden) == 0:
            return
        t.occluded_at[hidden] = t.last_occluded[hidden] = self.frame_id
        if self._history:
            old = hidden[t.length[hidden] >= self._history]  # enough updates to roll back
            t.mean[old, 4:] = t.velocities[old, 0]
        t.mean[hidden, 4:] *= cfg.occlusion_damping
        t.mean[hidden, 3] *= cfg.occlusion_enlarge

    def _not_on_tracks(self, det_idx: np.ndarray, dets: np.ndarray) -> np.ndarray:
        """The detections whose overlap with every alive track is at most `birth_overlap`."""
        cfg = self.config
        t = self.tracks
        alive = t.state != REMOVED
        if cfg.birth_overlap >= 1.0 or len(det_idx) == 0 or not alive.any():
            return det_idx
        distance = diou_distance if cfg.birth_overlap_metric == "diou" else iou_distance
        overlap = 1.0 - distance(dets[det_idx, :4], kalman.xyah_to_xyxy(t.mean[alive]))
        return det_idx[overlap.max(axis=1) <= cfg.birth_overlap]

    def _remove_duplicates(self) -> None:
        """ByteTrack: a tracked and a lost track on the same box; keep the older one."""
        t = self.tracks
        tracked = (t.state == TRACKED).nonzero()[0]
        lost = (t.state == LOST).nonzero()[0]
        if len(tracked) == 0 or len(lost) == 0:
            return
        boxes = kalman.xyah_to_xyxy(t.mean)
        p, q = np.nonzero(iou_distance(boxes[tracked], boxes[lost]) < self.config.duplicate_iou)
        p, q = tracked[p], lost[q]
        age = self.frame_id - t.start_frame
        t.state[q[age[p] > age[q]]] = REMOVED
        t.state[p[age[p] <= age[q]]] = REMOVED

    def _start_tracks(
        self, det_idx: np.ndarray, dets: np.ndarray, feats: np.ndarray | None
    ) -> None:
        n = len(det_idx)
        if n == 0:
            return
        mean, cov = kalman.initiate(kalman.xyxy_to_xyah(dets[det_idx, :4]))
        new = Tracks.empty(len(self._alphas), self.tracks.banks.shape[2], self._history)
        new.ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        new.state = np.full(n, TRACKED, np.int8)
        new.activated = np.full(n, self.frame_id == 1 or self.config.min_hits <= 1)
        new.mean, new.cov = mean, cov
        new.box = dets[det_idx, :4].copy()
        new.score = dets[det_idx, 4].copy()
        new.cls = dets[det_idx, 5].copy()
        new.det_index = det_idx.astype(np.int64)
        new.start_frame = np.full(n, self.frame_id, np.int64)
        new.last_frame = np.full(n, self.frame_id, np.int64)
        new.length = np.zeros(n, np.int64)
        new.n_features = np.zeros(n, np.int64)
        new.misses = np.zeros(n, np.int64)
        new.occluded_at = np.zeros(n, np.int64)
        new.last_occluded = np.zeros(n, np.int64)
        new.velocities = np.zeros((n, self._history, 4))
        new.innovation = np.full((n, 2), np.nan)
        new.banks = np.zeros((n, len(self._alphas), new.banks.shape[2]), np.float32)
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


def _neighbour_velocity(
    mean: np.ndarray, lost: np.ndarray, tracked: np.ndarray, k: int = 5
) -> np.ndarray:
    """NTrack's idea: a lost track moves as its matched neighbours do (the median velocity of
    its k nearest tracked tracks), not by its own velocity from before it was lost."""
    if not tracked.any():
        return mean[lost, 4:6]
    d2 = np.sum((mean[lost, None, :2] - mean[None, tracked, :2]) ** 2, axis=2)
    k = min(k, d2.shape[1])
    nearest = np.argpartition(d2, k - 1, axis=1)[:, :k]
    return np.median(mean[tracked, 4:6][nearest], axis=1)


CANDIDATES_PER_DETECTION = 16


def _cap_candidates(pairs: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """`pairs` (tracks, dets) with each detection keeping its 16 closest tracks by motion cost.

    Real frames never come near the bound (a box overlaps a handful of predictions); it is what
    keeps a degenerate frame (hundreds of boxes on one spot) from making re-ranking and greedy
    resolution score every track against every box. Ties go to the tracks that follow the
    detection's own position in order, so that identical boxes keep spread-out, not identical,
    candidate lists (otherwise they all compete for the same 16 tracks).
    """
    cap = CANDIDATES_PER_DETECTION
    over = (np.count_nonzero(pairs, axis=0) > cap).nonzero()[0]
    if len(over) == 0:
        return pairs
    sub = np.where(pairs[:, over], motion[:, over], np.inf)
    n_tracks = len(pairs)
    spread = (np.arange(n_tracks)[:, None] - over[None, :]) % n_tracks
    keep = np.lexsort((spread.T, sub.T), axis=-1)[:, :cap]  # (len(over), cap)
    capped = np.zeros(sub.shape, bool)
    np.put_along_axis(capped, keep.T, True, axis=0)
    pairs = pairs.copy()
    pairs[:, over] &= capped
    return pairs


def _no_matches() -> Matches:
    return np.empty(0, np.intp), np.empty(0, np.intp)


def _lift(matches: Matches, tracks: np.ndarray, det_idx: np.ndarray) -> Matches:
    """Map matches from positions in the sub-matrices back to track rows and detection rows."""
    r, c = matches
    return tracks[r], det_idx[c]
