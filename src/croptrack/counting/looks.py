"""How each detection looks, for the counting stage: a colour histogram of its box in its frame,
and what the looks either side of a link say about it.

A noisy detector's persistent false boxes (a leaf, a shadow) are tracked like objects and score
like them, but they do not look like them: on rendered cotton at level R the mean histogram of
each short counted track that is false has cosine 0.60-0.86 to the mean of the long tracks,
that of each short true one 0.80-0.98 (grapes from a drone: 0.65-0.96 against 0.89-0.99;
2026-12-24). The stage weighs that beside the scores (`evidence._scored_as_false`) where frames
exist. The histograms are the `hsv` embedder's (no model) of one stripe on a 32 x 32 crop, 36
numbers a detection kept as float16: about 1 ms a 1920 x 1080 frame of 22 boxes.

A link across a gap is weighed by its looks too (`link_evidence`): how much likelier the
cosine of the looks at its two ends is under one object's (a tracklet's first looks against
its last, over its whole life) than under two neighbours' (a tracklet's last looks against its
nearest neighbours' first), each learnt from the video itself, as the scores are. Look-alike
crops learn a weak weight by themselves (rendered cotton and grapes: most links within 2 nats,
2026-12-24); where the objects differ, the looks decide between links that fit alike and refuse
one that joins two objects.
"""

from __future__ import annotations

import numpy as np

from croptrack.appearance.hsv import HSVEmbedder
from croptrack.counting.evidence import log_ratio
from croptrack.counting.tracklets import Tracklets, box_centres
from croptrack.io.mot import tlwh_to_xyxy

__all__ = ["LOOK_DIM", "link_evidence", "looks_of"]

_END_LOOKS = 5  # rows at each end of a tracklet whose looks make its end's look
_NEIGHBOURS = 3  # tracklets beside one at its last frame, as two objects' samples
_SAMPLES = 10  # of each kind, below which nothing is learnt


def _histograms() -> HSVEmbedder:
    """The looks' embedder: the `hsv` one's histogram of one stripe of a 32 x 32 crop (it holds
    no state, so one a call costs nothing and no run shares one)."""
    return HSVEmbedder(stripes=1, crop_size="32x32")


LOOK_DIM = _histograms().dim  # numbers in a detection's look


def looks_of(image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(len(boxes), LOOK_DIM) float16: how each detection of this `image`'s frame looks (its
    colour histogram), from its (N, 4) x, y, w, h box."""
    return _histograms().embed(image, tlwh_to_xyxy(boxes)).astype(np.float16)


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


def _end_looks(
    rows: np.ndarray, looks: np.ndarray, t: Tracklets
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(head, tail, own): per tracklet of `t`, the unit mean look of its first and last
    _END_LOOKS rows that have a look (NaN: none), and, for each tracklet with two looks or
    more, the cosine of its first looks to its last (at most _END_LOOKS each, fewer where it
    has fewer than twice that, never the same rows): one object's own change of look from its
    start to its end."""
    seen = ~np.isnan(looks).any(axis=1)
    rows, unit = rows[seen], _unit(looks[seen].astype(np.float64))
    head = np.full((len(t.ids), looks.shape[1]), np.nan)
    tail = head.copy()
    if not len(rows):
        return head, tail, np.zeros(0)
    order = np.lexsort((rows[:, 0], rows[:, 1]))
    ids, starts, counts = np.unique(rows[order, 1], return_index=True, return_counts=True)
    sums = np.vstack([np.zeros((1, unit.shape[1])), np.cumsum(unit[order], axis=0)])
    ends = starts + counts
    k = np.minimum(counts, _END_LOOKS)
    at = np.searchsorted(t.ids, ids)
    head[at] = _unit(sums[starts + k] - sums[starts])
    tail[at] = _unit(sums[ends] - sums[ends - k])
    half = np.minimum(counts // 2, _END_LOOKS)[counts >= 2]
    s, e = starts[counts >= 2], ends[counts >= 2]
    own = np.sum(_unit(sums[s + half] - sums[s]) * _unit(sums[e] - sums[e - half]), axis=1)
    return head, tail, own


def _neighbours_looks(
    rows: np.ndarray, t: Tracklets, head: np.ndarray, tail: np.ndarray
) -> np.ndarray:
    """Cosines of each tracklet's last look to the first looks of the _NEIGHBOURS tracklets
    nearest it in its last frame: two objects a link could mistake for one."""
    known = ~np.isnan(head[:, 0])
    by_frame = np.argsort(rows[:, 0], kind="stable")
    frames = rows[by_frame, 0]
    centres = box_centres(rows[by_frame])
    other = np.searchsorted(t.ids, rows[by_frame, 1])
    out = []
    for frame in np.unique(t.last[known]):
        mine = np.flatnonzero(known & (t.last == frame))
        lo, hi = np.searchsorted(frames, [frame, frame + 1])
        there = other[lo:hi][known[other[lo:hi]]]
        if len(there) < 2:
            continue
        where = centres[lo:hi][known[other[lo:hi]]]
        far = np.linalg.norm(t.end[mine][:, None] - where[None], axis=2)
        far[there[None] == mine[:, None]] = np.inf  # not itself
        near = np.argsort(far, axis=1)[:, :_NEIGHBOURS]
        ok = np.isfinite(np.take_along_axis(far, near, axis=1))
        cos = np.einsum("id,ikd->ik", tail[mine], head[there[near]])
        out.append(cos[ok])
    return np.concatenate(out) if out else np.zeros(0)


def link_evidence(
    rows: np.ndarray, t: Tracklets, looks: np.ndarray, a: np.ndarray, b: np.ndarray
) -> np.ndarray | None:
    """Per link a -> b (tracklet indices of `t`, made from `rows`), log P(c | one object) - log
    P(c | two neighbours), where c is the cosine of a's last looks to b's first (`looks`: one
    per row, NaN where there is none); 0 where either end has no look. Each density is learnt
    from the video (`evidence.log_ratio`, on the cosines' ranks among both kinds of samples);
    None where either kind has fewer than _SAMPLES: nothing to learn from."""
    head, tail, same = _end_looks(rows, looks, t)
    other = _neighbours_looks(rows, t, head, tail)
    if min(len(same), len(other)) < _SAMPLES:
        return None
    pool = np.sort(np.r_[same, other])
    link = np.sum(tail[a] * head[b], axis=1)
    known = ~np.isnan(link)
    rank = np.searchsorted(pool, np.r_[same, other, link[known]]) / len(pool)
    kind = np.repeat([0, 1, 2], [len(same), len(other), int(known.sum())])
    evidence = np.zeros(len(a))
    evidence[known] = log_ratio(rank, kind == 0, kind == 1)[kind == 2]
    return evidence
