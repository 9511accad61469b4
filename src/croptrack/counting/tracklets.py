"""Tracklets as the counting stage sees them: each id's ends (centre, size, own motion), the
camera's path, and the neighbours' layout across a gap.

The camera's path comes from the tracks themselves (the median step of the ids seen in
consecutive frames), so the stage needs no frames. Camera-compensated position alone does not
tell a fruit from its neighbour after 10-20 hidden frames (parallax moves a near fruit as far as
the spacing of two fruits), so a link is also judged by the offsets to the tracks seen both
before and after the gap: neighbours at the same depth move alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from croptrack.association import near_edges
from croptrack.crossings import median_log_size

__all__ = [
    "FrameEdges",
    "Positions",
    "Tracklets",
    "box_centres",
    "box_sides",
    "camera_path",
    "layout_error",
    "median_steps",
    "tracklets",
]

_END_FRAMES = 5  # rows at each end of a tracklet that give its size and own velocity
_MEASURED = 3  # rows from which those are medians, robust to one stray box, not one box's
_NEIGHBOURS = 3  # co-visible tracks, those moving most like the hidden one, that judge a link


@dataclass(frozen=True)
class Tracklets:
    """Per id (sorted): first and last frame, centre, size and own velocity at either end."""

    ids: np.ndarray
    first: np.ndarray
    last: np.ndarray
    start: np.ndarray  # (T, 2) centre in the first frame
    end: np.ndarray  # (T, 2) centre in the last frame
    start_size: np.ndarray
    end_size: np.ndarray
    start_velocity: np.ndarray  # (T, 2) px/frame, the camera's motion taken out
    end_velocity: np.ndarray
    end_span: np.ndarray  # frames from the first row of the end's rows to the last
    end_from: np.ndarray  # (T, 2) centre at that first row
    measured: np.ndarray  # whether its ends are medians of _MEASURED rows or more
    start_shape: np.ndarray  # (T, 2) median log width and height of its first _MEASURED rows
    end_shape: np.ndarray  # (T, 2) those of its last _MEASURED rows


@dataclass(frozen=True)
class FrameEdges:
    """Where a video's frame cuts its boxes, learnt from the boxes themselves.

    An object that enters or leaves the view shows a box the frame's edge cuts: a walker
    leaving at the left is 68 px wide in one frame and 9 px in the next. Measured by that box,
    its two sightings differ 2.7 times in size and their centres by half a box more than its
    motion, and the counting stage's gates keep them apart. `whole` widens such a box to the
    video's aspect (its inner edge kept) along the axis the objects cross the frame by; a box
    cut at the other two edges stays as it is (a fruit hanging above the frame as the camera
    passes is cut alike in every frame of its track, and the aspect would only add its error:
    restoring those too missed 9 more fruit over the 8 strawberry sets, 2026-12-25)."""

    reach: np.ndarray  # (width, height) the boxes reach: a detector clips its boxes to the frame
    aspect: float  # the median width / height of the boxes no edge cuts
    axis: int  # 0: the objects cross the frame left to right, 1: top to bottom

    @classmethod
    def learn(cls, rows: np.ndarray, detections: np.ndarray | None = None) -> FrameEdges:
        """From a video's track rows (their motion gives the axis) and its detections (their
        reach, where given: a track's predicted box may run past the frame)."""
        boxes = rows[:, 2:6] if detections is None or not len(detections) else detections[:, 2:6]
        reach = np.array([(boxes[:, 0] + boxes[:, 2]).max(), (boxes[:, 1] + boxes[:, 3]).max()])
        whole = ~np.hstack(_near_edges(rows[:, 2:6], reach)).any(axis=1)
        sizes = rows[whole if whole.any() else slice(None), 4:6]
        aspect = float(np.median(sizes[:, 0] / np.maximum(sizes[:, 1], 1e-12)))
        rows = rows[np.lexsort((rows[:, 0], rows[:, 1]))]
        same = rows[1:, 1] == rows[:-1, 1]
        gaps = np.maximum(np.diff(rows[:, 0]), 1)[:, None]
        steps = np.abs(np.diff(box_centres(rows), axis=0)) / gaps
        axis = int(steps[same, 1].mean() > steps[same, 0].mean()) if same.any() else 0
        return cls(reach=reach, aspect=max(aspect, 1e-6), axis=axis)

    def cut(self, boxes: np.ndarray) -> np.ndarray:
        """Per box (tlwh), whether one edge across the axis cuts it (and no other): an object
        entering or leaving the view."""
        return self._cut(*_near_edges(np.asarray(boxes, dtype=np.float64), self.reach))

    def _cut(self, at_low: np.ndarray, at_high: np.ndarray) -> np.ndarray:
        k = self.axis
        return (at_low[:, k] ^ at_high[:, k]) & ~at_low[:, 1 - k] & ~at_high[:, 1 - k]

    def whole(self, boxes: np.ndarray) -> np.ndarray:
        """`boxes` (tlwh, a copy) with each box that `cut` finds widened to the aspect, its
        inner edge kept."""
        boxes = np.array(boxes, dtype=np.float64)
        k = self.axis
        at_low, at_high = _near_edges(boxes, self.reach)
        one, low = self._cut(at_low, at_high), at_low[:, k]
        ratio = self.aspect if k == 0 else 1.0 / self.aspect
        side = np.where(one, np.maximum(boxes[:, 2 + k], boxes[:, 3 - k] * ratio), boxes[:, 2 + k])
        boxes[:, k] = np.where(one & low, boxes[:, k] + boxes[:, 2 + k] - side, boxes[:, k])
        boxes[:, 2 + k] = side
        return boxes


