"""Identity repairs in the frames a run holds back: crossings and re-finds.

A run that writes files holds each frame back (croptrack.backfill), so it sees the tracks after
a frame before writing it, and can mend two errors every tracker that associates frame by frame
(ours, ByteTrack, BoT-SORT) keeps for good; on objects that move on their own at a low frame
rate (walkers, animals under a drone) many of the switches that remain are one or the other.

- A crossing (`CrossingRepair`): where two tracks' boxes overlap, one frame's noisy boxes can
  hand each track the other's object. If each one's motion before (a line through its centres
  and heights) and its size (median width and height) continue in the other's rows after far
  better than in its own, the two ids are exchanged from that frame on.
- A re-find (`RefindSplit`): a track lost where its object left can take another object that
  appears near its prediction later. Found again on a box of another scale (both sides changed
  the same way: a leaf or the frame's edge cuts one side), its rows from there get a new id.

Each renames ids in the held frames (the backfill does) and in the tracker (through its
callback). A crop's switch is rarely either (a track takes the neighbour of a hidden fruit):
of the field benchmark's 18 sets, 15 have no file changed. A loop that writes each frame at once
(`update` alone) cannot see a crossing's frames after; it judges a re-find at the match itself,
on one box each side (`RefindCheck`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np
from scipy import ndimage

from croptrack import kalman
from croptrack.association import iou_distance
from croptrack.tracks import Tracks

MIN_ROWS = 3  # a track's rows each side of a crossing to judge it by: a line needs more than 2

Relabel = dict[int, int]  # old id -> new id, from the oldest held frame on


class HeldHistory:
    """What an identity repair reads: each held frame's rows of confirmed tracks (`hold`) and
    each released frame's rows as written (`release`), as (frame, id, cx, cy, w, h) rows."""

    def __init__(self, before: int) -> None:
        self.before = before
        self._held: deque[tuple[int, np.ndarray]] = deque()
        self._released: deque[tuple[int, np.ndarray]] = deque(maxlen=before)

    def hold(self, frame: int, tracks: np.ndarray) -> None:
        """A frame the backfill holds: its rows of confirmed tracks, (M, 8) as `update` gives."""
        self._held.append((frame, _boxes(frame, tracks)))

    def release(self, frame: int, rows: np.ndarray) -> None:
        """The oldest held frame is released with `rows`, as it is written (its tracks confirmed
        since and its gaps drawn across included)."""
        self._held.popleft()
        self._released.append((frame, _boxes(frame, rows)))

    def relabel(self, mapping: Relabel) -> None:
        """Ids renamed in the held frames (a repair's, this one's or another's)."""
        for k, (frame, rows) in enumerate(self._held):
            rows = rows.copy()
            rows[:, 1] = relabeled(rows[:, 1], mapping)
            self._held[k] = (frame, rows)


class CrossingRepair(HeldHistory):
    """Judges, at the oldest frame a backfill holds, whether two overlapping tracks crossed with
    their ids swapped, from `before` frames of released rows and the frames held after.

    `judge()` gives the renamings to apply from the oldest held frame on (each an exchange of
    two ids) and tells `exchange` (the tracker's) of each. A pair is exchanged where the cost of
    the swapped reading is under `threshold` of the kept one's and no lower a frame later (the
    crossing is where the swap is clearest).
    """

    def __init__(
        self,
        before: int,
        threshold: float,
        overlap: float,
        exchange: Callable[[int, int], None] | None = None,
    ) -> None:
        if before < MIN_ROWS:
            raise ValueError(f"before must be >= {MIN_ROWS} frames, got {before}")
        super().__init__(before)
        self.threshold, self.overlap = threshold, overlap
        self.exchange = exchange
        self._pairs: deque[np.ndarray] = deque()  # each held frame's (K, 2) overlapping id pairs
        self._last_pairs = np.empty((0, 2), np.int64)  # those of the frame released last

    def hold(self, frame: int, tracks: np.ndarray) -> None:
        super().hold(frame, tracks)
        iou = 1.0 - iou_distance(tracks[:, :4], tracks[:, :4])
        a, b = np.nonzero(np.triu(iou > self.overlap, k=1))
        ids = tracks[:, 4].astype(np.int64)
        self._pairs.append(np.c_[np.minimum(ids[a], ids[b]), np.maximum(ids[a], ids[b])])

    def release(self, frame: int, rows: np.ndarray) -> None:
        super().release(frame, rows)
        self._last_pairs = self._pairs.popleft()

    def relabel(self, mapping: Relabel) -> None:
        super().relabel(mapping)
        for k, pairs in enumerate(self._pairs):
            self._pairs[k] = np.sort(relabeled(pairs, mapping), axis=1)

    def judge(self) -> list[Relabel]:
        """The id pairs that crossed with their ids swapped at the oldest held frame, each as
        the renaming that exchanges them."""
        held, released = self._held, self._released
        if len(held) < MIN_ROWS or not released:
            return []
        pairs = sorted(set(map(tuple, np.concatenate([self._pairs[0], self._last_pairs]).tolist())))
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
            if self.exchange is not None:
                self.exchange(i, j)
        return [{i: j, j: i} for i, j in out]


