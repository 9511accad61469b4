"""Joining the tracklets that are one object: one global assignment of track ends to later
track starts (a min-cost chain cover, solved with SciPy per group of tracklets that could be
linked), gated by the box size, the time hidden, the camera's path and the motion on either
side, and the neighbours' layout. Where the tracker lost an object and found it again, its link
across the loss is weighed against the others there: a fruit re-found after a leaf hid it may
be its neighbour.
"""

from __future__ import annotations

import numpy as np
from scipy import spatial
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components

from croptrack.config import Refinds
from croptrack.counting.config import CountingConfig
from croptrack.counting.looks import link_evidence
from croptrack.counting.tracklets import Positions, Tracklets, camera_path, layout_error, tracklets
from croptrack.crossings import rescaled

__all__ = [
    "bridged",
    "drawn_parts",
    "gap_frames",
    "link_tracklets",
    "rejoin",
    "relink_losses",
    "split_at_losses",
]

_CAMERA_SLACK = 3.0  # position gates the camera path may be off where neighbours judge (parallax)
_LINKS_PER_END = 8  # the nearest candidates of a track end that the neighbours' layout judges
_LINK_WORTH = 3.0  # what a link is worth when the tracker's own links are weighed: the most a
# link that passes the gates can cost (1 for position, 1 for size, 1 for the time hidden)
_KEPT_COST = 1.5  # the most the tracker's own link across a loss costs: half of what it is worth


def _candidates(
    t: Tracklets, path: np.ndarray, config: CountingConfig, max_gap: int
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


def _measure(
    t: Tracklets, path: np.ndarray, config: CountingConfig, a: np.ndarray, b: np.ndarray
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
    t: Tracklets, path: np.ndarray, config: CountingConfig, max_gap: int, frame_rate: float
) -> tuple[np.ndarray, ...]:
    """(a, b, gap, gate, size, position) of the candidate links that pass the size gate and the
    camera path's position gate (with the slack the layout may take back)."""
    a, b = _candidates(t, path, config, max_gap)
    gap, gate, size, position = _measure(t, path, config, a, b)
    keep = (size <= 1) & (position <= _CAMERA_SLACK)
    keep &= ~_rescaled(t, config, a, b, gap, frame_rate)
    return tuple(x[keep] for x in (a, b, gap, gate, size, position))


def _rescaled(
    t: Tracklets,
    config: CountingConfig,
    a: np.ndarray,
    b: np.ndarray,
    gap: np.ndarray,
    frame_rate: float,
) -> np.ndarray:
    """Links a -> b across a second or more hidden (`Refinds.after` frames at 30 fps) whose box
    changed scale by `rescaled` (`crossings.rescaled`, the tracker's re-find test)."""
    if not config.rescaled:
        return np.zeros(len(a), bool)
    change = t.start_shape[b] - t.end_shape[a]
    second = gap >= frame_rate * Refinds.after / 30
    return second & rescaled(change, config.rescaled, Refinds.scale)


def _link_costs(
    rows: np.ndarray,
    t: Tracklets,
    path: np.ndarray,
    config: CountingConfig,
    max_gap: int,
    frame_rate: float,
    touching: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, cost) of the links that pass every gate: size, then position (camera path and
    motion on either side), then the neighbours' layout where there are neighbours (from one
    frame to the next, the better of the two), and between two measured tracklets
    `measured_cost`; with `touching` (ends, starts), only the links out of those ends or into
    those starts."""
    a, b, gap, gate, size, position = _gated(t, path, config, max_gap, frame_rate)
    nearest = np.lexsort((position, a))  # per end, its candidates nearest first
    rank = np.arange(len(a)) - np.searchsorted(a[nearest], a[nearest])
    keep = np.sort(nearest[rank < _LINKS_PER_END])
    if touching is not None:
        keep = keep[np.isin(a[keep], touching[0]) | np.isin(b[keep], touching[1])]
    a, b, gap, gate, size, position = (x[keep] for x in (a, b, gap, gate, size, position))
    positions = Positions(rows)
    # from one frame to the next the camera's path is measured (the median step of the tracks
    # in both), not carried across a gap; out of an end of fewer than 3 rows, the layout's
    # neighbours are chosen without a motion to choose them by: there either judge may pass a
    # link, the camera's path under `unmeasured_gate` where the end is such an end
    either = np.where(gap <= 1, np.inf, np.where(t.measured[a], 0.0, config.unmeasured_gate))
    for i in range(len(a)):
        layout = layout_error(positions, t, int(a[i]), int(b[i]))
        if layout is None:
            continue
        judged = layout / gate[i]
        position[i] = min(position[i], judged) if position[i] < either[i] else judged
    cost = position**2 + size**2 + gap / max_gap
    keep = (position <= 1) & ~(t.measured[a] & t.measured[b] & (cost > config.measured_cost))
    return a[keep], b[keep], cost[keep]


def _weigh_by_looks(
    rows: np.ndarray,
    t: Tracklets,
    config: CountingConfig,
    links: tuple[np.ndarray, np.ndarray, np.ndarray],
    looks: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The links (a, b, cost) with each cost lowered by `look_weight` times the nats by which
    the looks either side say one object (`link_evidence`; raised where they say two), and
    those they say two by `look_veto` or more refused; as they are without `looks` (per row,
    NaN: none) or where the video has too few to learn from."""
    a, b, cost = links
    evidence = None if looks is None else link_evidence(rows, t, looks, a, b)
    if evidence is None:
        return a, b, cost
    keep = evidence > -config.look_veto
    return a[keep], b[keep], (cost - config.look_weight * evidence)[keep]


