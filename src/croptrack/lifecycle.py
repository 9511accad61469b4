"""The track life (ByteTrack's, with the paper's and the agricultural trackers' departures).

new -> tracked (confirmed at its `min_hits`-th match; a live loop's at its `live_min_hits`-th,
later where more births die short) <-> lost -> removed. A new track missed before it is
confirmed is removed, or waits as lost `unconfirmed_wait` frames; a confirmed one stays
tracked `lifecycle.miss_grace` frames unmatched, then is lost, and is removed `max_time_lost`
frames after its last match (a lost track found again counts its loss from the match before
until `lifecycle.revival_hits` more matches: one box taken in passing does not keep a track
whose object is gone alive). Births: the boxes left unmatched above `new_track_thresh` that no
alive track overlaps more than `lifecycle.birth_overlap` (PineSORT). Occlusion restoration
(FastTracker, croptrack.occlusion) is an optional part that keeps occluded tracks longer.
"""

from __future__ import annotations

import numpy as np

from croptrack.association import diou_distance, iou_distance, near_edges
from croptrack.config import TrackerConfig
from croptrack.gaps import Coasting
from croptrack.kalman import project, xyah_to_xyxy
from croptrack.notices import Notices
from croptrack.occlusion import OcclusionRestoration
from croptrack.tracks import Tracks, TrackState

# Plain ints: comparing int8 arrays with IntEnum members is slow on the hot path.
TRACKED, LOST, REMOVED = int(TrackState.TRACKED), int(TrackState.LOST), int(TrackState.REMOVED)
_BIRTHS_SEEN = 20  # births a live loop sees before it judges how often they die short


