"""Association stages: Algorithm 1's matching steps, and the trackers' additions, in order.

`CropTrack.update` runs `stages_for(config)` one after another on a `Frame`; each stage takes
the tracks and detections it wants among those no earlier stage matched, and returns its
matches. The paper's steps are the first association (line 14), appearance re-identification
(line 17) and the low-score step (line 20); the loose pass, ByteTrack's unconfirmed step and
PineSORT's DIoU leftover stage are added where the configuration turns them on, and line 17
by motion alone (`motion_reid`) where no appearance feature comes with a frame. A preset's
stages are the names `stage_names(config)` lists, from the `STAGES` registry; a new stage is
one `Stage` class (its `match`, and `wanted` where a setting turns it off) and one line there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from croptrack.association import (
    Matches,
    diou_distance,
    fuse_costs,
    fuse_score,
    greedy_match,
    linear_assignment,
    no_matches,
)
from croptrack.kalman import project, xyah_to_xyxy, xyxy_to_xyah
from croptrack.registry import Registry
from croptrack.tracks import Tracks, TrackState

if TYPE_CHECKING:
    from croptrack.config import TrackerConfig
    from croptrack.motion import MotionModel

TRACKED = int(TrackState.TRACKED)
LOST = int(TrackState.LOST)
CANDIDATES_PER_DETECTION = 16


class Costs(Protocol):
    """The frame's costs, as the tracker computes them (CropTrack is one)."""

    motion: MotionModel

    def motion_cost(self, tracks: np.ndarray, det_idx: np.ndarray) -> np.ndarray: ...

    def appearance_cost(
        self, tracks: np.ndarray, det_idx: np.ndarray, feats: np.ndarray | None, pairs: np.ndarray
    ) -> np.ndarray: ...

    def near(
        self, tracks: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, delta: float
    ) -> np.ndarray: ...


@dataclass(slots=True)
class Frame:
    """One frame's association state: which tracks and detections are still free."""

    tracks: Tracks
    dets: np.ndarray  # (N, 6)
    feats: np.ndarray | None  # (N, D) unit features, or None
    high: np.ndarray  # rows of the high-score detections
    low: np.ndarray  # rows of the low-score ones
    pool: np.ndarray  # the tracks of the main steps
    unconfirmed: np.ndarray  # the tracks left to the unconfirmed step (ByteTrack), else none
    free_t: np.ndarray  # (T,) bool
    free_d: np.ndarray  # (N,) bool
    costs: Costs
    frame_id: int  # the frame being associated (1 = the first)
    warp: np.ndarray | None = None  # the camera's motion applied to the predictions (3 x 3)

    def free_pool(self) -> np.ndarray:
        return self.pool[self.free_t[self.pool]]

    def free_high(self) -> np.ndarray:
        return self.high[self.free_d[self.high]]

    def free_low(self) -> np.ndarray:
        return self.low[self.free_d[self.low]]


class Stage:
    """One matching step, built as `Stage(config)`: `match` returns its matches among what the
    earlier stages left. `births_from_low`: the low boxes it leaves may start tracks."""

    births_from_low = False

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config

    @staticmethod
    def wanted(config: TrackerConfig) -> bool:  # noqa: ARG004
        """Whether `config` turns the stage on (one that could match nothing under it is off)."""
        return True

    def match(self, frame: Frame) -> Matches:
        raise NotImplementedError


class FirstAssociation(Stage):
    """Line 14: one-to-many IoU candidates resolved by fused appearance and motion (greedy or
    Hungarian); `first.association: iou` is ByteTrack's IoU-only step."""

    def match(self, frame: Frame) -> Matches:
        cfg = self.config
        tracks, det_idx = frame.free_pool(), frame.free_high()
        motion = frame.costs.motion_cost(tracks, det_idx)
        unconfirmed = ~frame.tracks.activated[tracks]
        if cfg.first.unconfirmed_margin and unconfirmed.any():
            # a new track must overlap clearly better to take a box
            motion = motion + cfg.first.unconfirmed_margin * unconfirmed[:, None]
        margin = cfg.first.lost_margin
        if cfg.first.association == "iou":
            if cfg.first.fuse_score:
                motion = fuse_score(motion, frame.dets[det_idx, 4])
            grow = cfg.first.lost_margin_frames
            motion = give_way(
                motion, frame, tracks, margin, cfg.first.iou_thresh, double_after=grow
            )
            return lift(linear_assignment(motion, cfg.first.iou_thresh), tracks, det_idx)
        # One-to-many candidates: every pair under the IoU gate (and eq. 5's spatial gate);
        # their cost is fused with the re-ranked appearance distance.
        candidates = (motion < cfg.first.iou_thresh) & frame.costs.near(
            tracks, det_idx, frame.dets, cfg.first.delta
        )
        candidates = cap_candidates(candidates, motion)
        appearance = frame.costs.appearance_cost(tracks, det_idx, frame.feats, candidates)
        cost = fuse_costs(appearance, motion, cfg.appearance.weight)
        valid = candidates & np.isfinite(cost)
        cost = give_way(cost, frame, tracks, margin, double_after=cfg.first.lost_margin_frames)
        if cfg.first.association == "greedy":
            matches = greedy_match(cost, valid)
        else:
            matches = linear_assignment(np.where(valid, cost, np.inf), 1.0)
        return lift(matches, tracks, det_idx)