def gap_frames(config: CountingConfig, frame_rate: float) -> int:
    """`max_gap` in frames (at least one)."""
    return max(1, round(config.max_gap * frame_rate))


def link_tracklets(
    rows: np.ndarray,
    *,
    frame_rate: float,
    config: CountingConfig | None = None,
    path: np.ndarray | None = None,
    looks: np.ndarray | None = None,
) -> dict[float, float]:
    """Old id -> the id of the first tracklet of its chain, for every id that continues another:
    the min-cost chain cover of the links that pass the gates (ends -> later starts). `path`
    (as from `camera_path`, to the rows' last frame) defaults to the rows' own; `looks` (one
    per row, NaN where there is none: each row's appearance from its frame) weigh the links
    by how each side looks."""
    config = config if config is not None else CountingConfig()
    rows = np.asarray(rows, dtype=np.float64)
    if len(rows) == 0:
        return {}
    path = camera_path(rows) if path is None else path
    t = tracklets(rows, path)
    links = _link_costs(rows, t, path, config, gap_frames(config, frame_rate), frame_rate)
    a, b, cost = _weigh_by_looks(rows, t, config, links, looks)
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


def _chains(t: Tracklets, la: np.ndarray, lb: np.ndarray) -> dict[float, float]:
    """Old id -> the id of the first tracklet of its chain, for every id the links (la ->
    lb, tracklet indices) make continue another."""
    return _heads(t, _linked(len(t.ids), la, lb)) if len(la) else {}


def _linked(n: int, la: np.ndarray, lb: np.ndarray) -> np.ndarray:
    """The chain of each of n tracklets that the links la -> lb (indices) join."""
    return connected_components(coo_array((np.ones(len(la)), (la, lb)), shape=(n, n)))[1]


def _heads(t: Tracklets, chain: np.ndarray) -> dict[float, float]:
    """Old id -> the id of its `chain`'s first tracklet, for every id that is not first (the
    tracklets of a chain never share a frame, so each chain has one first)."""
    first = np.full(len(chain), np.iinfo(np.int64).max)
    np.minimum.at(first, chain, t.first)
    heads = np.flatnonzero(t.first == first[chain])
    head = np.empty(len(chain), np.intp)
    head[chain[heads]] = heads
    moved = head[chain] != np.arange(len(chain))
    return dict(zip(t.ids[moved].tolist(), t.ids[head[chain[moved]]].tolist(), strict=True))


def split_at_losses(rows: np.ndarray, after: int) -> tuple[np.ndarray, np.ndarray]:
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


def relink_losses(
    rows: np.ndarray,
    kept: np.ndarray,
    *,
    frame_rate: float,
    config: CountingConfig,
    path: np.ndarray,
) -> dict[float, float]:
    """Old id -> chain id, as `link_tracklets`, for the parts `split_at_losses` made: each of
    the tracker's links across a loss (`kept`, at its cost, at most _KEPT_COST, whatever the
    gates say) weighed against the links that pass the gates from its part's end or into its
    next part's start, by worth (`_assign`). One fruit that took its neighbour after a leaf
    hid both comes back to its own track where the two swaps fit better than the tracker's
    link. A part a link over it leaves alone is its track's again (`rejoin`)."""
    t = tracklets(rows, path)
    max_gap = gap_frames(config, frame_rate)
    ka, kb = (np.searchsorted(t.ids, kept[:, k]) for k in range(2))
    a, b, cost = _link_costs(rows, t, path, config, max_gap, frame_rate, touching=(ka, kb))
    gap, _, size, position = _measure(t, path, config, ka, kb)
    own = np.minimum(position**2 + size**2 + gap / max_gap, _KEPT_COST)
    a, b, cost = np.r_[a, ka], np.r_[b, kb], np.r_[cost, own]
    first = np.lexsort((cost, b, a))  # each pair once, at its lower cost
    first = first[np.r_[True, (np.diff(a[first]) != 0) | (np.diff(b[first]) != 0)]]
    la, lb = _assign(a[first], b[first], cost[first], len(t.ids), worth=_LINK_WORTH)
    return rejoin(t, la, lb, ka, kb)


def drawn_parts(kept: np.ndarray, matched: np.ndarray) -> dict[float, float]:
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


def rejoin(
    t: Tracklets, la: np.ndarray, lb: np.ndarray, ka: np.ndarray, kb: np.ndarray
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


def bridged(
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
