"""Join ground-truth tracks that are one object annotated again under a new id.

Annotators give a fruit a new id when they pick it up again after it was hidden for a few
frames (the strawberry aiwei_1 truth does so 31 times in 169 ids). A track's ids are then right
for HOTA, but a count of ids over-states the fruit, and a counter that joins the two parts
correctly scores a miss. `join_reannotated` finds such pairs from the boxes alone: a track that
starts where an ended track's own image motion puts it after the gap, with the same box size.
"""

from __future__ import annotations

from numbers import Real
from pathlib import Path
from typing import NamedTuple

import numpy as np

from croptrack.errors import ConfigError
from croptrack.files import atomic_write_text
from croptrack.io.mot import find_duplicate_ids

__all__ = ["Join", "join_reannotated", "write_joins"]

_EDGE_ROWS = 5  # rows at a track's end (start) that give its velocity and box side there


class Join(NamedTuple):
    """Track `to_id` is track `from_id` annotated again `gap_frames` frames after it ended."""

    from_id: int
    to_id: int
    gap_frames: int
    error_sides: float  # distance from the extrapolated place, in mean box sides


class _Tracks(NamedTuple):
    """Per-track summaries at both ends (one row per id, in sorted id order)."""

    ids: np.ndarray
    first: np.ndarray  # frame of the first row
    last: np.ndarray  # frame of the last row
    head: np.ndarray  # (T, 2) centre of the first box
    tail: np.ndarray  # (T, 2) centre of the last box
    v_head: np.ndarray  # (T, 2) velocity over the first rows, px/frame; NaN for one row
    v_tail: np.ndarray  # (T, 2) velocity over the last rows
    side_head: np.ndarray  # mean sqrt(w*h) over the first rows
    side_tail: np.ndarray  # mean sqrt(w*h) over the last rows


def join_reannotated(
    gt: np.ndarray, *, max_gap: int = 60, max_error: float = 2.0, size_ratio: float = 1.6
) -> tuple[np.ndarray, list[Join]]:
    """`gt` (N, >=6) frame,id,x,y,w,h,... with each joined track's id set to its chain's first
    id, and the joins in ascending error.

    For each track a that ends and track b that starts 1..`max_gap` frames later, a's last
    centre is moved on by the gap at a's velocity over its last 5 rows, and b's first centre
    back at b's velocity over its first 5 rows (a one-row track borrows the other's); the error
    is the smaller miss over the mean box side of both ends. Pairs whose sides differ by more
    than `size_ratio` are never joined; the rest are taken greedily, smallest error first, each
    track with at most one predecessor and one successor, up to `max_error`.
    """
    if isinstance(max_gap, bool) or not isinstance(max_gap, int | np.integer) or max_gap < 1:
        raise ConfigError(f"max_gap: a whole number of frames >= 1, got {max_gap!r}")
    if not isinstance(max_error, Real) or not np.isfinite(max_error) or max_error <= 0:
        raise ConfigError(f"max_error: a finite number of box sides > 0, got {max_error!r}")
    if not isinstance(size_ratio, Real) or not np.isfinite(size_ratio) or size_ratio < 1:
        raise ConfigError(f"size_ratio: a finite ratio >= 1, got {size_ratio!r}")
    gt = np.asarray(gt, dtype=np.float64)
    if gt.ndim != 2 or gt.shape[1] < 6 or not np.isfinite(gt[:, :6]).all():
        raise ConfigError(f"gt: finite rows (N, >=6) frame,id,x,y,w,h,..., got {gt.shape}")
    dup = find_duplicate_ids(gt[:, 0], gt[:, 1])
    if dup is not None:
        row = gt[dup[1]]
        raise ConfigError(f"gt: id {row[1]:g} appears twice in frame {row[0]:g}")
    if len(gt) == 0:
        return gt.copy(), []
    tracks = _summarise(gt)
    a, b, gap, error = _candidates(tracks, max_gap, size_ratio)
    keep = error <= max_error
    a, b, gap, error = a[keep], b[keep], gap[keep], error[keep]
    ids = tracks.ids
    chosen = _greedy(ids, a, b, error)
    root = np.arange(len(ids))
    for k in chosen[np.argsort(tracks.last[a[chosen]], kind="stable")]:
        root[b[k]] = root[a[k]]  # a's predecessor ended before a did: root[a] is final
    joined = gt.copy()
    joined[:, 1] = ids[root][np.searchsorted(ids, gt[:, 1])]
    joins = [Join(int(ids[a[k]]), int(ids[b[k]]), int(gap[k]), float(error[k])) for k in chosen]
    return joined, joins