class AppearanceReid(Stage):
    """Line 17: the tracks and high boxes left, by fused appearance and motion, Hungarian,
    inside the spatial gate and (`second.gate: mahalanobis`) the motion model's gate."""

    @staticmethod
    def wanted(config: TrackerConfig) -> bool:
        return config.appearance.metric != "none"

    def match(self, frame: Frame) -> Matches:
        cfg = self.config
        tracks, det_idx = frame.free_pool(), frame.free_high()
        if len(tracks) == 0 or len(det_idx) == 0:
            return no_matches()
        # Pairs may match only inside the spatial gate and, by default, where the motion model
        # can have taken the object (look-alikes elsewhere must not re-identify a lost track).
        # The motion gate first: in most frames it leaves no pair, and the spatial gate is then
        # not computed.
        near = frame.costs.near
        if cfg.second.gate == "mahalanobis":
            allowed = frame.costs.motion.gate(frame.tracks, tracks, frame.dets[det_idx, :4])
            if allowed.any():
                allowed &= near(tracks, det_idx, frame.dets, cfg.second.delta)
        else:
            allowed = near(tracks, det_idx, frame.dets, cfg.second.delta)
        if not allowed.any():
            return no_matches()
        motion = frame.costs.motion_cost(tracks, det_idx)
        allowed = cap_candidates(allowed, motion)
        appearance = frame.costs.appearance_cost(tracks, det_idx, frame.feats, allowed)
        appearance[~allowed] = np.inf
        if cfg.second.fuse_score:
            appearance = fuse_score(appearance, frame.dets[det_idx, 4])
        cost = fuse_costs(appearance, motion, cfg.appearance.weight)
        return lift(linear_assignment(cost, cfg.second.thresh), tracks, det_idx)