class RefindSplit(HeldHistory):
    """Judges, at the oldest frame a backfill holds, whether a track found again there after at
    least `after` frames lost is another object: its box changed scale, both sides the same way,
    by at least `size` in the sum of the log width and height changes and `scale` in the smaller
    (its median of the last `MIN_ROWS` rows before the loss against the rows held after). A box
    that a leaf or the frame's edge cuts changes one side; another object's, both.

    `judge()` gives the renamings (the track's id to a new one, from `new_id`: the tracker's,
    which renames its track too) to apply from the oldest held frame on. Released frames are
    kept `forget` frames (the tracker's: 10 track buffers, since a revival restarts a lost
    track's wait): memory grows with the boxes in that time, not with the video.
    """

    def __init__(
        self,
        after: int,
        size: float,
        scale: float,
        forget: int,
        new_id: Callable[[int], int],
    ) -> None:
        super().__init__(before=forget)  # released frames kept: a lost track's last rows
        self.after, self.size, self.scale, self.forget = after, size, scale, forget
        self.new_id = new_id
        self._seen: dict[int, int] = {}  # id -> the last released frame it was in

    def release(self, frame: int, rows: np.ndarray) -> None:
        super().release(frame, rows)
        ids = rows[:, 4].astype(np.int64).tolist()
        self._seen.update(zip(ids, [frame] * len(ids), strict=True))
        if len(self._seen) > 4 * len(rows) + 64:
            self._seen = {i: f for i, f in self._seen.items() if f >= frame - self.forget}

    def judge(self) -> list[Relabel]:
        """The tracks found again at the oldest held frame on another object, each as the
        renaming that gives its rows from there a new id."""
        if not self._held:
            return []
        first, rows = self._held[0]
        out = []
        for i in rows[:, 1].astype(np.int64).tolist():
            seen = self._seen.get(i)
            if seen is None or first - seen - 1 < self.after:
                continue
            before = self._last_rows(i)
            if len(before) < MIN_ROWS:
                continue
            after = np.concatenate([h[1][h[1][:, 1] == i] for h in list(self._held)[:MIN_ROWS]])
            change = median_log_size(before[:, 4:6]) - median_log_size(after[:, 4:6])
            if rescaled(change[None], self.size, self.scale)[0]:
                out.append({i: self.new_id(i)})
        return out

    def _last_rows(self, i: int) -> np.ndarray:
        """Track i's last `MIN_ROWS` released rows (fewer if it had fewer)."""
        found: list[np.ndarray] = []
        for _, rows in reversed(self._released):
            mine = rows[rows[:, 1] == i]
            if len(mine):
                found.append(mine)
                if sum(len(f) for f in found) >= MIN_ROWS:
                    break
        return np.concatenate(found)[:MIN_ROWS] if found else np.empty((0, 6))


