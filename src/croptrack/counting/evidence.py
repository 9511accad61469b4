"""Which tracks count as objects: on their evidence, not on their length alone.

A track counts from `min_frames` tracker rows, or shorter on a strong mean score and a steady
motion against the camera; detections the tracker never confirmed join as one-row tracklets.
With a noisy detector (judged by its lone boxes' scores), a track not surely an object counts
only if its scores, and where there are frames its looks, are not likelier under the video's
false boxes than under its objects.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage, stats

from croptrack.association import iou_distance
from croptrack.counting.config import CountingConfig
from croptrack.counting.tracklets import box_centres, box_sides
from croptrack.io.mot import frame_index, tlwh_to_xyxy

__all__ = ["counts_by_evidence", "log_ratio", "strongest", "track_looks", "unexplained"]

_EXPLAINED = 0.3  # IoU with a track box from which a detection is that track's
_SURE_FRAMES = 15  # tracker rows from which a track is surely an object (its scores: objects')
_SCORE_BINS = 20  # of the detector scores' histograms (`_scored_as_false`)
_SCORE_SAMPLES = 10  # sure tracks and one-frame detections needed to learn the histograms
_LOW_QUANTILE = 0.05  # of the sure tracks' scores, below which a one-frame detection scores low
_NOISY_CHANCE = 0.05  # below which so many low-scoring lone boxes say the detector is noisy
_BLOCK = 64  # lone boxes whose distances to the tracked rows near them in time are taken at once


def strongest(detections: np.ndarray, k: int) -> np.ndarray:
    """The rows of the `k` highest-scoring detections of each frame (all of a frame with
    fewer), by frame."""
    order = np.lexsort((-detections[:, 6], detections[:, 0]))
    frames = detections[order, 0]
    first = np.searchsorted(frames, frames)  # each row's frame starts here
    return order[np.arange(len(order)) - first < k]


def _overlaps(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of `a` (MOT rows): the row of `b` in its frame it overlaps most (-1: none
    there), and that IoU."""
    best, iou = np.full(len(a), -1, np.intp), np.zeros(len(a))
    others = frame_index(b[:, 0])
    for frame, i in frame_index(a[:, 0]).items():
        j = others.get(frame)
        if j is not None:
            overlap = 1.0 - iou_distance(tlwh_to_xyxy(a[i, 2:6]), tlwh_to_xyxy(b[j, 2:6]))
            best[i], iou[i] = j[overlap.argmax(axis=1)], overlap.max(axis=1)
    return best, iou