def _near_edges(boxes: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`association.near_edges` of boxes in MOT's tlwh, the frame from 0 to `reach`."""
    xyxy = np.hstack([boxes[:, :2], boxes[:, :2] + boxes[:, 2:4]])
    return near_edges(xyxy, np.zeros(2), reach)


def box_centres(rows: np.ndarray) -> np.ndarray:
    return rows[:, 2:4] + rows[:, 4:6] / 2


def box_sides(rows: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(rows[:, 4] * rows[:, 5], 1e-12))


def median_steps(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frames t, (K, 2) steps): the median centre step from frame t to t + 1 of the ids seen
    in both, for each t where some id is (MOT rows, any order): the camera's motion over
    objects that stand still."""
    rows = rows[np.lexsort((rows[:, 0], rows[:, 1]))]
    same = (rows[1:, 1] == rows[:-1, 1]) & (rows[1:, 0] == rows[:-1, 0] + 1)
    moved = (box_centres(rows[1:]) - box_centres(rows[:-1]))[same]
    frames = rows[:-1, 0][same].astype(np.int64)
    known = np.unique(frames)
    if not len(known):
        return known, np.zeros((0, 2))
    medians = [ndimage.median(moved[:, k], labels=frames, index=known) for k in range(2)]
    return known, np.column_stack(medians)


def camera_path(rows: np.ndarray) -> np.ndarray:
    """(last frame + 2, 2): the image offset of the scene at each frame, path[0] = 0.

    The step from frame t to t + 1 is the median step of the ids seen in both
    (`median_steps`); a frame with no such id takes the step interpolated between its
    neighbours (the camera keeps moving).
    """
    n = int(rows[:, 0].max(initial=0)) + 1
    known, medians = median_steps(rows)
    steps = np.zeros((n, 2))
    if len(known):
        for k in range(2):
            steps[:, k] = np.interp(np.arange(n), known, medians[:, k])
    return np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def _end_summary(
    rows: np.ndarray, path: np.ndarray, pick: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Median box side and own velocity (px/frame, the camera's path taken out) over the rows
    `pick` (T, k) of each tracklet's end, in frame order."""
    chosen = rows[pick]  # (T, k, cols)
    frames = chosen[..., 0].astype(np.int64)
    centres = chosen[..., 2:4] + chosen[..., 4:6] / 2
    sides = np.sqrt(np.maximum(chosen[..., 4] * chosen[..., 5], 1e-12))
    span = np.maximum(frames[:, -1] - frames[:, 0], 1)[:, None]
    own = centres[:, -1] - centres[:, 0] - (path[frames[:, -1]] - path[frames[:, 0]])
    return np.median(sides, axis=1), own / span


def tracklets(rows: np.ndarray, path: np.ndarray) -> Tracklets:
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    rows = rows[order]
    ids, starts, lengths = np.unique(rows[:, 1], return_index=True, return_counts=True)
    ends = starts + lengths - 1
    k = np.arange(_END_FRAMES)
    head = np.minimum(starts[:, None] + k, ends[:, None])  # the first rows, in frame order
    tail = np.maximum(ends[:, None] - k[::-1], starts[:, None])  # the last rows, in frame order
    start_size, start_velocity = _end_summary(rows, path, head)
    end_size, end_velocity = _end_summary(rows, path, tail)
    return Tracklets(
        ids=ids,
        first=rows[starts, 0].astype(np.int64),
        last=rows[ends, 0].astype(np.int64),
        start=box_centres(rows[starts]),
        end=box_centres(rows[ends]),
        start_size=start_size,
        end_size=end_size,
        start_velocity=start_velocity,
        end_velocity=end_velocity,
        end_span=rows[ends, 0].astype(np.int64) - rows[tail[:, 0], 0].astype(np.int64),
        end_from=box_centres(rows[tail[:, 0]]),
        measured=lengths >= _MEASURED,
        start_shape=_shape(rows, head[:, :_MEASURED]),
        end_shape=_shape(rows, tail[:, -_MEASURED:]),
    )


def _shape(rows: np.ndarray, pick: np.ndarray) -> np.ndarray:
    """Median log width and height over the rows `pick` (T, k) of each tracklet's end."""
    return median_log_size(rows[pick][..., 4:6], axis=1)


class Positions:
    """Centres by frame, for the neighbours' offsets across a gap."""

    def __init__(self, rows: np.ndarray) -> None:
        order = np.argsort(rows[:, 0], kind="stable")
        self.frames = rows[order, 0].astype(np.int64)
        self.ids = rows[order, 1]
        self.centres = box_centres(rows[order])

    def at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.searchsorted(self.frames, [frame, frame + 1])
        return self.ids[lo:hi], self.centres[lo:hi]


def layout_error(p: Positions, t: Tracklets, a: int, b: int) -> float | None:
    """Median change of the offsets from a (at its end) and b (at its start) to the tracks seen
    in both frames that moved most like a before its end (those at its depth: parallax moves
    them alike), then the nearest; None without such a track."""
    end = int(t.last[a])
    ids_a, at_a = p.at(end)
    ids_b, at_b = p.at(int(t.first[b]))
    both, ia, ib = np.intersect1d(ids_a, ids_b, assume_unique=True, return_indices=True)
    keep = (both != t.ids[a]) & (both != t.ids[b])
    if not keep.any():
        return None
    both, ia, ib = both[keep], ia[keep], ib[keep]
    before, after = t.end[a] - at_a[ia], t.start[b] - at_b[ib]
    unlike = np.full(len(both), np.inf)  # how far each moved from a over a's last frames
    span = int(t.end_span[a])
    if span > 0:
        ids_s, at_s = p.at(end - span)
        seen, js, ks = np.intersect1d(both, ids_s, assume_unique=True, return_indices=True)
        moved = at_a[ia[js]] - at_s[ks]
        unlike[js] = np.hypot(*(moved - (t.end[a] - t.end_from[a])).T)
    chosen = np.lexsort((np.hypot(*before.T), unlike))[:_NEIGHBOURS]
    return float(np.median(np.hypot(*(after[chosen] - before[chosen]).T)))
