"""Crossing repair: objects that pass each other keep their ids in a run that holds frames back.

Where two tracks' boxes overlap, one frame's noisy boxes can hand each track the other's
object, and a tracker that associates frame by frame (ours, ByteTrack, BoT-SORT) keeps the
swapped ids from then on: on objects that move on their own at a low frame rate (walkers,
animals under a drone) many of the switches that remain are such pairs. A run that writes
files holds each frame back (croptrack.backfill) and so sees the tracks after the crossing.
If each track's motion before it (a line through its centres and heights) and its size
(median width and height) continue in the other track after it far better than in its own,
the two ids are exchanged from that frame on, in the frames held and in the tracker. A crop's
switch is rarely such a pair (a track takes the neighbour of a hidden fruit): no file of the
field benchmark's crops changed.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from croptrack.association import iou_distance

MIN_ROWS = 3  # a track's rows each side of a crossing to judge it by: a line needs more than 2


class CrossingRepair:
    """Judges, at the oldest frame a backfill holds, whether two overlapping tracks crossed with
    their ids swapped, from `before` frames of released rows and the frames held after.

    The backfill tells it each frame's rows of confirmed tracks as it holds them (`hold`) and
    each frame's written rows as it releases them (`release`); `swaps()` gives the id pairs to
    exchange from the oldest held frame on and tells `relabel` (the tracker's) of each. A pair
    is exchanged where the cost of the swapped reading is under `threshold` of the kept one's
    and no lower a frame later (the crossing is where the swap is clearest).
    """

    def __init__(
        self,
        before: int,
        threshold: float,
        overlap: float,
        relabel: Callable[[int, int], None] | None = None,
    ) -> None:
        if before < MIN_ROWS:
            raise ValueError(f"before must be >= {MIN_ROWS} frames, got {before}")
        self.before, self.threshold, self.overlap = before, threshold, overlap
        self.relabel = relabel
        # (frame, rows as _boxes gives them, the (K, 2) id pairs whose boxes overlap)
        self._held: deque[tuple[int, np.ndarray, np.ndarray]] = deque()
        self._released: deque[tuple[int, np.ndarray]] = deque(maxlen=before)
        self._last_pairs = np.empty((0, 2), np.int64)  # those of the frame released last

    def hold(self, frame: int, tracks: np.ndarray) -> None:
        """A frame the backfill holds: its rows of confirmed tracks, (M, 8) as `update` gives."""
        iou = 1.0 - iou_distance(tracks[:, :4], tracks[:, :4])
        a, b = np.nonzero(np.triu(iou > self.overlap, k=1))
        ids = tracks[:, 4].astype(np.int64)
        pairs = np.c_[np.minimum(ids[a], ids[b]), np.maximum(ids[a], ids[b])]
        self._held.append((frame, _boxes(frame, tracks), pairs))

    def release(self, frame: int, rows: np.ndarray) -> None:
        """The oldest held frame is released with `rows`, as it is written (its tracks confirmed
        since and its gaps drawn across included): they are the tracks' motion before."""
        self._last_pairs = self._held.popleft()[2]
        self._released.append((frame, _boxes(frame, rows)))

    def swaps(self) -> list[tuple[int, int]]:
        """The id pairs that crossed with their ids swapped at the oldest held frame."""
        held, released = self._held, self._released
        if len(held) < MIN_ROWS or not released:
            return []
        pairs = sorted(set(map(tuple, np.concatenate([held[0][2], self._last_pairs]).tolist())))
        if not pairs:
            return []
        first = held[0][0]
        before = np.concatenate([f[1] for f in released if f[0] >= first - self.before])
        after = np.concatenate([f[1] for f in held])
        # the same a frame later: the oldest held frame before, the others after
        since = [f[1] for f in released if f[0] > first - self.before]
        later = np.concatenate([*since, held[0][1]]), after[len(held[0][1]) :]
        chosen: dict[int, tuple[float, int, int]] = {}
        for i, j in pairs:
            q = _swap_ratio(before, after, i, j)
            if q is None or q >= self.threshold:
                continue
            q_next = _swap_ratio(*later, i, j)
            if q_next is not None and q_next < q:
                continue  # clearer a frame later: judged there
            for k in (i, j):
                if k not in chosen or q < chosen[k][0]:
                    chosen[k] = (q, i, j)
        out = sorted({(i, j) for _, i, j in chosen.values() if chosen[i][1:] == chosen[j][1:]})
        for i, j in out:
            self._exchange(i, j)
            if self.relabel is not None:
                self.relabel(i, j)
        return out

    def _exchange(self, i: int, j: int) -> None:
        for k, (frame, rows, pairs) in enumerate(self._held):
            rows = rows.copy()
            rows[:, 1] = swapped_ids(rows[:, 1], i, j)
            pairs = swapped_ids(pairs, i, j)
            self._held[k] = (frame, rows, np.sort(pairs, axis=1))


def swapped_ids(ids: np.ndarray, i: int, j: int) -> np.ndarray:
    """`ids` with i and j exchanged."""
    return np.where(ids == i, j, np.where(ids == j, i, ids)).astype(ids.dtype, copy=False)


def _boxes(frame: int, rows: np.ndarray) -> np.ndarray:
    """(frame, id, cx, cy, w, h) of each of a frame's (M, 8) rows."""
    out = np.empty((len(rows), 6))
    out[:, 0], out[:, 1] = frame, rows[:, 4]
    out[:, 2:4] = (rows[:, 0:2] + rows[:, 2:4]) / 2
    out[:, 4:6] = rows[:, 2:4] - rows[:, 0:2]
    return out


def _swap_ratio(before: np.ndarray, after: np.ndarray, i: int, j: int) -> float | None:
    """Cost of reading i's and j's rows after as each other's over the cost of reading them as
    their own; None without `MIN_ROWS` rows of each in each window."""
    windows = [w[w[:, 1] == k] for w in (before, after) for k in (i, j)]
    if min(len(w) for w in windows) < MIN_ROWS:
        return None
    (line_i, size_i), (line_j, size_j) = _track(windows[0]), _track(windows[1])
    ai, aj = windows[2], windows[3]
    size_ai, size_aj = _size(ai), _size(aj)
    keep = _departs(line_i, size_i, ai, size_ai) + _departs(line_j, size_j, aj, size_aj)
    swap = _departs(line_i, size_i, aj, size_aj) + _departs(line_j, size_j, ai, size_ai)
    return swap / keep if keep > 0 else None


def _track(rows: np.ndarray) -> tuple[Line, np.ndarray]:
    """A track's rows before a crossing as (a least-squares line in time through its centres and
    heights: mean time, mean, slope) and its size (median log width and height)."""
    t, features = rows[:, 0], rows[:, (2, 3, 5)]
    t_mean, mean = t.mean(), features.mean(axis=0)
    dt = t - t_mean
    spread = dt @ dt
    slope = dt @ (features - mean) / spread if spread > 0 else np.zeros(3)
    return (t_mean, mean, slope), _size(rows)


def _size(rows: np.ndarray) -> np.ndarray:
    """Median log width and height (a sort: np.median's own overhead is most of its time here)."""
    size = np.sort(np.log(np.maximum(rows[:, 4:6], 1e-6)), axis=0)
    n = len(size)
    return (size[(n - 1) // 2] + size[n // 2]) / 2


Line = tuple[float, np.ndarray, np.ndarray]


def _departs(line: Line, size: np.ndarray, after: np.ndarray, seen: np.ndarray) -> float:
    """How far rows `after` (median log size `seen`) depart from a track's line and size before:
    the mean distance of their centres and heights from the line (in their heights), plus the
    change of median log width and height."""
    t_mean, mean, slope = line
    features = after[:, (2, 3, 5)]
    predicted = mean + (after[:, :1] - t_mean) * slope
    moved = np.mean(np.abs(predicted - features) / features[:, 2:3])
    return float(moved + np.abs(size - seen).sum())
