"""CropTrack.update(): Algorithm 1 of the paper, top to bottom.

The engine over named parts, each chosen by the configuration: the checked inputs
(croptrack.inputs), the camera's motion (croptrack.cmc.compensation), the motion model
(croptrack.motion), the association stages (croptrack.stages) and their appearance cost
(croptrack.appearance_cost), the track life and its optional occlusion restoration
(croptrack.lifecycle, croptrack.occlusion). This module keeps what the parts share a frame:
the tracks, the IoU cost, the appearance banks' updates and the outputs.
"""

from __future__ import annotations

import numpy as np

from croptrack import kalman
from croptrack.appearance import Embedder
from croptrack.appearance_cost import AppearanceCost
from croptrack.association import grow, iou_distance, within_gate
from croptrack.cmc import as_homography
from croptrack.cmc.compensation import CameraCompensation
from croptrack.config import TrackerConfig
from croptrack.crossings import (
    MIN_ROWS,
    CrossingCheck,
    CrossingRepair,
    HeldHistory,
    RefindCheck,
    RefindSplit,
    relabeled,
)
from croptrack.gaps import GapFill
from croptrack.inputs import NO_ROWS, InputCheck
from croptrack.lifecycle import TrackLifecycle
from croptrack.motion import build_motion_model
from croptrack.notices import Notices
from croptrack.prototypes import learn, new_banks
from croptrack.smoothing import NO_STATES, FilterStates, Smoother
from croptrack.stages import Frame, associate, stages_for
from croptrack.tracks import Tracks, TrackState

# Plain ints: comparing int8 arrays with IntEnum members is slow on the hot path.
TRACKED, REMOVED = int(TrackState.TRACKED), int(TrackState.REMOVED)


