"""Association: IoU distance, the spatial gate (paper eq. 5), cost fusion, greedy one-to-many
resolution, linear assignment.

Cost matrices are (tracks, detections). `inf` marks a pair that may not match (outside a gate);
`nan` in an appearance matrix marks a pair whose appearance is unknown or uninformative, which
the fusion replaces by the motion cost alone.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

Matches = tuple[np.ndarray, np.ndarray]  # (track indices, detection indices), int arrays


def no_matches() -> Matches:
    return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)


def iou_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """1 - IoU between (N, 4) and (M, 4) x1y1x2y2 boxes, as an (N, M) matrix."""
    if len(a) == 0 or len(b) == 0:
        return np.ones((len(a), len(b)))
    inter = _intersection(a, b)
    union = np.add.outer(_area(a), _area(b))  # in place from here: 500 x 500 at dense frames
    union -= inter
    np.maximum(union, 1e-12, out=union)
    np.divide(inter, union, out=inter)
    return np.subtract(1.0, inter, out=inter)


def diou_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """1 - DIoU (Zheng et al. 2020): 1 - IoU plus the squared centre distance over the squared
    diagonal of the enclosing box, in [0, 2]; unlike IoU it ranks boxes that do not overlap."""
    if len(a) == 0 or len(b) == 0:
        return np.ones((len(a), len(b)))
    centre = ((a[:, None, :2] + a[:, None, 2:]) - (b[None, :, :2] + b[None, :, 2:])) / 2.0
    outer = np.maximum(a[:, None, 2:], b[None, :, 2:]) - np.minimum(a[:, None, :2], b[None, :, :2])
    ratio = np.sum(centre**2, axis=2) / np.maximum(np.sum(outer**2, axis=2), 1e-12)
    return iou_distance(a, b) + ratio


def coverage(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) share of each box of `a` (N, 4) covered by each box of `b` (M, 4)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    return _intersection(a, b) / np.maximum(_area(a)[:, None], 1e-12)


def _intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) intersection areas of (N, 4) and (M, 4) x1y1x2y2 boxes.

    The overlaps in x and y as one (2, N, M) array, from contiguous (4, N) copies of the
    coordinates: half the numpy calls of separate x and y arrays, and the loops still run along
    M (a trailing axis of 2, or strided columns, makes numpy loop a few elements at a time).
    """
    at, bt = np.ascontiguousarray(a[:, :4].T), np.ascontiguousarray(b[:, :4].T)
    overlap = np.minimum(at[2:, :, None], bt[2:, None, :])
    overlap -= np.maximum(at[:2, :, None], bt[:2, None, :])
    np.maximum(overlap, 0.0, out=overlap)
    return np.multiply(overlap[0], overlap[1], out=overlap[0])


def _area(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])


def grow(boxes: np.ndarray, buffer: float) -> np.ndarray:
    """C-BIoU (Yang et al. 2023): boxes enlarged by `buffer` of their width and height per side,
    so that a box that moved further than its own size between frames still overlaps."""
    if buffer == 0.0:
        return boxes
    pad = (boxes[:, 2:4] - boxes[:, :2]) * buffer
    return np.concatenate([boxes[:, :2] - pad, boxes[:, 2:4] + pad], axis=1)


EDGE = 0.01  # of the frame's side: a box this near an edge may be cut there


def near_edges(
    boxes: np.ndarray, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) twice: whether each box (x1, y1, x2, y2) lies within `EDGE` of the frame's low
    (left, top) and high (right, bottom) edges, the frame from `low` to `high` (x, y): where a
    detector's boxes reach, as it clips them to the frame."""
    margin = EDGE * (high - low)
    return boxes[:, :2] <= low + margin, boxes[:, 2:4] >= high - margin


def within_gate(query_centres: np.ndarray, gallery_centres: np.ndarray, delta: float) -> np.ndarray:
    """(Nq, Ng) bool: box centres closer than delta pixels (the condition of paper eq. 5)."""
    gap = query_centres[:, None, :] - gallery_centres[None, :, :]
    return np.einsum("qgk,qgk->qg", gap, gap) < delta * delta


