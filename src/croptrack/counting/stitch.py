"""The counting stage: one id per object over a whole sequence, from its track rows (and the
detections they left, where there are some).

A tracker decides frame by frame; a count has the whole video. Tracklets that are one object
(hidden by a leaf, missed by the detector, and found again under a new id) are joined by one
global assignment of track ends to later track starts (a min-cost chain cover, solved with
SciPy per group of tracklets that could be linked), and tracks whose evidence says false are
dropped. Camera-compensated position alone does not tell a fruit from its neighbour after
10-20 hidden frames (parallax moves a near fruit as far as the spacing of two fruits), so a
link is judged by the offsets to tracks seen both before and after the gap (neighbours at the
same depth move alike), the box size, the time hidden and the motion on either side. The
camera's path comes from the tracks themselves (the median step of the ids seen in consecutive
frames), so the stage needs no frames. Where the tracker lost an object and found it again,
its link across the loss is weighed against the others there (a fruit re-found after a leaf
hid it may be its neighbour). A short track counts on its evidence (a strong mean score and a
steady motion against the camera), not on its length alone.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy import ndimage, spatial
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components

from croptrack.config import Detections
from croptrack.errors import ConfigError
from croptrack.io.mot import find_duplicate_ids
from croptrack.names import DEFAULT_MIN_TRACK_LENGTH

__all__ = ["CountingConfig", "camera_path", "count_objects", "link_tracklets", "median_steps"]

_END_FRAMES = 5  # rows at each end of a tracklet that give its size and own velocity
_NEIGHBOURS = 3  # co-visible tracks, those moving most like the hidden one, that judge a link
_EXPLAINED = 0.3  # IoU with a track box from which a detection is that track's
_RUN_GAP = 2  # frames between two detections the tracks left that may still be one run
_RUN_GATE = 1.0  # box sides such a run may stray from the camera's path (parallax at 10 fps)
_CAMERA_SLACK = 3.0  # position gates the camera path may be off where neighbours judge (parallax)
_LINKS_PER_END = 8  # the nearest candidates of a track end that the neighbours' layout judges
_SURE_FRAMES = 15  # tracker rows from which a track is surely an object (its scores: objects')
_SCORE_BINS = 20  # of the detector scores' histograms (`_scored_as_false`)
_SCORE_SAMPLES = 10  # sure tracks and one-frame detections needed to learn the histograms
_LOW_QUANTILE = 0.05  # of the sure tracks' scores, below which a one-frame detection scores low
_LINK_WORTH = 3.0  # what a link is worth when the tracker's own links are weighed: the most a
# link that passes the gates can cost (1 for position, 1 for size, 1 for the time hidden)
_KEPT_COST = 1.5  # the most the tracker's own link across a loss costs: half of what it is worth


@dataclass(frozen=True)
class CountingConfig:
    """Thresholds of the counting stage (sizes in box sides: the square root of a box's area)."""

    max_gap: float = 2.0
    """Seconds a tracklet may be hidden and still be continued by a later one."""
    position_gate: float = 0.6
    """Box sides between where a hidden object is expected and where a tracklet starts."""
    position_growth: float = 0.015
    """Box sides the position gate widens per hidden frame (parallax, own motion)."""
    size_ratio: float = 1.5
    """Largest ratio of the box sides at either side of a gap."""
    min_frames: int = DEFAULT_MIN_TRACK_LENGTH
    """Frames from which a track counts on its length (with a mean score >= min_score)."""
    min_score: float = 0.3
    """Mean detector score below which a track never counts."""
    strong_score: float = 0.55
    """Mean score from which a track shorter than min_frames counts (if its motion is steady)."""
    new_score: float = 0.7
    """Mean score from which detections no track holds count as an object (two frames on)."""
    clean_singles: float = 0.3
    """Detections seen in one frame that no track holds, per tracked object, up to which the
    detector is taken to be clean where they are too few (under 10) to judge by their scores:
    then such a detection, alone in its place, is an object."""
    low_singles: float = 0.25
    """Share of those detections (where there are 10 or more) scoring below the 5 % quantile of
    the sure tracks' scores above which the detector is taken to be noisy (its false boxes
    score low), however many there are per tracked object."""
    alone: float = 6.0
    """Box sides (camera-compensated) from every tracked object's rows within `max_gap`, for
    a one-frame detection to be alone in its place."""
    max_jitter: float = 1.0
    """Box sides per frame a short track's camera-compensated velocity may change."""
    relink_after: int = 3
    """Frames a track went without a box, from which the tracker's link across them (the
    object it found again) is weighed against the other links there (0: never): a track
    re-found after a loss may have taken a neighbour, and the stage sees both sides."""
    max_per_frame: int = Detections.max_per_frame
    """Detections a frame the stage reads, the highest-scoring (the tracker's bound)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value, (low, inclusive, high) = getattr(self, f.name), _RANGES[f.name]
            number = isinstance(value, int | float) and not isinstance(value, bool)
            above = number and (value >= low if inclusive else value > low)
            if not (above and value <= high and np.isfinite(value)):
                top = f" and <= {high:g}" if np.isfinite(high) else ""
                bound = f"{'>=' if inclusive else '>'} {low:g}{top}"
                raise ConfigError(f"counting.{f.name} must be a number {bound}, got {value!r}")
        for name in ("min_frames", "max_per_frame", "relink_after"):
            if not isinstance(getattr(self, name), int):
                raise ConfigError(f"counting.{name} must be whole, got {getattr(self, name)!r}")


# Each field's (lowest, whether the lowest is allowed, highest): the values that mean something.
_RANGES = {
    "max_gap": (0.0, False, np.inf),
    "position_gate": (0.0, False, np.inf),
    "position_growth": (0.0, True, np.inf),
    "size_ratio": (1.0, False, np.inf),
    "min_frames": (1, True, np.inf),
    "min_score": (0.0, True, 1.0),
    "strong_score": (0.0, True, 1.0),
    "new_score": (0.0, True, 1.0),
    "clean_singles": (0.0, True, np.inf),
    "low_singles": (0.0, True, 1.0),
    "alone": (0.0, True, np.inf),
    "max_jitter": (0.0, True, np.inf),
    "relink_after": (0, True, np.inf),
    "max_per_frame": (1, True, np.inf),
}


@dataclass(frozen=True)
class _Tracklets:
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


def _centres(rows: np.ndarray) -> np.ndarray:
    return rows[:, 2:4] + rows[:, 4:6] / 2


def _sides(rows: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(rows[:, 4] * rows[:, 5], 1e-12))


def median_steps(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frames t, (K, 2) steps): the median centre step from frame t to t + 1 of the ids seen
    in both, for each t where some id is (MOT rows, any order): the camera's motion over
    objects that stand still."""
    rows = rows[np.lexsort((rows[:, 0], rows[:, 1]))]
    same = (rows[1:, 1] == rows[:-1, 1]) & (rows[1:, 0] == rows[:-1, 0] + 1)
    moved = (_centres(rows[1:]) - _centres(rows[:-1]))[same]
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


def _tracklets(rows: np.ndarray, path: np.ndarray) -> _Tracklets:
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    rows = rows[order]
    ids, starts, lengths = np.unique(rows[:, 1], return_index=True, return_counts=True)
    ends = starts + lengths - 1
    k = np.arange(_END_FRAMES)
    head = np.minimum(starts[:, None] + k, ends[:, None])  # the first rows, in frame order
    tail = np.maximum(ends[:, None] - k[::-1], starts[:, None])  # the last rows, in frame order
    start_size, start_velocity = _end_summary(rows, path, head)
    end_size, end_velocity = _end_summary(rows, path, tail)
    return _Tracklets(
        ids=ids,
        first=rows[starts, 0].astype(np.int64),
        last=rows[ends, 0].astype(np.int64),
        start=_centres(rows[starts]),
        end=_centres(rows[ends]),
        start_size=start_size,
        end_size=end_size,
        start_velocity=start_velocity,
        end_velocity=end_velocity,
        end_span=rows[ends, 0].astype(np.int64) - rows[tail[:, 0], 0].astype(np.int64),
        end_from=_centres(rows[tail[:, 0]]),
    )


def _candidates(
    t: _Tracklets, path: np.ndarray, config: CountingConfig, max_gap: int
) -> tuple[np.ndarray, np.ndarray]:
    """Every (a, b) that may pass the gates: b starts 1..max_gap frames after a ends, near where
    a's end, the camera path and their own velocities put it. Per start frame, a KD-tree of the
    starts there, asked around each end before it with a radius that bounds the position gate
    (the size gate bounds the side; the fastest start there bounds b's share of the motion):
    the same links as trying every pair in time, with work near linear in the tracklets."""
    by_last = np.argsort(t.last, kind="stable")
    last = t.last[by_last]
    speed = np.hypot(*t.start_velocity.T)
    reach = _CAMERA_SLACK * np.sqrt(config.size_ratio) * t.end_size
    pairs_a, pairs_b = [], []
    by_first = np.argsort(t.first, kind="stable")
    frames, at = np.unique(t.first[by_first], return_index=True)
    for frame, starts in zip(frames, np.split(by_first, at[1:]), strict=True):
        ends = by_last[np.searchsorted(last, frame - max_gap) : np.searchsorted(last, frame)]
        if len(ends) == 0:
            continue
        gap = (frame - t.last[ends]).astype(np.float64)
        moved = path[frame] - path[t.last[ends]] + t.end_velocity[ends] * gap[:, None] / 2
        radius = reach[ends] * (config.position_gate + config.position_growth * gap)
        radius += speed[starts].max() * gap / 2
        radius = radius * (1 + 1e-9) + 1e-9  # a link exactly on the gate stays a candidate
        found = spatial.cKDTree(t.start[starts]).query_ball_point(t.end[ends] + moved, radius)
        counts = np.fromiter(map(len, found), np.intp, len(found))
        pairs_a.append(np.repeat(ends, counts))
        pairs_b.append(
            starts[np.concatenate(found).astype(np.intp)] if counts.sum() else starts[:0]
        )
    if not pairs_a:
        return np.empty(0, np.intp), np.empty(0, np.intp)
    a, b = np.concatenate(pairs_a), np.concatenate(pairs_b)
    order = np.lexsort((b, t.first[b], a))  # by end, then by start frame
    return a[order], b[order]


class _Positions:
    """Centres by frame, for the neighbours' offsets across a gap."""

    def __init__(self, rows: np.ndarray) -> None:
        order = np.argsort(rows[:, 0], kind="stable")
        self.frames = rows[order, 0].astype(np.int64)
        self.ids = rows[order, 1]
        self.centres = _centres(rows[order])

    def at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.searchsorted(self.frames, [frame, frame + 1])
        return self.ids[lo:hi], self.centres[lo:hi]


def _layout_error(p: _Positions, t: _Tracklets, a: int, b: int) -> float | None:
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


def _measure(
    t: _Tracklets, path: np.ndarray, config: CountingConfig, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, ...]:
    """(gap, gate, size, position) of the links a -> b: frames hidden, the position gate in
    pixels, and the size and position errors (camera path and motion on either side) in
    units of their gates."""
    gap = (t.first[b] - t.last[a]).astype(np.float64)
    side = np.sqrt(t.end_size[a] * t.start_size[b])
    size = np.abs(np.log(t.start_size[b] / t.end_size[a])) / np.log(config.size_ratio)
    own = (t.end_velocity[a] + t.start_velocity[b]) / 2
    expected = t.end[a] + path[t.first[b]] - path[t.last[a]] + own * gap[:, None]
    gate = side * (config.position_gate + config.position_growth * gap)
    position = np.hypot(*(t.start[b] - expected).T) / gate
    return gap, gate, size, position


def _gated(
    t: _Tracklets, path: np.ndarray, config: CountingConfig, max_gap: int
) -> tuple[np.ndarray, ...]:
    """(a, b, gap, gate, size, position) of the candidate links that pass the size gate and the
    camera path's position gate (with the slack the layout may take back)."""
    a, b = _candidates(t, path, config, max_gap)
    gap, gate, size, position = _measure(t, path, config, a, b)
    keep = (size <= 1) & (position <= _CAMERA_SLACK)
    return tuple(x[keep] for x in (a, b, gap, gate, size, position))


def _link_costs(
    rows: np.ndarray,
    t: _Tracklets,
    path: np.ndarray,
    config: CountingConfig,
    max_gap: int,
    touching: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, cost) of the links that pass every gate: size, then position (camera path and
    motion on either side), then the neighbours' layout where there are neighbours; with
    `touching` (ends, starts), only the links out of those ends or into those starts."""
    a, b, gap, gate, size, position = _gated(t, path, config, max_gap)
    nearest = np.lexsort((position, a))  # per end, its candidates nearest first
    rank = np.arange(len(a)) - np.searchsorted(a[nearest], a[nearest])
    keep = np.sort(nearest[rank < _LINKS_PER_END])
    if touching is not None:
        keep = keep[np.isin(a[keep], touching[0]) | np.isin(b[keep], touching[1])]
    a, b, gap, gate, size, position = (x[keep] for x in (a, b, gap, gate, size, position))
    positions = _Positions(rows)
    for i in range(len(a)):
        layout = _layout_error(positions, t, int(a[i]), int(b[i]))
        if layout is not None:
            position[i] = layout / gate[i]
    keep = position <= 1
    cost = position**2 + size**2 + gap / max_gap
    return a[keep], b[keep], cost[keep]


def _gap_frames(config: CountingConfig, frame_rate: float) -> int:
    """`max_gap` in frames (at least one)."""
    return max(1, round(config.max_gap * frame_rate))


def link_tracklets(
    rows: np.ndarray,
    *,
    frame_rate: float,
    config: CountingConfig | None = None,
    path: np.ndarray | None = None,
) -> dict[float, float]:
    """Old id -> the id of the first tracklet of its chain, for every id that continues another:
    the min-cost chain cover of the links that pass the gates (ends -> later starts). `path`
    (as from `camera_path`, to the rows' last frame) defaults to the rows' own."""
    config = config if config is not None else CountingConfig()
    rows = np.asarray(rows, dtype=np.float64)
    if len(rows) == 0:
        return {}
    path = camera_path(rows) if path is None else path
    t = _tracklets(rows, path)
    a, b, cost = _link_costs(rows, t, path, config, _gap_frames(config, frame_rate))
    return _chains(t, *_assign(a, b, cost, len(t.ids)))


def _assign(
    a: np.ndarray, b: np.ndarray, cost: np.ndarray, n: int, worth: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The links (ends a -> starts b, of n tracklets) an assignment keeps, one per end and
    per start, solved per group of tracklets that candidate links join (small, independent):
    the most links at the least cost, or with `worth`, the links worth most (each worth
    `worth` less its cost), which gives up two links for one that is clearly better."""
    if len(a) == 0:
        return a, b
    _, group = connected_components(coo_array((cost, (a, b + n)), shape=(2 * n, 2 * n)))
    chosen_a, chosen_b = [], []
    ga = group[a]
    by_group = np.argsort(ga, kind="stable")  # each group's links, in their order
    for mine in np.split(by_group, np.flatnonzero(np.diff(ga[by_group])) + 1):
        ends, a_local = np.unique(a[mine], return_inverse=True)
        starts, b_local = np.unique(b[mine], return_inverse=True)
        matrix = np.full((len(ends), len(starts)), np.inf)
        matrix[a_local, b_local] = cost[mine]
        if worth is None:
            r, c = linear_sum_assignment(np.where(np.isfinite(matrix), matrix, 1e9))
            ok = np.isfinite(matrix[r, c])
        else:  # no link is worth nothing: a pair without one is as good as unmatched
            gain = np.where(np.isfinite(matrix), matrix - worth, 0.0)
            r, c = linear_sum_assignment(gain)
            ok = gain[r, c] < 0
        chosen_a.append(ends[r[ok]])
        chosen_b.append(starts[c[ok]])
    return np.concatenate(chosen_a), np.concatenate(chosen_b)


def _chains(t: _Tracklets, la: np.ndarray, lb: np.ndarray) -> dict[float, float]:
    """Old id -> the id of the first tracklet of its chain, for every id the links (la ->
    lb, tracklet indices) make continue another."""
    return _heads(t, _linked(len(t.ids), la, lb)) if len(la) else {}


def _linked(n: int, la: np.ndarray, lb: np.ndarray) -> np.ndarray:
    """The chain of each of n tracklets that the links la -> lb (indices) join."""
    return connected_components(coo_array((np.ones(len(la)), (la, lb)), shape=(n, n)))[1]


def _heads(t: _Tracklets, chain: np.ndarray) -> dict[float, float]:
    """Old id -> the id of its `chain`'s first tracklet, for every id that is not first (the
    tracklets of a chain never share a frame, so each chain has one first)."""
    first = np.full(len(chain), np.iinfo(np.int64).max)
    np.minimum.at(first, chain, t.first)
    heads = np.flatnonzero(t.first == first[chain])
    head = np.empty(len(chain), np.intp)
    head[chain[heads]] = heads
    moved = head[chain] != np.arange(len(chain))
    return dict(zip(t.ids[moved].tolist(), t.ids[head[chain[moved]]].tolist(), strict=True))


def _split_at_losses(rows: np.ndarray, after: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, kept): `rows` (a copy) with each track cut where it has no row for `after`
    frames or more (the tracker lost its object and found it again), a part after a cut under
    a new id above the rows' ids; and the (K, 2) ids (part, next part) of the tracker's links
    across those losses."""
    rows = rows.copy()
    if after <= 0 or len(rows) == 0:
        return rows, np.empty((0, 2))
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    ids, frames = rows[order, 1], rows[order, 0]
    cut = np.r_[False, (ids[1:] == ids[:-1]) & (np.diff(frames) > after)]
    if not cut.any():
        return rows, np.empty((0, 2))
    parts = np.cumsum(cut)  # cuts so far, over every id: a later part's number
    first = np.r_[True, ids[1:] != ids[:-1]]
    later = parts > np.maximum.accumulate(np.where(first, parts, 0))  # after a cut of its id
    new = np.where(later, ids.max() + parts, ids)
    at = np.flatnonzero(cut)
    rows[order, 1] = new
    return rows, np.column_stack([new[at - 1], new[at]])


def _relink_losses(
    rows: np.ndarray,
    kept: np.ndarray,
    *,
    frame_rate: float,
    config: CountingConfig,
    path: np.ndarray,
) -> dict[float, float]:
    """Old id -> chain id, as `link_tracklets`, for the parts `_split_at_losses` made: each of
    the tracker's links across a loss (`kept`, at its cost, at most _KEPT_COST, whatever the
    gates say) weighed against the links that pass the gates from its part's end or into its
    next part's start, by worth (`_assign`). One fruit that took its neighbour after a leaf
    hid both comes back to its own track where the two swaps fit better than the tracker's
    link. A part a link over it leaves alone is its track's again (`_rejoin`)."""
    t = _tracklets(rows, path)
    max_gap = _gap_frames(config, frame_rate)
    ka, kb = (np.searchsorted(t.ids, kept[:, k]) for k in range(2))
    a, b, cost = _link_costs(rows, t, path, config, max_gap, touching=(ka, kb))
    gap, _, size, position = _measure(t, path, config, ka, kb)
    own = np.minimum(position**2 + size**2 + gap / max_gap, _KEPT_COST)
    a, b, cost = np.r_[a, ka], np.r_[b, kb], np.r_[cost, own]
    first = np.lexsort((cost, b, a))  # each pair once, at its lower cost
    first = first[np.r_[True, (np.diff(a[first]) != 0) | (np.diff(b[first]) != 0)]]
    la, lb = _assign(a[first], b[first], cost[first], len(t.ids), worth=_LINK_WORTH)
    return _rejoin(t, la, lb, ka, kb)


def _drawn_parts(kept: np.ndarray, matched: np.ndarray) -> dict[float, float]:
    """Part id -> the id of the part next to it (before, else after) in its track, for each
    part of `kept` (the tracker's links across its losses) that no `matched` row holds: rows
    drawn across a miss only, which follow the track they were drawn for."""
    alone = set(kept.ravel().tolist()) - set(np.unique(matched).tolist())
    neighbour: dict[float, float] = {}
    for a, b in kept.tolist():
        if b in alone:
            neighbour.setdefault(b, a)
        if a in alone and a not in neighbour:
            neighbour[a] = b
    out = {}
    for part in neighbour:
        seen, to = {part}, neighbour[part]
        while to in neighbour and to not in seen:  # past other such parts, to a matched one
            seen.add(to)
            to = neighbour[to]
        out[part] = to
    return out


def _rejoin(
    t: _Tracklets, la: np.ndarray, lb: np.ndarray, ka: np.ndarray, kb: np.ndarray
) -> dict[float, float]:
    """Old id -> chain id for the links (la -> lb), with each part of a kept link (ka -> kb)
    that they leave alone (no link in or out) back in the chain of its tracker neighbour
    (the part before it, else the part after it) where that chain has nothing in the part's
    frames: a track the relinking drew past one of its parts (a link over it) still owns it."""
    chain = _linked(len(t.ids), la, lb)
    alone = np.bincount(chain, minlength=len(chain))[chain] == 1
    for part, neighbour in np.r_[np.c_[kb, ka], np.c_[ka, kb]].tolist():
        if not alone[part]:
            continue
        members = chain == chain[neighbour]
        if np.any((t.first[members] <= t.last[part]) & (t.last[members] >= t.first[part])):
            continue  # that chain holds another object in this part's frames
        chain[part] = chain[neighbour]
        alone[part] = alone[neighbour] = False
    return _heads(t, chain)


def _strongest(detections: np.ndarray, k: int) -> np.ndarray:
    """The rows of the `k` highest-scoring detections of each frame (all of a frame with
    fewer), by frame."""
    order = np.lexsort((-detections[:, 6], detections[:, 0]))
    frames = detections[order, 0]
    first = np.searchsorted(frames, frames)  # each row's frame starts here
    return order[np.arange(len(order)) - first < k]


def _overlaps(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of `a` (MOT rows): the row of `b` in its frame it overlaps most (-1: none
    there), and that IoU."""
    from croptrack.association import iou_distance
    from croptrack.io.mot import frame_index, tlwh_to_xyxy

    best, iou = np.full(len(a), -1, np.intp), np.zeros(len(a))
    others = frame_index(b[:, 0])
    for frame, i in frame_index(a[:, 0]).items():
        j = others.get(frame)
        if j is not None:
            overlap = 1.0 - iou_distance(tlwh_to_xyxy(a[i, 2:6]), tlwh_to_xyxy(b[j, 2:6]))
            best[i], iou[i] = j[overlap.argmax(axis=1)], overlap.max(axis=1)
    return best, iou


def _unexplained(rows: np.ndarray, detections: np.ndarray) -> np.ndarray:
    """The detections no track box covers (IoU < _EXPLAINED in their frame) as one-row
    tracklets of new ids above `rows`' (10 MOT columns): objects the tracker never confirmed."""
    free = np.flatnonzero(_overlaps(detections, rows)[1] < _EXPLAINED)
    out = np.full((len(free), 10), -1.0)
    out[:, [0, *range(2, 7)]] = detections[free][:, [0, 2, 3, 4, 5, 6]]
    out[:, 1] = rows[:, 1].max(initial=0) + 1 + np.arange(len(out))
    return out


def _evidence(
    rows: np.ndarray,
    tracked: np.ndarray,
    path: np.ndarray,
    config: CountingConfig,
    last_frame: float,
    window: int,
    looks: np.ndarray | None = None,
) -> np.ndarray:
    """Per id of `rows` (sorted), whether it counts: `tracked` rows (the tracker's) in at least
    min_frames frames with a score above the floor, or else a strong mean score and a steady
    camera-compensated motion. Detections the tracker left add no length (false boxes a few
    seconds apart chain up as easily as a hidden object's); an id with only those counts by
    the second rule alone, with new_score, from two frames on, or from one in `last_frame`
    (the video's end cut short what would have been its second) or, with a clean detector
    (`_clean`), where `_alone`. With a noisy one, a track not surely an object counts
    only if its scores (and, with `looks`, each row's appearance where there are frames) are
    not `_scored_as_false`."""
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    rows = rows[order]
    ids, label, frames = np.unique(rows[:, 1], return_inverse=True, return_counts=True)
    held = np.bincount(label, weights=tracked[order])  # rows the tracker held
    own = held > 0
    score = np.bincount(label, weights=rows[:, 6]) / frames
    place = _centres(rows) - path[rows[:, 0].astype(np.int64)]
    dt = np.maximum(np.diff(rows[:, 0]), 1)[:, None]
    velocity = np.diff(place, axis=0) / dt
    steady = label[2:] == label[:-2]  # three rows of one id
    change = np.hypot(*(velocity[1:] - velocity[:-1]).T) / _sides(rows[1:-1])
    jitter = np.zeros(len(ids))
    if steady.any():
        known = np.unique(label[2:][steady])
        jitter[known] = ndimage.median(change[steady], labels=label[2:][steady], index=known)
    long = (held >= config.min_frames) & (score >= config.min_score)
    steady = jitter <= config.max_jitter
    strong = steady & np.where(own, score >= config.strong_score, score >= config.new_score)
    once = ~own & (frames == 1)
    sure = own & (held >= _SURE_FRAMES)
    clean = _clean(rows[:, 6], label, own, sure, once, config)  # the detector, by its lone boxes
    cut = rows[np.r_[label[1:] != label[:-1], True], 0] >= last_frame  # its last row, last
    if clean:
        cut |= _alone(rows, label, own, once, place, config.alone, window)
    counts = long | strong & (own | (frames >= 2) | cut)
    if not clean:  # a track that scores as this detector's false boxes do is one of them
        likeness = None if looks is None else _likeness(looks[order], sure[label])
        counts &= sure | ~_scored_as_false(rows[:, 6], label, sure, once, likeness)
    return counts


def _likeness(looks: np.ndarray, sure_rows: np.ndarray) -> np.ndarray | None:
    """Per row, the cosine similarity (clipped to 0-1) of its appearance `looks` (NaN: none)
    to the mean appearance of the `sure_rows` (objects); None without such rows."""
    seen = ~np.isnan(looks).any(axis=1)
    unit = np.where(seen[:, None], looks, np.float32(0.0))  # float32: 144 bytes a row
    unit /= np.maximum(np.linalg.norm(unit, axis=1, keepdims=True), np.float32(1e-12))
    if not (seen & sure_rows).any():
        return None
    mean = unit[seen & sure_rows].mean(axis=0)
    like = np.clip(unit @ (mean / max(float(np.linalg.norm(mean)), 1e-12)), 0.0, 1.0)
    return np.where(seen, like, np.nan)


def _clean(
    scores: np.ndarray,
    label: np.ndarray,
    own: np.ndarray,
    sure: np.ndarray,
    once: np.ndarray,
    config: CountingConfig,
) -> bool:
    """Whether the detector is clean, judged by its lone boxes (`once`: one-frame detections
    no track holds): by how they score where there are enough of them and of `sure` tracks to
    tell (at most `low_singles` of them below the `_LOW_QUANTILE` of the sure tracks' scores),
    else by how many there are per tracked object (at most `clean_singles`).

    A clean detector's lone boxes are objects glimpsed once or a tracked object's boxes
    mislocalised, and they score as its objects do; a noisy one's are mostly false, and score
    lower. How many there are does not tell them apart: on aiwei_1 at 10 fps, levels B-D (no
    false box), 0.17-0.22 lone boxes per tracked object, on rendered grapes at level R (11 %
    false boxes) 0.24 and 0.31; a dense herd under a fast drone at 7.5 fps (no false box,
    animals in view for a few frames) 0.4. Their scores do (measured on the 30 field and walker
    sets, 2026-12-24): below the sure tracks' 5 % quantile lie 0.00-0.10 of the lone boxes of
    every set without false boxes, 0.42-0.69 of those of every set with them (levels A and R).
    """
    if sure.sum() < _SCORE_SAMPLES or once.sum() < _SCORE_SAMPLES:
        return bool(once.sum() <= config.clean_singles * own.sum())  # too few to judge scores
    floor = np.quantile(scores[sure[label]], _LOW_QUANTILE)
    return float(np.mean(scores[once[label]] < floor)) <= config.low_singles


def _score_density(bins: np.ndarray) -> np.ndarray:
    """The density of each score bin in `bins`: the counts spread a quarter to either neighbour
    (scores are continuous: objects seen at 0.9 are as likely at 0.85), then Jeffreys' prior
    (half a sample in every bin), so that how sure a share is grows with the samples behind it.

    A video's one-frame detections are a few dozen (rendered grapes at level R: 13 and 17)
    against thousands of tracked rows; a fixed tenth of uniform (before 2026-12-24) let the
    bins a dozen false boxes happened to miss say "object" as loudly as the objects' own
    bins do. Measured over the four level R sets: false objects counted 66 -> 57 (rendered
    grapes 16 -> 10, aiwei_1 30 fps 28 -> 25), missed 1 more, double 2 fewer, over the 30
    field and walker sets. Without the spread: 51 false and 2 more missed, but a track one bin
    off the objects' scores read as false (objects all at 0.9, a fruit at 0.85)."""
    counts = np.bincount(bins, minlength=_SCORE_BINS).astype(np.float64)
    spread = np.convolve(np.pad(counts, 1, mode="edge"), [0.25, 0.5, 0.25], mode="valid")
    return (spread + 0.5) / (spread.sum() + 0.5 * _SCORE_BINS)


def _scored_as_false(
    scores: np.ndarray,
    label: np.ndarray,
    sure: np.ndarray,
    once: np.ndarray,
    likeness: np.ndarray | None = None,
) -> np.ndarray:
    """Per id, whether its rows' detector scores are likelier under the scores of the
    video's one-frame detections (`once`: a noisy detector's false boxes, mostly) than under
    those of its `sure` tracks (objects): a naive Bayes on 20 score bins, each histogram
    learnt from this video (`_score_density`), even odds. False for every id where either
    has fewer than _SCORE_SAMPLES ids: nothing to learn from.

    A real detector's persistent false boxes (level R: on a leaf, for 2-15 frames, moving with
    the camera as the crops do) are tracked like objects and pass every rule of length and
    motion; they score lower than objects (level R: 0.25-0.95 against 0.55-0.95), and a track
    of them has several such scores. Measured: false objects counted on aiwei_1 level R 61 ->
    24 (seeds 1-3: 35-41 -> 8-16), rendered cotton 10 fps level R 62 -> 19.

    With `likeness` (per row, how much its box looks like the sure tracks' mean, from the
    frames: `looks.DetectionLooks`; NaN: no frame), the same naive Bayes weighs it as a second
    feature of each row, learnt the same way. Measured on the level R sets with frames
    (false objects, 2026-12-24): rendered cotton 18 -> 4, grapes 9 -> 7; held out, grapes at
    seed 8 18 -> 14 (double 7 -> 9), a denser cotton 31 -> 21 (double 10 -> 9, missed 4 -> 3),
    grapes at 10 fps 16 -> 16 (double 3 -> 4, missed 6 -> 8)."""
    if sure.sum() < _SCORE_SAMPLES or once.sum() < _SCORE_SAMPLES:
        return np.zeros(len(sure), dtype=bool)
    evidence = _log_ratio(scores, sure[label], once[label])
    if likeness is not None:  # where there are frames: how much each box looks like the objects
        seen = ~np.isnan(likeness)
        objects, false = sure[label] & seen, once[label] & seen
        if min(objects.sum(), false.sum()) >= _SCORE_SAMPLES:
            evidence[seen] += _log_ratio(likeness[seen], objects[seen], false[seen])
    return np.bincount(label, weights=evidence, minlength=len(sure)) < 0


def _log_ratio(values: np.ndarray, objects: np.ndarray, false: np.ndarray) -> np.ndarray:
    """Per value (0-1), log P(its bin | the `objects` rows' values) - log P(its bin | the
    `false` rows'), each density learnt from this video (`_score_density`)."""
    bins = np.minimum((np.clip(values, 0.0, 1.0) * _SCORE_BINS).astype(np.int64), _SCORE_BINS - 1)
    ratio = np.log(_score_density(bins[objects])) - np.log(_score_density(bins[false]))
    return ratio[bins]


def _alone(
    rows: np.ndarray,
    label: np.ndarray,
    own: np.ndarray,
    once: np.ndarray,
    place: np.ndarray,
    sides: float,
    window: int,
) -> np.ndarray:
    """Per id, whether it is `once` (a one-frame detection) and no row of an `own` id (a
    tracked object) lies within `sides` of its box sides (camera-compensated `place`) within
    `window` frames: nothing counted could be that object seen again.

    Measured on aiwei_1 (real strawberry tracks): with a clean detector (level D), 5 of its 9
    one-frame detections at 30 fps are fruit annotated in one frame, the other 4 lie on fruit
    that are tracked, in frames their track is not in (up to 10 box sides from its nearest
    row); at level A, 863 of 877 are false, and the rule is off (`_clean`)."""
    alone = np.zeros(len(own), dtype=bool)
    mine = own[label]
    single = np.flatnonzero(once[label])
    if len(single) == 0:
        return alone
    alone[label[single]] = True
    if not mine.any():
        return alone
    near = spatial.cKDTree(place[mine]).query_ball_point(
        place[single], sides * _sides(rows[single])
    )
    seen = rows[mine, 0]
    for row, hits in zip(single, near, strict=True):
        if hits and (np.abs(seen[hits] - rows[row, 0]) <= window).any():
            alone[label[row]] = False
    return alone


def _bridged(
    rows: np.ndarray, tracked: np.ndarray, merged: dict[float, float], window: int
) -> dict[float, float]:
    """`merged` with each chain cut before a tracked tracklet that starts more than `window`
    frames after the chain's last tracked row: detections the tracker left may carry a link no
    longer than an object may hide. One link at a time is within the gates, but a noisy
    detector's false boxes, a few frames apart anywhere in the image, chain up into bridges of
    seconds from a walker who left to a newcomer near where they left."""
    if not merged:
        return merged
    ids, label = np.unique(rows[:, 1], return_inverse=True)
    first = np.full(len(ids), np.inf)
    np.minimum.at(first, label, rows[:, 0])
    last = np.zeros(len(ids))
    np.maximum.at(last, label, rows[:, 0])
    own = np.bincount(label, weights=tracked, minlength=len(ids)) > 0
    heads = np.array([merged.get(i, i) for i in ids.tolist()])
    order = np.lexsort((first, heads))  # each chain's tracklets in time order
    heads, first, last, own = heads[order], first[order], last[order], own[order]
    chain = np.r_[True, heads[1:] != heads[:-1]]
    # the chain's last tracked frame before each tracklet: a running maximum within the chain
    # (offset per chain, so that one chain's frames never reach into the next's)
    offset = np.cumsum(chain) * (2.0 * (last.max() + window + 2))
    seen = np.maximum.accumulate(np.where(own, last, -1e9) + offset) - offset
    before = np.r_[-1e9, seen[:-1]]
    before[chain] = -1e9
    # (a chain's tracklets before its first tracked one see the chains before it: below 0)
    cut = own & (before >= 0) & (first - before > window)  # too long unseen: another object
    segment = np.cumsum(chain | cut) - 1
    lead = ids[order][np.flatnonzero(chain | cut)][segment]
    moved = ids[order] != lead
    return dict(zip(ids[order][moved].tolist(), lead[moved].tolist(), strict=True))


def _track_looks(
    rows: np.ndarray, dets: np.ndarray | None, looks: np.ndarray | None
) -> np.ndarray | None:
    """Per row of `rows`, the appearance (`looks`, one per detection of `dets`) of the
    detection it overlaps most in its frame (IoU >= 0.5; NaN: none)."""
    if looks is None or dets is None:
        return None
    looks = np.asarray(looks, dtype=np.float32)
    if looks.ndim != 2 or len(looks) != len(dets):
        raise ValueError(f"looks: {looks.shape} for {len(dets)} detections")
    own, iou = _overlaps(rows, dets)
    return np.where((iou >= 0.5)[:, None], looks[np.maximum(own, 0)], np.nan)


def _relabel(rows: np.ndarray, merged: dict[float, float]) -> None:
    """Each id of `rows` that `merged` maps, replaced in place by its chain's id."""
    ids, label = np.unique(rows[:, 1], return_inverse=True)
    rows[:, 1] = np.array([merged.get(i, i) for i in ids.tolist()])[label]


def count_objects(
    rows: np.ndarray,
    *,
    frame_rate: float,
    detections: np.ndarray | None = None,
    config: CountingConfig | None = None,
    last_frame: int | None = None,
    drawn: np.ndarray | None = None,
    looks: np.ndarray | None = None,
) -> np.ndarray:
    """The rows of the objects a count should hold, one id each (MOT rows in, MOT rows out).

    The tracker's links across its losses are weighed first (`relink_after`: a track cut
    there whose parts the links that fit best join), then tracklets of one object are merged
    (`link_tracklets`; the merged track keeps its first tracklet's id) and tracks whose
    evidence says false are dropped (`CountingConfig`): every id of the result counts as one
    object. `detections` (det.txt rows), where given, add the
    objects the tracker never confirmed: the detections no track covers join the association
    as one-row tracklets, and those that end up in no track count by the short tracks' rule,
    from two frames on (from one in the video's `last_frame`, at least the last frame of
    `rows` and `detections`: an object that came into view there had no second); those that
    joined a track link it but leave it its own (filtered) boxes. Rows are sorted by frame,
    then id. `drawn` marks rows no detection is behind (a track drawn across a detector's
    miss, croptrack.gaps): they weigh nothing here and follow their track's id. `looks`, one
    row per detection (an appearance feature from its frame; NaN where there is none), let a
    noisy detector's false boxes be told from its objects by how they look as well
    (`_scored_as_false`).
    """
    config = config if config is not None else CountingConfig()
    if not (np.isfinite(frame_rate) and frame_rate > 0):
        raise ConfigError(f"frame_rate must be > 0, got {frame_rate!r}")
    rows = np.array(rows, dtype=np.float64)
    if len(rows) == 0:
        return rows.reshape(0, max(rows.shape[-1] if rows.ndim == 2 else 10, 7))
    twice = find_duplicate_ids(rows[:, 0], rows[:, 1])
    if twice is not None:
        frame, track = rows[twice[0], :2]
        raise ValueError(f"rows: id {track:g} appears twice in frame {frame:g}")
    drawn = np.zeros(len(rows), bool) if drawn is None else np.asarray(drawn, dtype=bool)
    if drawn.shape != (len(rows),):
        raise ValueError(f"drawn: {drawn.shape} values for {len(rows)} rows")
    rows, kept = _split_at_losses(rows, config.relink_after)
    extra, rows = rows[drawn], rows[~drawn]
    if len(rows) == 0:  # nothing the tracker matched: nothing to count
        return rows.reshape(0, rows.shape[1])
    ids = rows[:, 1].copy()  # the tracker's, of the rows kept in order below
    dets = None if detections is None or len(detections) == 0 else np.asarray(detections)
    video_end = max(float(rows[:, 0].max()), float(last_frame or 0))  # never before a row
    if dets is not None:
        video_end = max(video_end, float(dets[:, 0].max()))
    tracked = np.ones(len(rows), dtype=bool)
    path = camera_path(rows)
    _relabel(extra, _drawn_parts(kept, rows[:, 1]))  # a part of drawn rows alone: its track's
    kept = kept[np.isin(kept, rows[:, 1]).all(axis=1)]
    if len(kept):
        _relabel(rows, _relink_losses(rows, kept, frame_rate=frame_rate, config=config, path=path))
    if dets is not None:
        strong = _strongest(dets, config.max_per_frame)
        left = _unexplained(rows, dets[strong])
        end = int(left[:, 0].max(initial=0)) + 2  # the camera holds still past the tracks
        path = np.vstack([path, np.repeat(path[-1:], max(end - len(path), 0), axis=0)])
        # runs of them first (a detection missed now and then), then with the tracks
        runs = replace(config, max_gap=_RUN_GAP / frame_rate, position_gate=_RUN_GATE)
        _relabel(left, link_tracklets(left, frame_rate=frame_rate, config=runs, path=path))
        rows = np.vstack([rows[:, :10], left])
        tracked = np.r_[tracked, np.zeros(len(left), dtype=bool)]
    window = _gap_frames(config, frame_rate)
    merged = link_tracklets(rows, frame_rate=frame_rate, config=config, path=path)
    _relabel(rows, _bridged(rows, tracked, merged, window))
    looks = _track_looks(rows, dets, looks)  # each row's, by the detection it overlaps most
    counts = _evidence(rows, tracked, path, config, video_end, window, looks)  # per id, sorted
    _, label = np.unique(rows[:, 1], return_inverse=True)
    # a detection that joined a track linked it, but the track's own rows are its boxes (the
    # tracker's, filtered); an object only detections saw keeps theirs
    kept = counts[label] & (tracked | (np.bincount(label, weights=tracked) == 0)[label])
    if len(extra):  # each drawn row under its track's object, if that counts
        own = kept[: len(ids)]  # the tracker's rows, in their order
        extra = extra[np.isin(extra[:, 1], ids[own])]
        objects = dict(zip(ids[own].tolist(), rows[: len(ids)][own, 1].tolist(), strict=True))
        _relabel(extra, objects)
    rows, extra = rows[kept], extra[:, : rows.shape[1]]
    # a drawn row where its object's chain has a matched row (a coasted end of one tracklet
    # under the start of the next), or another drawn one, gives way: one row an id a frame
    extra = extra[~np.isin(_frame_id_keys(extra), _frame_id_keys(rows))]
    extra = extra[np.sort(np.unique(_frame_id_keys(extra), return_index=True)[1])]
    rows = np.vstack([rows, extra])
    return rows[np.lexsort((rows[:, 1], rows[:, 0]))]


def _frame_id_keys(rows: np.ndarray) -> np.ndarray:
    """One complex number per row, frame + 1j * id: a key for `np.isin`."""
    return rows[:, 0] + 1j * rows[:, 1]