class CropTrack:
    """Multiple-object tracker with re-identification for self-similar crops.

    `update(dets, features=None, frame=None)` takes one frame's detections, (N, 5) or (N, 6)
    x1, y1, x2, y2, score[, cls], and returns the confirmed tracks of that frame as (M, 8)
    x1, y1, x2, y2, id, score, cls, det_index (det_index = the input row that updated the track).
    Features (N, D), one per detection row, drive the appearance steps; without them (and without
    an embedder and a frame) every appearance step falls back to IoU. Work is bounded whatever
    the input: at most `detections.max_per_frame` rows a frame are tracked (the highest scores).
    """

    def __init__(
        self,
        config: TrackerConfig | None = None,
        embedder: Embedder | None = None,
        blas_threads: int | None = 1,
    ):
        self.config = config if config is not None else TrackerConfig()
        self.embedder = embedder
        self.notices = Notices()
        self._alphas = np.asarray(self.config.appearance.alphas, dtype=np.float32)
        self.inputs = InputCheck(self.config, self.notices)
        self.camera = CameraCompensation(self.config, self.notices)
        self.motion = build_motion_model(self.config)
        self.appearance = AppearanceCost(self.config, self.notices, blas_threads)
        self.life = TrackLifecycle(self.config)
        self.stages = stages_for(self.config)
        self._births_from_low = any(stage.births_from_low for stage in self.stages)
        self.reset()

    def reset(self) -> None:
        """Forget all tracks; ids start again from 1. The confirmation rule is a live loop's
        again (`update` alone) until a loop that holds results back says so (`hold_back`)."""
        self.tracks = Tracks.empty(len(self._alphas), history=self.life.history)
        self.frame_id = 0
        self._next_id = 1
        self.notices.reset()
        self.life.hold_back(False)
        self.crossing_check, self.refind_check = self._live_checks(held=False)
        # Per-frame state, set again by every update: the input row of each detection tracked
        # (None: all), the IoU distance of each predicted track box to each detection, which
        # detections carry a feature (not an all-zero row) and the camera motion applied.
        self._kept: np.ndarray | None = None
        self._iou = np.empty((0, 0))
        self._has_feature = NO_ROWS
        self.last_warp: np.ndarray | None = None
        self._states = NO_STATES
        self._smoothed = False  # whether a loop's smoother reads the states (`hold_back`)
        self.camera.reset()
        self.motion.reset()
        self.appearance.reset()

    @property
    def backfill_window(self) -> int:
        """Frames a run that writes files holds each frame back, to show the tracks confirmed
        meanwhile from their first match (`tentative` rows; croptrack.backfill), to draw
        them across their short gaps (`gap_fill`) and to smooth their boxes (`smoother`);
        0: none."""
        cfg = self.config
        window = cfg.confirm_window if cfg.lifecycle.backfill else 0
        gaps = cfg.gaps.max_frames if cfg.gaps is not None else 0
        smoother = self.smoother()
        return max(window, gaps, smoother.lag if smoother is not None else 0)

    def gap_fill(self) -> GapFill | None:
        """A new run's filler of its tracks' short gaps (croptrack.loop's RefinesHeld), for a
        loop that holds results back; None with `gaps` off."""
        gaps = self.config.gaps
        return GapFill(gaps.max_frames, gaps.min_miss_rate) if gaps is not None else None

    def smoother(self) -> Smoother | None:
        """A run's fixed-lag smoother of the held tracks' boxes (croptrack.smoothing), reading
        `filter_states`; None with `smoothing` off or a model or written box it does not fit."""
        cfg = self.config
        if cfg.smoothing is None or cfg.unread(["smoothing.lag"]):
            return None
        return Smoother(cfg.smoothing.lag)

    def id_repairs(self) -> tuple[HeldHistory, ...]:
        """A run's repairs of ids in the frames it holds back (croptrack.crossings): two crossing
        tracks' swapped ids (`crossings`), a track found again on another object (`refinds`);
        each tells this tracker (`exchange_ids`, `split_id`). None of those sections: none."""
        cfg, out = self.config, []
        if (c := cfg.crossings) is not None:
            before = max(MIN_ROWS, cfg.frames(c.before))
            out.append(CrossingRepair(before, c.threshold, c.overlap, exchange=self.exchange_ids))
        if (r := cfg.refinds) is not None:
            # a track lost this long is gone: its buffer, each revival restarting it (10 times)
            forget = 10 * cfg.max_time_lost
            after = max(1, cfg.frames(r.after))
            out.append(RefindSplit(after, r.size, r.scale, forget, new_id=self.split_id))
        return tuple(out)

    def _live_checks(self, held: bool) -> tuple[CrossingCheck | None, RefindCheck | None]:
        """The identity checks of a loop that writes each frame at once, judged at the match
        (`crossings`, `refinds`); each None where its section is off, or where a loop that holds
        results back repairs it with the frames after (`id_repairs`)."""
        if held:
            return None, None
        cfg, c, r = self.config, self.config.crossings, self.config.refinds
        crossing = CrossingCheck(c.live_before, c.threshold, c.overlap) if c is not None else None
        refind = RefindCheck(max(1, cfg.frames(r.after)), r.size, r.scale) if r else None
        return crossing, refind

    def exchange_ids(self, i: int, j: int) -> None:
        """Tracks i and j go on under each other's id (a crossing repaired behind the loop)."""
        self.tracks.ids[:] = relabeled(self.tracks.ids, {i: j, j: i})

    def split_id(self, i: int) -> int:
        """Track i goes on under a new id (found again on another object, behind the loop)."""
        new = self._next_id
        self._next_id += 1
        self.tracks.ids[:] = relabeled(self.tracks.ids, {i: new})
        return new

    @property
    def filter_states(self) -> FilterStates:
        """The last update's Kalman states, predicted and corrected, of the tracks it matched;
        kept only while a loop that holds results back smooths them (`hold_back`)."""
        return self._states

    def hold_back(self, on: bool) -> int:
        """Told by the loop that runs it (croptrack.loop's HoldsBack) whether it holds results
        back: then tracks are confirmed at `lifecycle.min_hits` and shown from their birth
        (`backfill_window` frames late); else, as `update` alone, at `live_min_hits` (later
        as more of the video's births die short)."""
        self.life.hold_back(on)
        window = self.backfill_window if on else 0
        # no window: nothing held, the checks judge at the match
        self.crossing_check, self.refind_check = self._live_checks(held=window > 0)
        self._smoothed = on and self.smoother() is not None  # else no states are kept
        if not self._smoothed:
            self._states = NO_STATES  # none left from a run that held results back
        return window

    @property
    def tentative(self) -> np.ndarray:
        """The last frame's rows, as `update` returns them, of the tracks matched but not yet
        confirmed: what a run that writes files shows once they are (croptrack.backfill)."""
        t = self.tracks
        if not self.config.lifecycle.backfill:  # held back for the gaps alone: shown as ever
            return self._rows(np.empty(0, np.intp))
        waiting = (t.state == TRACKED) & ~t.activated & (t.last_frame == self.frame_id)
        return self._rows(waiting.nonzero()[0])

    @property
    def frame_embedder(self) -> Embedder | None:
        """The embedder `update` runs on a frame's boxes given no features (None: none, or
        appearance off): the frame loop may run it ahead, on a thread (croptrack.loop)."""
        return self.embedder if self.config.appearance.metric != "none" else None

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
        cfg = self.config
        dets, feats, warp = self._checked(dets, features, frame, warp)
        self.frame_id += 1
        scores = dets[:, 4]

        # Lines 3-10: split by the score threshold tau (below the floor: dropped, as ByteTrack).
        high, low = cfg.detections.high_thresh, cfg.detections.low_thresh
        d_high = (scores > high).nonzero()[0]
        d_low = ((scores > low) & (scores <= high)).nonzero()[0]

        # Lines 11-13: predict new locations of all tracks, tracked and lost, then move the
        # predictions by the camera's motion (CMC; not in the paper, see cmc/).
        t = self.tracks
        self.motion.predict(t, frame)
        self.last_warp = self.camera.apply(t, self.motion, dets, frame, warp, self.frame_id)
        t.det_index[:] = -1
        pool, unconfirmed = self.life.pools(t)
        self._iou = self._predicted_iou(dets)

        # Lines 14-20 and the trackers' additions: each stage matches among what is left.
        free_t, free_d = np.ones(len(t), bool), np.ones(len(dets), bool)
        state = Frame(
            t,
            dets,
            feats,
            d_high,
            d_low,
            pool,
            unconfirmed,
            free_t,
            free_d,
            self,
            self.frame_id,
            self.last_warp,
        )
        matched_t, matched_d = associate(self.stages, state)
        # Not in the paper, your own loop only (a loop that holds results back repairs both in
        # the frames it holds; croptrack.crossings): two crossing tracks whose motion before
        # reads their boxes the other way round take each other's, and a track found again on
        # another object's box goes on under a new id.
        if (crossing := self.crossing_check) is not None:
            matched_d = crossing.exchanged(t, matched_t, matched_d, dets, self.frame_id)
        if (refind := self.refind_check) is not None:
            found = refind.found_elsewhere(t, matched_t, dets[matched_d, :4], self.frame_id)
            for i in t.ids[found].tolist():
                self.split_id(i)
        # Track management: update matched tracks (motion model, appearance prototypes).
        self._update_matched(matched_t, matched_d, dets, feats)

        # Lines 22-23: unmatched tracks go lost; unconfirmed ones and expired lost ones are removed.
        unmatched = state.free_t  # what no stage matched
        self.life.missed(t, unmatched, matched_t, self.frame_id)
        self.life.bound(t, unmatched, self.frame_id, self.notices)

        # Lines 25-27: initialise new tracks from the remaining high-score detections (and, with
        # the leftover stage, the low ones it left), unless they sit on an alive track.
        left = state.free_high()
        if self._births_from_low:
            left = np.concatenate([left, state.free_low()])
        self._start_tracks(self.life.births(t, left, dets), dets, feats)
        boxes = kalman.xyah_to_xyxy(self.tracks.mean)  # the association's, as the stages saw
        self.life.remove_duplicates(self.tracks, self.frame_id, boxes)
        alive = self.tracks.state != REMOVED
        if not alive.all():
            self.tracks = self.tracks.take(alive)
        out = self._output()
        if crossing is not None:
            crossing.remember(self.frame_id, out)
        return out

    def _checked(
        self,
        dets: np.ndarray,
        features: np.ndarray | None,
        frame: np.ndarray | None,
        warp: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The next frame's input, checked: the caller's warp as a homography, the detections
        to track and their unit features (croptrack.inputs)."""
        warp = as_homography(warp) if warp is not None else None
        checked = self.inputs(dets, features, frame, self.frame_embedder, self.frame_id + 1)
        dets, feats, self._has_feature, self._kept = checked
        if feats is not None and len(feats):
            self.tracks.with_feature_dim(feats.shape[1])
        return dets, feats, warp

    # ------------------------------------------------------------------ costs (stages.Costs)
    def _predicted_iou(self, dets: np.ndarray) -> np.ndarray:
        """IoU distance of every predicted track box to every detection (other classes gated
        out), computed once a frame and sliced by each stage (`motion_cost`)."""
        cfg = self.config.detections
        t = self.tracks
        iou = iou_distance(
            grow(kalman.xyah_to_xyxy(t.mean), cfg.iou_buffer), grow(dets[:, :4], cfg.iou_buffer)
        )
        if cfg.class_aware:
            iou[t.cls[:, None] != dets[None, :, 5]] = np.inf
        return iou

    def motion_cost(self, tracks: np.ndarray, det_idx: np.ndarray) -> np.ndarray:
        """IoU distance of predicted track boxes to detections (other classes gated out)."""
        return self._iou.take(tracks, axis=0).take(det_idx, axis=1)  # np.ix_ costs more

    def appearance_cost(
        self, tracks: np.ndarray, det_idx: np.ndarray, feats: np.ndarray | None, pairs: np.ndarray
    ) -> np.ndarray:
        """(tracks, dets) appearance distance for the `pairs` that can match; nan elsewhere
        (croptrack.appearance_cost)."""
        return self.appearance.cost(
            self.tracks, tracks, det_idx, feats, pairs, self._has_feature, self.frame_id
        )

    def near(
        self, tracks: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, delta: float
    ) -> np.ndarray:
        """Paper eq. 5's spatial gate: detection centre within delta px of the predicted centre."""
        centres = (dets[det_idx, :2] + dets[det_idx, 2:4]) / 2.0
        return within_gate(self.tracks.mean[tracks, :2], centres, delta)

    # ------------------------------------------------------------------ track management
    def _update_matched(
        self, tracks: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, feats: np.ndarray | None
    ) -> None:
        """Matched tracks take their detection's box, score, class and (from a high box, or
        any with `appearance.update_bank_on_low`) its feature into their prototype bank."""
        cfg = self.config
        t = self.tracks
        if len(tracks) == 0:
            self._states = NO_STATES
            return
        matched = dets[det_idx]
        # copies of the written box's predictions, for the smoother
        prior = [x[tracks] for x in self.motion.written(t)] if self._smoothed else None
        self.motion.update(t, tracks, matched, self.frame_id)
        if prior is not None:
            mean, cov = self.motion.written(t)
            self._states = FilterStates(t.ids[tracks], *prior, mean[tracks], cov[tracks])
        self.life.matched(t, tracks, self.frame_id)
        t.box[tracks] = matched[:, :4]
        t.score[tracks] = matched[:, 4]
        t.cls[tracks] = matched[:, 5]
        t.det_index[tracks] = det_idx
        if feats is None:
            return
        high = matched[:, 4] > cfg.detections.high_thresh
        use = (high | cfg.appearance.update_bank_on_low) & self._has_feature[det_idx]
        rows, feats = tracks[use], feats[det_idx[use]]
        learn(
            t.banks, t.n_features, rows, feats, self._alphas, cfg.appearance.renormalise_prototypes
        )

    def _start_tracks(
        self, det_idx: np.ndarray, dets: np.ndarray, feats: np.ndarray | None
    ) -> None:
        n = len(det_idx)
        if n == 0:
            return
        new = Tracks.born(
            dets[det_idx],
            det_idx,
            *self.motion.initiate(dets[det_idx, :4], self.tracks),
            first_id=self._next_id,
            frame_id=self.frame_id,
            activated=self.life.confirmed_at_birth(
                self.tracks, self.frame_id, dets[det_idx], self.last_warp
            ),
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
        show = self.life.shown(t, self.frame_id)
        if self.config.motion.output_box == "detection":  # one coasting unmatched has none
            show &= t.last_frame == self.frame_id
        return self._rows(show.nonzero()[0])

    def _rows(self, show: np.ndarray) -> np.ndarray:
        """The tracks `show` as output rows: the written state's boxes (`MotionModel.written`)
        or the matched detections'."""
        t = self.tracks
        out = np.empty((len(show), 8))
        if self.config.motion.output_box == "kalman":
            out[:, :4] = kalman.xyah_to_xyxy(self.motion.written(t)[0][show])
            box = out[:, :4]
            # The filter keeps sizes positive (kalman.multi_predict); a box that rounding
            # still left empty (a tiny box far from the origin) is the last detection's box.
            # Tested on the whole array first: a frame seldom has one.
            if not (np.isfinite(box).all() and (box[:, 2:4] > box[:, :2]).all()):
                empty = ~(np.isfinite(box).all(axis=1) & (box[:, 2:4] > box[:, :2]).all(axis=1))
                out[empty, :4] = t.box[show[empty]]
                self.notices.warning(
                    "box", "a Kalman box came out empty: wrote its detection's box"
                )
        else:
            out[:, :4] = t.box[show]
        out[:, 4], out[:, 5], out[:, 6] = t.ids[show], t.score[show], t.cls[show]
        det_index = t.det_index[show]
        if self._kept is not None:  # rows of the capped frame -> rows of the caller's dets
            det_index = np.where(det_index >= 0, self._kept[det_index], -1)
        out[:, 7] = det_index
        return out