def write_joins(path: str | Path, joins: list[Join]) -> None:
    """`path` as CSV from_id,to_id,gap_frames,error_sides, atomically."""
    lines = ["from_id,to_id,gap_frames,error_sides"]
    lines += [f"{j.from_id},{j.to_id},{j.gap_frames},{j.error_sides:.4f}" for j in joins]
    atomic_write_text(path, "\n".join(lines) + "\n")


def _summarise(gt: np.ndarray) -> _Tracks:
    rows = gt[np.lexsort((gt[:, 0], gt[:, 1]))]
    ids, start, count = np.unique(rows[:, 1], return_index=True, return_counts=True)
    end = start + count - 1
    k = np.minimum(count, _EDGE_ROWS)
    frames = rows[:, 0]
    centre = rows[:, 2:4] + rows[:, 4:6] / 2
    cum_side = np.concatenate([[0.0], np.cumsum(np.sqrt(rows[:, 4] * rows[:, 5]))])

    def velocity(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        v = (centre[j] - centre[i]) / np.maximum(frames[j] - frames[i], 1)[:, None]
        return np.where((k > 1)[:, None], v, np.nan)

    return _Tracks(
        ids=ids,
        first=frames[start].astype(np.int64),
        last=frames[end].astype(np.int64),
        head=centre[start],
        tail=centre[end],
        v_head=velocity(start, start + k - 1),
        v_tail=velocity(end - k + 1, end),
        side_head=(cum_side[start + k] - cum_side[start]) / k,
        side_tail=(cum_side[end + 1] - cum_side[end + 1 - k]) / k,
    )


def _candidates(
    t: _Tracks, max_gap: int, size_ratio: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, gap, error) of every ordered pair a ends, b starts 1..max_gap frames later, with
    box sides within `size_ratio`: pairs come from a sorted search, so work grows with them."""
    by_start = np.argsort(t.first, kind="stable")
    starts = t.first[by_start]
    lo = np.searchsorted(starts, t.last + 1, side="left")
    hi = np.searchsorted(starts, t.last + max_gap, side="right")
    n = hi - lo
    a = np.repeat(np.arange(len(t.ids)), n)
    rank = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # 0, 1, .. within each a
    b = by_start[np.repeat(lo, n) + rank]
    gap = t.first[b] - t.last[a]
    v_a = np.where(np.isnan(t.v_tail[a]), t.v_head[b], t.v_tail[a])
    v_b = np.where(np.isnan(t.v_head[b]), t.v_tail[a], t.v_head[b])
    forward = np.hypot(*(t.tail[a] + v_a * gap[:, None] - t.head[b]).T)
    backward = np.hypot(*(t.head[b] - v_b * gap[:, None] - t.tail[a]).T)
    side_a, side_b = t.side_tail[a], t.side_head[b]
    error = np.minimum(forward, backward) / ((side_a + side_b) / 2)  # NaN: two one-row tracks
    ok = (np.maximum(side_a, side_b) <= size_ratio * np.minimum(side_a, side_b)) & ~np.isnan(error)
    return a[ok], b[ok], gap[ok], error[ok]


def _greedy(ids: np.ndarray, a: np.ndarray, b: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the one-to-one pairs taken smallest error first (ties: lower ids first), in
    that order."""
    has_next = np.zeros(len(ids), dtype=bool)
    has_prev = np.zeros(len(ids), dtype=bool)
    chosen = []
    for k in np.lexsort((ids[b], ids[a], error)):
        if not (has_next[a[k]] or has_prev[b[k]]):
            has_next[a[k]] = has_prev[b[k]] = True
            chosen.append(k)
    return np.array(chosen, dtype=np.intp)