class CrossingCheck:
    """The crossing check of a loop that writes each frame as `update` returns it: judged at
    the match, on each track's line through its rows of the last `before` frames (as written)
    and its median size, against the two boxes two overlapping tracks were matched to, as its
    own and as the other's. Where the exchanged reading costs under `threshold` of the kept
    one, the tracks take each other's boxes (one box each side; a run that holds frames back
    reads up to its window's rows after: CrossingRepair). `remember` keeps each frame's rows:
    memory grows with the tracks in `before` frames, not with the video."""

    def __init__(self, before: int, threshold: float, overlap: float) -> None:
        if before < MIN_ROWS:
            raise ValueError(f"before must be >= {MIN_ROWS} frames, got {before}")
        self.before, self.threshold, self.overlap = before, threshold, overlap
        self._recent: deque[tuple[int, np.ndarray]] = deque(maxlen=before)

    def remember(self, frame: int, tracks: np.ndarray) -> None:
        """A frame's (M, 8) rows as `update` returns them: those a detection updated (read as
        (frame, id, cx, cy, w, h) only on a frame with a pair to judge)."""
        self._recent.append((frame, tracks[tracks[:, 7] >= 0]))

    def exchanged(
        self, tracks: Tracks, rows: np.ndarray, det_idx: np.ndarray, dets: np.ndarray, frame: int
    ) -> np.ndarray:
        """`det_idx` (the detections matched to the rows `rows` of `tracks`, at `frame`, before
        the update) with the detections of each pair of confirmed tracks that crossed with
        their boxes swapped exchanged: a pair whose swap reads best for both tracks (as
        CrossingRepair's). All pairs at once: work grows with the overlapping pairs."""
        confirmed = np.flatnonzero(tracks.activated[rows])
        if len(confirmed) < 2 or not self._recent:
            return det_idx
        pred = kalman.xyah_to_xyxy(tracks.mean[rows[confirmed]])
        a, b = np.nonzero(np.triu(1.0 - iou_distance(pred, pred) > self.overlap, k=1))
        if len(a) == 0:
            return det_idx
        x, y = confirmed[a], confirmed[b]  # each pair's two positions in `rows`
        involved, pair = np.unique(np.r_[x, y], return_inverse=True)
        px, py = pair[: len(x)], pair[len(x) :]  # positions in `involved`
        before = np.concatenate([_boxes(f, r) for f, r in self._recent])
        line, size, enough = _lines(before, tracks.ids[rows[involved]])
        seen = _boxes(frame, np.c_[dets[det_idx[involved], :4], np.zeros((len(involved), 4))])
        n = len(px)
        cost = _cost(line, size, seen, np.r_[px, py, px, py], np.r_[px, py, py, px])
        keep, swap = cost[:n] + cost[n : 2 * n], cost[2 * n : 3 * n] + cost[3 * n :]
        valid = enough[px] & enough[py] & (keep > 0)
        q = np.where(valid, swap / np.where(keep > 0, keep, 1.0), np.inf)
        # each track's best pair (lowest ratio); a pair both tracks choose, under the threshold
        track, of = np.r_[px, py], np.r_[np.arange(len(q)), np.arange(len(q))]
        order = np.lexsort((q[of], track))
        first = np.r_[True, track[order][1:] != track[order][:-1]]
        best = np.full(len(involved), -1)
        best[track[order][first]] = of[order][first]
        chosen = np.flatnonzero((q < self.threshold) & (best[px] == np.arange(len(q))))
        chosen = chosen[best[py[chosen]] == chosen]
        out = det_idx.copy()
        out[x[chosen]], out[y[chosen]] = det_idx[y[chosen]], det_idx[x[chosen]]
        return out