def fuse_score(cost: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """ByteTrack's score fusion: similarity (1 - cost) multiplied by the detection score."""
    return 1.0 - (1.0 - cost) * scores[None, :]


def fuse_costs(appearance: np.ndarray, motion: np.ndarray, weight: float) -> np.ndarray:
    """Paper eq. 8, C = lambda C_a + (1 - lambda) C_m; where C_a is nan, C = C_m."""
    fused = weight * appearance + (1.0 - weight) * motion
    return np.where(np.isnan(appearance), motion, fused)


GREEDY_ROUNDS = 8  # vectorised rounds before the sequential scan takes over


def greedy_match(cost: np.ndarray, valid: np.ndarray) -> Matches:
    """Greedy conflict resolution: accept the cheapest valid pair, drop its row and column, repeat.

    Vectorised as rounds of mutual minima: a pair that is the cheapest of both its row and its
    column is exactly one the sequential greedy would accept, and removing those rows and columns
    leaves the greedy problem of what remains. Ties are broken by (cost, track, detection).
    A real frame needs two or three rounds; a degenerate one (hundreds of identical boxes, every
    row preferring the same column) accepts one pair per round, so after `GREEDY_ROUNDS` the
    remaining pairs are scanned once in order instead: the same result, O(pairs) work.
    """
    rows, cols = np.nonzero(valid)
    if len(rows) == 0:
        return no_matches()
    order = np.lexsort((cols, rows, cost[rows, cols]))
    rows, cols = rows[order], cols[order]  # the sequential greedy's visiting order
    unset = np.iinfo(np.int64).max
    rank = np.full(cost.shape, unset, dtype=np.int64)
    rank[rows, cols] = np.arange(len(rows))
    out_r, out_c = [], []
    for _ in range(GREEDY_ROUNDS):
        best_c = rank.argmin(axis=1)
        best_r = rank.argmin(axis=0)
        live = rank[np.arange(len(rank)), best_c] != unset
        r = (live & (best_r[best_c] == np.arange(len(rank)))).nonzero()[0]
        if len(r) == 0:
            break
        c = best_c[r]
        out_r.append(r)
        out_c.append(c)
        rank[r, :] = unset
        rank[:, c] = unset
    else:
        left = (rank[rows, cols] != unset).nonzero()[0]
        r, c = _sequential_greedy(rows[left], cols[left], cost.shape)
        out_r.append(r)
        out_c.append(c)
    return np.concatenate(out_r), np.concatenate(out_c)  # intp: the first round always matches


def _sequential_greedy(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> Matches:
    """The textbook greedy over pairs already in order; only degenerate frames get here."""
    row_free = np.ones(shape[0], bool)
    col_free = np.ones(shape[1], bool)
    out_r, out_c = [], []
    for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
        if row_free[r] and col_free[c]:
            row_free[r] = col_free[c] = False
            out_r.append(r)
            out_c.append(c)
    return np.array(out_r, np.intp), np.array(out_c, np.intp)


def linear_assignment(cost: np.ndarray, thresh: float) -> Matches:
    """Minimum-cost matching where leaving a track and a detection unmatched costs `thresh`.

    Same result as ByteTrack's `lapjv(extend_cost=True, cost_limit=thresh)`: a pair is taken only
    when it costs less than leaving both sides unmatched. That is a maximum-gain matching with
    gain thresh - cost, so SciPy solves the rectangular matrix of gains min(cost - thresh, 0)
    (pairs that gain nothing are dropped afterwards) instead of an extended (n + m) square one.
    Infinite (gated) pairs are never taken.
    """
    n, m = cost.shape
    if n == 0 or m == 0:
        return no_matches()
    gains = np.isfinite(cost) & (cost < thresh)
    per_row, per_col = gains.sum(axis=1), gains.sum(axis=0)
    if per_row.max() <= 1 and per_col.max() <= 1:
        # No track or detection has two candidates (most of a real frame's pairs): taking
        # every gaining pair is the optimum, with no solver to call.
        return gains.nonzero()  # intp already
    live_r, live_c = per_row.nonzero()[0], per_col.nonzero()[0]
    gain_cost = np.where(gains, cost - thresh, 0.0)
    r, c = linear_sum_assignment(gain_cost.take(live_r, axis=0).take(live_c, axis=1))  # not ix_
    r, c = live_r[r], live_c[c]
    ok = gain_cost[r, c] < 0
    return r[ok], c[ok]  # intp, as live_r and live_c