class TrackLifecycle:
    """Births, confirmation, the unconfirmed wait and removal, over all tracks at once."""

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        self.occlusion = OcclusionRestoration.from_config(config)
        self.coasting = Coasting.from_config(config)
        self.grace = config.frames(config.lifecycle.miss_grace)
        self.max_lost, self.unconfirmed_wait = config.max_time_lost, config.unconfirmed_wait
        self.revival_hits = config.lifecycle.revival_hits
        self._overlap = (
            diou_distance if config.lifecycle.birth_overlap_metric == "diou" else iou_distance
        )
        self.hold_back(False)

    def hold_back(self, held: bool) -> None:
        """The confirmation rule of the loop that runs the tracker: `lifecycle.min_hits` where
        results are held back for the backfill (or there is no backfill), else (a live loop)
        `lifecycle.live_min_hits`, later as the video's births die short more often
        (`live_short_births`), never later than `min_hits`."""
        life = self.config.lifecycle
        self._live = min(life.min_hits, life.live_min_hits)
        self.adapts = not held and life.backfill and self._live < life.min_hits
        if self.coasting is not None:
            self.coasting.hold_back(held)
        self.reset()

    def reset(self) -> None:
        """A new video: its births not seen yet."""
        life = self.config.lifecycle
        self.min_hits = self._live if self.adapts else life.min_hits
        self.births_seen = np.zeros(2, np.int64)  # (died before the live match, reached it)
        self.reach = np.array([np.inf, np.inf, -np.inf, -np.inf])  # where the boxes reach
        if self.coasting is not None:
            self.coasting.reset()

    def _read_births(self, died: np.ndarray) -> None:
        """Count the births that `died` before their second match (`matched` counts those that
        reached it); past _BIRTHS_SEEN births, a live loop confirms one match later than
        `live_min_hits` for each share of `live_short_births` they exceed, never later than
        `min_hits`. Measured (2026-12-25, per sequence): 0-7 % on every set without false boxes
        but aiwei_1 at 10 fps (19-22 %) and the herd (21-42 %: an animal leaving the view
        leaves a sliver box a frame), 17-54 % at level R, 55-93 % at level A. A birth shown at
        once that dies is an id for a frame, and a false box's track, confirmed, may take a
        real object's box while it waits as lost."""
        self.births_seen[0] += int(np.count_nonzero(died))
        died, seen = self.births_seen[0], self.births_seen.sum()
        if seen < _BIRTHS_SEEN:
            return
        later = sum(died > share * seen for share in self.config.lifecycle.live_short_births)
        self.min_hits = min(self._live + later, self.config.lifecycle.min_hits)

    @property
    def history(self) -> int:
        """Velocities kept per track (the occlusion roll-back's; 0 without it)."""
        return self.occlusion.history if self.occlusion is not None else 0

    def confirmed_at_birth(
        self, t: Tracks, frame_id: int, boxes: np.ndarray, warp: np.ndarray | None
    ) -> bool | np.ndarray:
        """ByteTrack: the first frame's tracks, or every track when one match confirms. A live
        loop's (`adapts`) birth waits for its second match where it lies on the predicted box
        of a track unmatched this frame (missed now, or lost before), or at the edge of where
        the boxes reach (the frame) with the camera's motion (`warp`) taking it out of view.

        Either box may be a track's object that the gates refused, and shown at once it would
        be an id for a frame: an animal leaving a drone's view leaves a sliver of a box a
        frame, 7 px wide, then 2 px (herd at 60 fps, your own loop at the first match: 152 of
        a sequence's 165 switches, each a one-row birth at the image's edge). An object coming
        into view is shown at once."""
        if frame_id == 1 or self.min_hits > 1:
            return frame_id == 1
        if not self.adapts or len(boxes) == 0:
            return True
        shown = np.ones(len(boxes), dtype=bool)
        unmatched = (t.state != REMOVED) & (t.last_frame < frame_id)
        if unmatched.any():
            overlap = 1.0 - iou_distance(boxes[:, :4], xyah_to_xyxy(t.mean[unmatched]))
            shown &= ~(overlap > 0.0).any(axis=1)
        if warp is not None and np.isfinite(self.reach).all():
            centre = (boxes[:, :2] + boxes[:, 2:4]) / 2
            moved, _, folded = project(centre, np.asarray(warp, dtype=np.float64))
            step = np.where(folded[:, None], 0.0, moved - centre)
            at_low, at_high = near_edges(boxes, self.reach[:2], self.reach[2:])
            leaving = (at_low & (step < 0)) | (at_high & (step > 0))
            shown &= ~leaving.any(axis=1)
        return shown

    def pools(self, t: Tracks) -> tuple[np.ndarray, np.ndarray]:
        """The tracks of the main association steps, and those left to ByteTrack's unconfirmed
        step (none with `first.unconfirmed_first`, roboflow's: new tracks compete from the
        start)."""
        if self.config.first.unconfirmed_first:
            return np.arange(len(t)), np.empty(0, np.intp)
        return t.activated.nonzero()[0], (~t.activated).nonzero()[0]

    def shown(self, t: Tracks, frame_id: int) -> np.ndarray:
        """The tracks a frame's output shows: the confirmed ones tracked, and the lost ones a
        live loop coasts over (croptrack.gaps)."""
        show = (t.state == TRACKED) & t.activated
        coasted = self.coasting.shown(t, frame_id) if self.coasting is not None else None
        return show | coasted if coasted is not None else show

    def births(self, t: Tracks, det_idx: np.ndarray, dets: np.ndarray) -> np.ndarray:
        """The detections among `det_idx` (left unmatched) that start new tracks. A live loop
        also reads where all of `dets` reach (the frame, for `confirmed_at_birth`)."""
        cfg = self.config
        if self.adapts and len(dets):  # where the boxes reach: the frame, for a detector
            self.reach[:2] = np.minimum(self.reach[:2], dets[:, :2].min(axis=0))
            self.reach[2:] = np.maximum(self.reach[2:], dets[:, 2:4].max(axis=0))
        det_idx = det_idx[dets[det_idx, 4] >= cfg.lifecycle.new_track_thresh]
        alive = t.state != REMOVED
        limit = cfg.lifecycle.birth_overlap
        if limit is None or len(det_idx) == 0 or not alive.any():
            return det_idx
        overlap = 1.0 - self._overlap(dets[det_idx, :4], xyah_to_xyxy(t.mean[alive]))
        return det_idx[overlap.max(axis=1) <= limit]

    def matched(self, t: Tracks, rows: np.ndarray, frame_id: int) -> None:
        """Matched tracks are tracked; a new one is confirmed at its `min_hits`-th match (the
        rule `hold_back` chose)."""
        if self.coasting is not None:
            self.coasting.matched(t, rows, frame_id)
        was = t.activated[rows]
        revived = (t.state[rows] == LOST) & was
        length = t.length[rows] = np.where(revived, 0, t.length[rows] + 1)
        if self.revival_hits:  # a revival's loss counts from the match before it until then
            held = t.lost_from[rows]
            first_loss = np.where(held > 0, held, t.last_frame[rows])
            late = np.where(length >= self.revival_hits, 0, held)
            t.lost_from[rows] = np.where(revived, first_loss, late)
        t.state[rows] = TRACKED
        # matches so far: the birth and `length` more (a revived track was confirmed long ago)
        t.activated[rows] |= length >= self.min_hits - 1
        if self.adapts:  # a birth's second match, within the wait a new track gets
            second = t.last_frame[rows] == t.start_frame[rows]
            second &= frame_id - t.start_frame[rows] <= self.unconfirmed_wait + 1
            self.births_seen[1] += int(np.count_nonzero(second))
        t.last_frame[rows] = frame_id
        t.misses[rows] = 0
        if self.occlusion is not None:
            self.occlusion.matched(t, rows)

    def missed(self, t: Tracks, unmatched: np.ndarray, matched: np.ndarray, frame_id: int) -> None:
        """Unmatched tracks go lost (after `lifecycle.miss_grace` frames, or while occluded),
        unconfirmed ones are removed (or wait as lost), and lost ones expire after the track
        buffer (unless recently occluded)."""
        cfg = self.config
        going = unmatched & (t.state == TRACKED) & t.activated
        t.misses += unmatched  # one call, where a masked += is three
        stay = t.misses <= self.grace
        if self.occlusion is not None:
            self.occlusion.occlude(
                t, (going & (t.occluded_at == 0)).nonzero()[0], matched, frame_id
            )
            stay |= self.occlusion.keeps_tracked(t, frame_id)
        t.state[going & ~stay] = LOST
        unconfirmed = ~t.activated
        if cfg.unconfirmed.buffer:
            t.state[unmatched & unconfirmed & (t.state == TRACKED)] = LOST
        else:
            t.state[unmatched & unconfirmed] = REMOVED
        waited = frame_id - np.where(t.lost_from > 0, t.lost_from, t.last_frame)  # `matched`
        lost = t.state == LOST
        expired = lost & (waited > self.max_lost)
        if cfg.unconfirmed.buffer:
            expired |= lost & unconfirmed & (waited > self.unconfirmed_wait)
        if self.occlusion is not None:
            expired &= ~self.occlusion.keeps_lost(t, frame_id)
        if self.adapts:  # births unmatched since, past the wait a new track gets
            died = t.last_frame == t.start_frame
            died &= frame_id - t.start_frame == self.unconfirmed_wait + 1
            self._read_births(died)
        t.state[expired] = REMOVED

    def bound(self, t: Tracks, unmatched: np.ndarray, frame_id: int, notices: Notices) -> None:
        """At most `detections.max_per_frame` tracks wait unmatched (coasting or lost); beyond, the
        longest unmatched are removed (said once a run). Births of hundreds of boxes a frame
        would otherwise grow the lost pool to births x `track_buffer`, and every cost matrix
        with it."""
        waiting = (unmatched & (t.state != REMOVED)).nonzero()[0]
        cap = self.config.detections.max_per_frame
        if len(waiting) <= cap:
            return
        recent_first = np.argsort(-t.last_frame[waiting], kind="stable")
        t.state[waiting[recent_first[cap:]]] = REMOVED
        notices.warning(
            "lost",
            f"{len(waiting)} tracks unmatched at frame {frame_id}: kept the "
            f"detections.max_per_frame={cap} most recently matched",
        )

    def remove_duplicates(self, t: Tracks, frame_id: int, boxes: np.ndarray) -> None:
        """ByteTrack: a tracked and a lost track on the same box (`boxes`: every track's x1y1x2y2
        Kalman box); keep the older one."""
        tracked = (t.state == TRACKED).nonzero()[0]
        lost = (t.state == LOST).nonzero()[0]
        if len(tracked) == 0 or len(lost) == 0:
            return
        duplicate = iou_distance(boxes[tracked], boxes[lost]) < self.config.lifecycle.duplicate_iou
        p, q = duplicate.nonzero()
        if len(p) == 0:  # most frames
            return
        p, q = tracked[p], lost[q]
        age = frame_id - t.start_frame
        t.state[q[age[p] > age[q]]] = REMOVED
        t.state[p[age[p] <= age[q]]] = REMOVED