def _lines(before: np.ndarray, ids: np.ndarray) -> tuple[Line, np.ndarray, np.ndarray]:
    """Per id of `ids`, its line in time through its centres and heights in the rows `before`
    ((frame, id, cx, cy, w, h); as `_track`: mean time, mean, slope) and its median log width
    and height, all ids at once; and whether it has `MIN_ROWS` rows there."""
    ordered = np.argsort(ids, kind="stable")
    at = np.searchsorted(ids[ordered], before[:, 1])
    at = np.minimum(at, len(ids) - 1)
    mine = ids[ordered][at] == before[:, 1]
    rows, label = before[mine], ordered[at[mine]]
    n = np.bincount(label, minlength=len(ids)).astype(np.float64)
    count = np.maximum(n, 1.0)
    t, features = rows[:, 0], rows[:, (2, 3, 5)]
    t_mean = np.bincount(label, t, len(ids)) / count
    mean = np.stack([np.bincount(label, f, len(ids)) for f in features.T], axis=1) / count[:, None]
    dt = t - t_mean[label]
    spread = np.bincount(label, dt * dt, len(ids))
    cov = np.stack(
        [np.bincount(label, dt * (f - mean[label, k]), len(ids)) for k, f in enumerate(features.T)],
        axis=1,
    )
    slope = np.where(spread[:, None] > 0, cov / np.where(spread > 0, spread, 1.0)[:, None], 0.0)
    # per id, the median (as `median_log_size`'s: the mean of the two middle values); an id
    # without rows gets some value, and no pair of it is judged (`enough`)
    groups = np.arange(len(ids))
    size = np.stack([ndimage.median(log_size(rows[:, k]), label, groups) for k in (4, 5)], 1)
    return (t_mean, mean, slope), size, n >= MIN_ROWS


def _cost(
    line: Line, size: np.ndarray, seen: np.ndarray, u: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """`_departs` of track u's line and size from track v's box `seen` ((frame, id, cx, cy, w,
    h) rows), per pair, all at once."""
    t_mean, mean, slope = line
    features = seen[v][:, (2, 3, 5)]
    predicted = mean[u] + (seen[v, :1] - t_mean[u, None]) * slope[u]
    moved = np.mean(np.abs(predicted - features) / features[:, 2:3], axis=1)
    return moved + np.abs(size[u] - log_size(seen[v, 4:6])).sum(axis=1)


class RefindCheck:
    """The re-find check of a loop that writes each frame as `update` returns it: judged at the
    match, on the last box a track had before at least `after` frames lost against the box that
    found it (one each side; a run that holds frames back has up to `MIN_ROWS`: RefindSplit)."""

    def __init__(self, after: int, size: float, scale: float) -> None:
        self.after, self.size, self.scale = after, size, scale

    def found_elsewhere(
        self, tracks: Tracks, rows: np.ndarray, boxes: np.ndarray, frame: int
    ) -> np.ndarray:
        """The rows of `tracks` among `rows`, matched at `frame` to `boxes` ((K, 4) x1y1x2y2)
        and not yet updated, that were found again there on another object's box."""
        gone = frame - tracks.last_frame[rows] - 1 >= self.after
        if not gone.any():
            return rows[:0]
        rows = rows[gone]
        before, after = tracks.box[rows], boxes[gone]
        change = log_size(before[:, 2:4] - before[:, :2]) - log_size(after[:, 2:4] - after[:, :2])
        return rows[rescaled(change, self.size, self.scale)]


def rescaled(change: np.ndarray, size: float, scale: float) -> np.ndarray:
    """Whether each (N, 2) change of log width and height is another object's scale: both
    sides the same way, the smaller by at least `scale`, the two by at least `size`."""
    same_way = change[:, 0] * change[:, 1] > 0
    return same_way & (np.abs(change).min(axis=1) >= scale) & (np.abs(change).sum(axis=1) >= size)


def log_size(wh: np.ndarray) -> np.ndarray:
    """Log of boxes' widths and heights (a degenerate side: as 1e-6)."""
    return np.log(np.maximum(wh, 1e-6))


def median_log_size(wh: np.ndarray, axis: int = 0) -> np.ndarray:
    """Median log width and height of boxes' (..., 2) widths and heights along `axis` (a sort:
    np.median's own overhead is most of its time on a few rows)."""
    size = np.sort(log_size(wh), axis=axis)
    n = size.shape[axis]
    return (np.take(size, (n - 1) // 2, axis=axis) + np.take(size, n // 2, axis=axis)) / 2


def relabeled(ids: np.ndarray, mapping: Relabel) -> np.ndarray:
    """`ids` renamed by `mapping` (old -> new), all at once."""
    out = ids.copy()
    for old, new in mapping.items():
        out[ids == old] = new
    return out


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
    """Median log width and height of stacked rows (frame, id, cx, cy, w, h)."""
    return median_log_size(rows[:, 4:6])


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