class IoUStage(Stage):
    """Tracks against detections by IoU distance alone, below `thresh`; a lost track gives way
    to one matched in the last frame by `lost_margin` (`give_way`)."""

    thresh: float
    with_score = False
    lost_margin = 0.0
    lost_margin_frames = 0

    def candidates(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def match(self, frame: Frame) -> Matches:
        tracks, det_idx = self.candidates(frame)
        if len(tracks) == 0 or len(det_idx) == 0:  # often: no low box, or no high box left
            return no_matches()
        cost = frame.costs.motion_cost(tracks, det_idx)
        if self.with_score:
            cost = fuse_score(cost, frame.dets[det_idx, 4])
        cost = give_way(
            cost, frame, tracks, self.lost_margin, self.thresh, double_after=self.lost_margin_frames
        )
        return lift(linear_assignment(cost, self.thresh), tracks, det_idx)


class LowScore(IoUStage):
    """Line 20: the tracked (and, with `low.on_lost`, lost) tracks left against the
    low-score boxes."""

    def __init__(self, config: TrackerConfig) -> None:
        self.thresh = config.low.thresh
        self.on_lost = config.low.on_lost

    def candidates(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        tracks = frame.free_pool()
        if not self.on_lost:
            tracks = tracks[frame.tracks.state[tracks] == TRACKED]
        return tracks, frame.free_low()


class LoosePass(IoUStage):
    """Not in the paper: tracks still unmatched take the high boxes left at the looser gate a
    low frame rate needs. After the low-score step, so that a neighbour's poorly overlapping
    confident box cannot take a track from its own weak one."""

    def __init__(self, config: TrackerConfig) -> None:
        self.thresh = config.loose.thresh
        self.lost_margin = config.loose.lost_margin
        self.lost_margin_frames = config.loose.lost_margin_frames

    @staticmethod
    def wanted(config: TrackerConfig) -> bool:
        return config.loose is not None

    def candidates(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        return frame.free_pool(), frame.free_high()


class MotionReid(Stage):
    """Line 17 where no appearance feature came with the frame: the lost tracks left against the
    high boxes left by predicted-centre distance in box sides, Hungarian, inside a gate that
    widens with the frames lost (the Kalman filter's coasting drifts; parallax moves a near
    fruit off the camera's path) and the size agreement. Only tracks that were moving: on their
    own (the filter's velocity), or in the image with the camera's motion this frame (a row
    passing a moving camera, whose fruit stand still in the field). Under a still camera an
    object that vanished has mostly gone, and the box near where it was is someone else's."""

    def __init__(self, config: TrackerConfig) -> None:
        self.reid = config.motion_reid

    @staticmethod
    def wanted(config: TrackerConfig) -> bool:
        return config.motion_reid is not None

    def match(self, frame: Frame) -> Matches:
        if frame.feats is not None:
            return no_matches()  # appearance re-identifies (AppearanceReid)
        t = frame.tracks
        tracks, det_idx = frame.free_pool(), frame.free_high()
        tracks = tracks[(t.state[tracks] != TRACKED) & t.activated[tracks]]
        side, lost = _sides(t.mean[tracks]), frame.frame_id - t.last_frame[tracks]
        moving = self._moving(frame, tracks, side, lost)
        tracks, side, lost = tracks[moving], side[moving, None], lost[moving, None]
        if len(tracks) == 0 or len(det_idx) == 0:
            return no_matches()
        boxes = xyxy_to_xyah(frame.dets[det_idx, :4])
        offset = t.mean[tracks, None, :2] - boxes[None, :, :2]  # (tracks, boxes, 2)
        far = np.hypot(offset[..., 0], offset[..., 1]) / side
        gate = self.reid.gate + self.reid.growth * lost
        size = np.abs(np.log(side / _sides(boxes))) <= np.log(self.reid.size_ratio)
        cost = np.where((far <= gate) & size, far / gate, np.inf)
        return lift(linear_assignment(cost, 1.0), tracks, det_idx)

    def _moving(
        self, frame: Frame, tracks: np.ndarray, side: np.ndarray, lost: np.ndarray
    ) -> np.ndarray:
        """Which tracks move: on their own, or carried by the camera and lost long enough (a
        still fruit missed in one frame is where the camera put it, which the IoU steps cover;
        a box beyond any IoU then is another object's)."""
        own = frame.tracks.mean[tracks, 4:6]
        image = own + _carried(frame.warp, frame.tracks.mean[tracks, :2])
        by_itself = np.hypot(own[:, 0], own[:, 1]) >= self.reid.min_speed * side
        carried = np.hypot(image[:, 0], image[:, 1]) >= self.reid.image_speed * side
        return by_itself | (carried & (lost >= self.reid.carried_min_lost))


def _carried(warp: np.ndarray | None, centres: np.ndarray) -> np.ndarray:
    """How far the camera's motion this frame moved each centre (taken where it moved to: the
    same for a shift, near it for any motion between two frames); zero with none applied."""
    if warp is None:
        return np.zeros_like(centres)
    moved, _, folded = project(centres, warp)
    return np.where(folded[:, None], 0.0, moved - centres)


def _sides(xyah: np.ndarray) -> np.ndarray:
    """The side of the square of each box's area (boxes as x, y, aspect, height)."""
    return np.sqrt(np.maximum(xyah[:, 2] * xyah[:, 3] ** 2, 1e-12))


class UnconfirmedPass(IoUStage):
    """ByteTrack: unconfirmed tracks, kept out of the other steps, get one chance at the high
    boxes still unmatched."""

    def __init__(self, config: TrackerConfig) -> None:
        self.thresh = config.unconfirmed.thresh
        self.with_score = config.first.fuse_score

    @staticmethod
    def wanted(config: TrackerConfig) -> bool:
        return not config.first.unconfirmed_first

    def candidates(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        return frame.unconfirmed, frame.free_high()


class Leftover(Stage):
    """PineSORT's last stage: every track and every box (high or low) left, by DIoU distance;
    the low boxes it leaves may start tracks too."""

    births_from_low = True

    def __init__(self, config: TrackerConfig) -> None:
        self.thresh = config.leftover.thresh
        self.class_aware = config.detections.class_aware

    @staticmethod
    def wanted(config: TrackerConfig) -> bool:
        return config.leftover is not None

    def match(self, frame: Frame) -> Matches:
        tracks = frame.free_t.nonzero()[0]
        det_idx = np.concatenate([frame.free_high(), frame.free_low()])
        if len(tracks) == 0 or len(det_idx) == 0:
            return no_matches()
        t, dets = frame.tracks, frame.dets
        cost = diou_distance(xyah_to_xyxy(t.mean[tracks]), dets[det_idx, :4])
        if self.class_aware:
            cost[t.cls[tracks, None] != dets[None, det_idx, 5]] = np.inf
        return lift(linear_assignment(cost, self.thresh), tracks, det_idx)


def associate(stages: list[Stage], frame: Frame) -> Matches:
    """Run the stages in order, each on what the earlier ones left; all their matches."""
    tracks, det_idx = [], []
    for stage in stages:
        t, d = stage.match(frame)
        if len(t):
            frame.free_t[t] = False
            frame.free_d[d] = False
            tracks.append(t)
            det_idx.append(d)
    if not tracks:
        return no_matches()
    return np.concatenate(tracks), np.concatenate(det_idx)


# The stages by name, in the order they run (Algorithm 1's, then the trackers' additions); a
# new stage is one `Stage` class and one line here (it runs where its line is).
STAGES: Registry[type[Stage]] = Registry("association stage")
STAGES.register("first", FirstAssociation)
STAGES.register("appearance", AppearanceReid)
STAGES.register("low-score", LowScore)
STAGES.register("loose", LoosePass)
STAGES.register("motion-reid", MotionReid)
STAGES.register("unconfirmed", UnconfirmedPass)
STAGES.register("leftover", Leftover)


def stage_names(config: TrackerConfig) -> tuple[str, ...]:
    """The registered stages `config` turns on, in the order they run."""
    return tuple(name for name, stage in STAGES.items() if stage.wanted(config))


def stages_for(config: TrackerConfig) -> list[Stage]:
    """The stages of `config`, built, in the order they run."""
    return [STAGES[name](config) for name in stage_names(config)]


def give_way(
    cost: np.ndarray,
    frame: Frame,
    tracks: np.ndarray,
    margin: float,
    thresh: float | None = None,
    double_after: int = 0,
) -> np.ndarray:
    """`cost` (`tracks`, dets) with the rows of the tracks not lost (matched in the last frame,
    or new) `margin` cheaper: a lost track's prediction, coasted while its object was hidden,
    takes a box that a seen track also overlaps only where it overlaps clearly better. The
    margin grows by itself every `double_after` frames a track has been lost (0: fixed): the
    longer it coasted, the further its prediction from its object. Pairs at `thresh` or above
    (a stage's gate; None: none) are gated out first, so that each track keeps its own gate;
    every row is then made cheaper, never dearer. `cost` itself where the margin is 0 or no
    track is lost.

    Measured (`first.lost_margin`): a walker's track lost for 45 frames where its walker left
    the view, moved there by the camera estimate, took a passing walker's box from that
    walker's own track (static camera, level B: IDsw 1 -> 0); grapes/drone 30 fps HOTA / IDsw
    86.34 / 4 -> 86.69 / 2; the strawberry and cotton sets within 0.03 HOTA. In the loose pass
    too (`loose.lost_margin`): aiwei_1 10 fps level R 65.99 / 21 -> 66.16 / 19, level B 78.52 /
    13 -> 78.57 / 12; no other set changed.

    Measured (`lost_margin_frames` 30 against a fixed margin, 2026-12-24): a walker's track
    lost 36 frames where its walker vanished took a passing walker's box from that walker's own
    track (still camera, level B: IDsw 1 -> 0); grapes/drone 10 fps 88.15 / 13 -> 88.48 / 8
    HOTA / IDsw; aiwei_1 identical (docs/configuration.md).
    """
    if not margin:
        return cost
    seen = frame.tracks.state[tracks] != LOST
    if seen.all():
        return cost
    if thresh is not None:
        cost = np.where(cost < thresh, cost, np.inf)
    if not double_after:
        return cost - margin * seen[:, None]
    extra = np.where(seen, 0.0, margin * frame.tracks.misses[tracks] / double_after)
    return cost - margin * seen[:, None] - (extra.max() - extra)[:, None]


def cap_candidates(pairs: np.ndarray, motion: np.ndarray) -> np.ndarray:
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


def lift(matches: Matches, tracks: np.ndarray, det_idx: np.ndarray) -> Matches:
    """Map matches from positions in the sub-matrices back to track rows and detection rows."""
    r, c = matches
    return tracks[r], det_idx[c]