def unexplained(
    rows: np.ndarray, detections: np.ndarray, matched: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(tracklets, index): the detections no track box covers (IoU < _EXPLAINED in their
    frame) and no track matched (`matched`, bool per detection: the tracker's own matches,
    whatever its written box overlaps) as one-row tracklets of new ids above `rows`' (10 MOT
    columns), objects the tracker never confirmed, and their rows in `detections`."""
    free = _overlaps(detections, rows)[1] < _EXPLAINED
    if matched is not None:
        free &= ~matched
    free = np.flatnonzero(free)
    out = np.full((len(free), 10), -1.0)
    out[:, [0, *range(2, 7)]] = detections[free][:, [0, 2, 3, 4, 5, 6]]
    out[:, 1] = rows[:, 1].max(initial=0) + 1 + np.arange(len(out))
    return out, free


def counts_by_evidence(
    rows: np.ndarray,
    tracked: np.ndarray,
    path: np.ndarray,
    config: CountingConfig,
    last_frame: float,
    frame_rate: float,
    looks: np.ndarray | None = None,
    at_edge: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(per id of `rows` (sorted) whether it counts, per row (in the given order) whether its
    box is its object's by its evidence: every row with a clean detector (`_clean`), with a
    noisy one those whose score is likelier an object's than a false box's (`_scored_as_false`'s
    histograms; none where there are too few to learn from)).
    An id counts from `tracked` rows (the tracker's) in at least
    min_frames frames with a score above the floor, or else a strong mean score and a steady
    camera-compensated motion. Detections the tracker left add no length (false boxes a few
    seconds apart chain up as easily as a hidden object's); an id with only those counts by
    the second rule alone, with new_score, from two frames on, or from one in `last_frame`
    (the video's end cut short what would have been its second) or, with a clean detector
    (`_clean`), where `_alone` among the tracked rows within `alone_within` seconds (within
    `edge_alone` box sides where the row is `at_edge`: the frame's edge cuts it); with a noisy
    one, where alone and its score `lone_evidence` nats likelier an object's than a false
    box's. With a noisy one, a track not surely an object counts only if its scores (and, with
    `looks`, each row's appearance where there are frames) are not `_scored_as_false`, and one
    with fewer than `confirmed` tracked rows is judged as the detections the tracker left (the
    detector itself is judged on the longer ones)."""
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    rows = rows[order]
    ids, label, frames = np.unique(rows[:, 1], return_inverse=True, return_counts=True)
    held = np.bincount(label, weights=tracked[order])  # rows the tracker held
    # the detector is judged on the tracks the tracker confirmed; with a noisy one, a shorter
    # track (a live loop shows one from its first match) is judged as the boxes no track holds
    own = held >= config.confirmed
    sure = held >= _SURE_FRAMES
    clean = _clean(rows[:, 6], label, own, sure, ~own & (frames == 1), config)
    if clean:  # its short tracks are objects the tracker glimpsed
        own = held > 0
    score = np.bincount(label, weights=rows[:, 6]) / frames
    place = box_centres(rows) - path[rows[:, 0].astype(np.int64)]
    dt = np.maximum(np.diff(rows[:, 0]), 1)[:, None]
    velocity = np.diff(place, axis=0) / dt
    steady = label[2:] == label[:-2]  # three rows of one id
    change = np.hypot(*(velocity[1:] - velocity[:-1]).T) / box_sides(rows[1:-1])
    jitter = np.zeros(len(ids))
    if steady.any():
        known = np.unique(label[2:][steady])
        jitter[known] = ndimage.median(change[steady], labels=label[2:][steady], index=known)
    long = (held >= config.min_frames) & (score >= config.min_score)
    steady = jitter <= config.max_jitter
    strong = steady & np.where(own, score >= config.strong_score, score >= config.new_score)
    once = ~own & (frames == 1)
    cut = rows[np.r_[label[1:] != label[:-1], True], 0] >= last_frame  # its last row, last
    near = max(1, round(config.alone_within * frame_rate))  # frames
    alone = _alone(rows, label, own, once, place, config.alone, near)
    if at_edge is not None:  # glimpsed as it entered or left the view
        edge = np.zeros(len(ids), dtype=bool)
        edge[label[at_edge[order]]] = True
        alone |= _alone(rows, label, own, once & edge, place, config.edge_alone, near)
    counts = long | strong & (own | (frames >= 2) | cut | clean & alone)
    likely = np.full(len(rows), clean)
    if not clean and min(sure.sum(), once.sum()) >= _SCORE_SAMPLES:  # enough to learn from
        # per row, whether its score is likelier an object's (> 0) or a false box's; a track
        # that scores as this detector's false boxes do is one of them
        scored = log_ratio(rows[:, 6], sure[label], once[label])
        # its lone boxes are mostly false: one alone in its place is an object where its
        # score says so plainly
        plain = np.bincount(label, weights=scored, minlength=len(ids)) >= config.lone_evidence
        counts |= strong & alone & plain
        likeness = None if looks is None else _likeness(looks[order], sure[label])
        counts &= sure | ~_scored_as_false(scored, label, sure, once, likeness)
        likely[order] = scored >= 0
    return counts, likely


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
    Fewer than 10 lone boxes still make it noisy where a clean one's (at most `low_singles`
    below) would score that low under 5 % of the time (a one-sided binomial test): your own
    loop's tracks of rendered grapes at level R left 9, 6 of them below (1.0 %; 2026-12-25).
    """
    few = bool(once.sum() <= config.clean_singles * own.sum())  # by how many there are
    if sure.sum() < _SCORE_SAMPLES or not once.any():
        return few
    low = scores[once[label]] < np.quantile(scores[sure[label]], _LOW_QUANTILE)
    if len(low) >= _SCORE_SAMPLES:
        return float(np.mean(low)) <= config.low_singles
    # too few to learn from, but so many low that a clean detector's would score so seldom
    noisy = stats.binom.sf(low.sum() - 1, len(low), config.low_singles) < _NOISY_CHANCE
    return few and not noisy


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
    scored: np.ndarray,
    label: np.ndarray,
    sure: np.ndarray,
    once: np.ndarray,
    likeness: np.ndarray | None = None,
) -> np.ndarray:
    """Per id, whether its rows' detector scores are likelier under the scores of the
    video's one-frame detections (`once`: a noisy detector's false boxes, mostly) than under
    those of its `sure` tracks (objects): a naive Bayes on 20 score bins, each histogram
    learnt from this video (`_score_density`), even odds; `scored` is each row's log ratio of
    the two (`log_ratio`), learnt from at least _SCORE_SAMPLES ids of each.

    A real detector's persistent false boxes (level R: on a leaf, for 2-15 frames, moving with
    the camera as the crops do) are tracked like objects and pass every rule of length and
    motion; they score lower than objects (level R: 0.25-0.95 against 0.55-0.95), and a track
    of them has several such scores. Measured: false objects counted on aiwei_1 level R 61 ->
    24 (seeds 1-3: 35-41 -> 8-16), rendered cotton 10 fps level R 62 -> 19.

    With `likeness` (per row, how much its box looks like the sure tracks' mean, from the
    frames: `looks.looks_of`; NaN: no frame), the same naive Bayes weighs it as a second
    feature of each row, learnt the same way. Measured on the level R sets with frames
    (false objects, 2026-12-24): rendered cotton 18 -> 4, grapes 9 -> 7; held out, grapes at
    seed 8 18 -> 14 (double 7 -> 9), a denser cotton 31 -> 21 (double 10 -> 9, missed 4 -> 3),
    grapes at 10 fps 16 -> 16 (double 3 -> 4, missed 6 -> 8)."""
    evidence = scored.copy()
    if likeness is not None:  # where there are frames: how much each box looks like the objects
        seen = ~np.isnan(likeness)
        objects, false = sure[label] & seen, once[label] & seen
        if min(objects.sum(), false.sum()) >= _SCORE_SAMPLES:
            evidence[seen] += log_ratio(likeness[seen], objects[seen], false[seen])
    return np.bincount(label, weights=evidence, minlength=len(sure)) < 0


def log_ratio(values: np.ndarray, objects: np.ndarray, false: np.ndarray) -> np.ndarray:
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
    by_frame = np.argsort(rows[mine, 0], kind="stable")
    seen, where = rows[mine, 0][by_frame], place[mine][by_frame]
    reach = sides * box_sides(rows[single])
    # per block of lone boxes of one frame, the tracked rows within `window` frames of it
    # (memory: the block times those rows, whatever `sides` is)
    frames = rows[single, 0]
    order = np.argsort(frames, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(frames[order]) != 0])
    for block in np.split(order, starts[1:]):
        f = frames[block[0]]
        lo = int(np.searchsorted(seen, f - window, side="left"))
        hi = int(np.searchsorted(seen, f + window, side="right"))
        if lo == hi:
            continue
        for part in np.array_split(block, -(-len(block) // _BLOCK)):
            far = np.linalg.norm(place[single[part]][:, None] - where[None, lo:hi], axis=2)
            near = (far <= reach[part][:, None]).any(axis=1)
            alone[label[single[part][near]]] = False
    return alone


def track_looks(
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
