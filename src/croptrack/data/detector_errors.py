"""A real detector's correlated errors, drawn from ground truth (the noise protocol's level R).

The paper's levels drop and add boxes independently per frame. A real detector errs in
runs: the same fruit is missed for a streak of frames, a second partial box sits on one
object, one box covers two touching neighbours, and a false box persists on a leaf for
several frames. Those are what break identities, so level R draws them, with rates measured
from real detectors' output (docs/noise.md says how).

Every count is a rate times the number of ground-truth rows (or neighbour pairs), so the
work and the output grow with the rows and never with a number in an option.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Real
from typing import NamedTuple

import numpy as np

from croptrack.errors import ConfigError

__all__ = [
    "MAX_RUN",
    "DetectorErrors",
    "ExtraBoxes",
    "check_range",
    "degrade",
    "is_number",
    "jitter_boxes",
    "uniform",
]

# Mean lengths (frames) of the longer miss streaks and false-box runs are at most MAX_RUN.
MAX_RUN = 1000.0


def is_number(value: object) -> bool:
    """A finite real that is not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def check_range(name: str, value: tuple[float, float]) -> None:
    """Ranges are (low, high) with 0 <= low <= high <= 1."""
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a (low, high) pair, got {value!r}") from None
    if not (0.0 <= low <= high <= 1.0):
        raise ConfigError(f"{name} must satisfy 0 <= low <= high <= 1, got ({low:g}, {high:g})")


def _check(name: str, value: object, low: float, high: float) -> None:
    if not (is_number(value) and low <= value <= high):
        raise ConfigError(f"{name} must be in [{low:g}, {high:g}], got {value!r}")


@dataclass(frozen=True)
class DetectorErrors:
    """Correlated errors of a detector, on top of NoiseParams' independent ones.

    miss_rate: fraction of each track's boxes that fall in miss streaks (at most 0.9, and
        reached while the visible gaps between streaks average one frame or more).
    miss_single, miss_run: streak lengths; a share `miss_single` of the streaks is one
        frame long, the rest are 1 + geometric frames with mean `miss_run` (> 1).
    dup_rate: duplicate boxes per kept box; a duplicate is its source shifted along x or y
        so that its IoU with the source is uniform in `dup_iou` (a detector's NMS removes
        closer twins).
    merge_rate: of the neighbour pairs in a frame (union box area at most `merge_ratio`
        times the sum of the two areas: touching objects), the share seen as one box, the
        union box; each part of a merged pair is then missed with probability `merge_drop`.
    false_rate: persistent false boxes per ground-truth box; they come in runs (lengths as
        for misses: `false_single`, `false_run`), each run placed at random in the image in
        its first frame and then moving with a randomly chosen ground-truth track (a leaf
        beside a fruit moves with the camera as the fruit does).
    core_sigma: every kept box is jittered by this fraction of its size (centre) and by
        log-normal factors of this sigma (width, height): a detector never returns the
        annotator's box, while NoiseParams' ln_prob / centre_sigma give its larger errors.
    dup_score, merge_score: uniform score ranges of duplicates and merged boxes (false
        boxes use NoiseParams.false_score).
    """

    miss_rate: float = 0.0
    miss_single: float = 0.5
    miss_run: float = 2.0
    dup_rate: float = 0.0
    dup_iou: tuple[float, float] = (0.3, 0.5)
    merge_rate: float = 0.0
    merge_ratio: float = 1.2
    merge_drop: float = 0.0
    false_rate: float = 0.0
    false_single: float = 0.5
    false_run: float = 2.0
    core_sigma: float = 0.0
    dup_score: tuple[float, float] = (0.25, 0.85)
    merge_score: tuple[float, float] = (0.25, 0.65)

    def __post_init__(self) -> None:
        _check("miss_rate", self.miss_rate, 0.0, 0.9)
        for name in ("miss_single", "false_single", "merge_rate", "merge_drop"):
            _check(name, getattr(self, name), 0.0, 1.0)
        for name in ("miss_run", "false_run"):
            value = getattr(self, name)
            if not (is_number(value) and 1.0 < value <= MAX_RUN):
                raise ConfigError(f"{name} must be in (1, {MAX_RUN:g}], got {value!r}")
        _check("dup_rate", self.dup_rate, 0.0, 1.0)
        _check("false_rate", self.false_rate, 0.0, 10.0)
        _check("merge_ratio", self.merge_ratio, 1.0, 4.0)
        _check("core_sigma", self.core_sigma, 0.0, 1.0)
        for name in ("dup_iou", "dup_score", "merge_score"):
            check_range(name, getattr(self, name))
        if self.dup_iou[0] <= 0:
            raise ConfigError(f"dup_iou must be above 0, got {self.dup_iou!r}")

    @property
    def mean_miss_streak(self) -> float:
        """Mean miss streak length in frames."""
        return self.miss_single + (1.0 - self.miss_single) * self.miss_run


class ExtraBoxes(NamedTuple):
    """Boxes a detector adds: frames (M,), tlwh boxes (M, 4), scores (M,)."""

    frames: np.ndarray
    boxes: np.ndarray
    scores: np.ndarray


def _run_lengths(rng: np.random.Generator, k: int, single: float, run: float) -> np.ndarray:
    """k run lengths: 1 with probability `single`, else 1 + geometric with mean `run` - 1."""
    longer = 1 + rng.geometric(1.0 / (run - 1.0), k)
    return np.where(rng.random(k) < single, 1, longer)


def _covering(draw: Callable[[int], np.ndarray], total: int, mean: float) -> np.ndarray:
    """The shortest run of draws of `draw` (in batches) whose sum reaches `total`."""
    parts, reached = [], 0
    while reached < total:
        batch = draw(int(1.2 * (total - reached) / mean) + 16)
        parts.append(batch)
        reached += int(batch.sum())
    out = np.concatenate(parts) if parts else np.empty(0, np.int64)
    return out[: int(np.searchsorted(np.cumsum(out), total)) + 1] if len(out) else out


def _miss_mask(gt: np.ndarray, e: DetectorErrors, rng: np.random.Generator) -> np.ndarray:
    """Rows inside miss streaks: visible gaps and streaks alternate along each track.

    Rows are walked track by track in frame order as one sequence, so a streak that runs
    past a track's end goes on into the next track (the object enters the view unseen).
    """
    n = len(gt)
    if n == 0 or e.miss_rate == 0:
        return np.zeros(n, bool)
    mean = e.mean_miss_streak
    p_gap = min(1.0, e.miss_rate / (mean * (1.0 - e.miss_rate)))

    def cycles(k: int) -> np.ndarray:
        pairs = np.column_stack(
            [rng.geometric(p_gap, k), _run_lengths(rng, k, e.miss_single, e.miss_run)]
        )
        return pairs.ravel()

    ends = np.cumsum(_covering(cycles, n, (1.0 / p_gap + mean) / 2))
    if len(ends) % 2:
        ends = np.append(ends, n)
    edges = np.zeros(n + 1, np.int64)
    np.add.at(edges, np.minimum(ends[0::2], n), 1)
    np.add.at(edges, np.minimum(ends[1::2], n), -1)
    order = np.lexsort((gt[:, 0], gt[:, 1]))
    mask = np.zeros(n, bool)
    mask[order] = np.cumsum(edges[:n]) > 0
    return mask


def _union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    lo = np.minimum(a[:, :2], b[:, :2])
    return np.hstack([lo, np.maximum(a[:, :2] + a[:, 2:], b[:, :2] + b[:, 2:]) - lo])


def _neighbour_pairs(gt: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Row pairs (i, j) of one frame whose union box is at most `ratio` x their summed area."""
    order = np.argsort(gt[:, 0], kind="stable")
    frames = gt[order, 0]
    per_frame = np.unique(frames, return_counts=True)[1]
    firsts, seconds = [], []
    for step in range(1, int(per_frame.max(initial=1))):
        i = np.flatnonzero(frames[:-step] == frames[step:])
        a, b = gt[order[i], 2:6], gt[order[i + step], 2:6]
        union = _union(a, b)
        near = union[:, 2] * union[:, 3] <= ratio * (a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3])
        firsts.append(order[i[near]])
        seconds.append(order[i[near] + step])
    if not firsts:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    return np.concatenate(firsts), np.concatenate(seconds)


def _duplicates(boxes: np.ndarray, iou: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Each box shifted along x or y so that its IoU with the original is `iou`.

    Two boxes of one size, shifted by a fraction t of the side, have IoU (1 - t) / (1 + t).
    """
    t = (1.0 - iou) / (1.0 + iou)
    axis = rng.integers(0, 2, len(boxes))
    sign = rng.choice([-1.0, 1.0], len(boxes))
    out = boxes.copy()
    rows = np.arange(len(boxes))
    out[rows, axis] += sign * t * boxes[rows, 2 + axis]
    return out


def jitter_boxes(
    boxes: np.ndarray, centre_sigma: float, scale_sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """tlwh boxes: centre moved by N(0, centre_sigma) x size, sides times e^N(0, scale_sigma)."""
    size = boxes[:, 2:4]
    centre = boxes[:, 0:2] + size / 2 + rng.normal(0.0, centre_sigma, size.shape) * size
    size = size * np.exp(rng.normal(0.0, scale_sigma, size.shape))
    return np.hstack([centre - size / 2, size])


def _persistent_false(
    gt: np.ndarray,
    e: DetectorErrors,
    rng: np.random.Generator,
    image: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Frames and boxes of false-box runs that move with randomly chosen gt tracks."""
    total = round(e.false_rate * len(gt))
    if total == 0:
        return np.empty(0), np.empty((0, 4))
    mean = e.false_single + (1.0 - e.false_single) * e.false_run
    lengths = _covering(lambda k: _run_lengths(rng, k, e.false_single, e.false_run), total, mean)
    lengths[-1] -= int(lengths.sum()) - total
    source = rng.integers(0, len(gt), len(lengths))
    room = np.maximum(image - gt[source, 4:6], 0.0)
    offset = rng.random((len(lengths), 2)) * room - gt[source, 2:4]
    run = np.repeat(np.arange(len(lengths)), lengths)
    step = np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    track = np.unique(gt[:, 1], return_inverse=True)[1].astype(np.int64)
    span = int(gt[:, 0].max()) + 2 + int(lengths.max())
    keys = track * span + gt[:, 0].astype(np.int64)
    order = np.argsort(keys)
    wanted = keys[source[run]] + step
    at = np.minimum(np.searchsorted(keys[order], wanted), len(gt) - 1)
    found = keys[order][at] == wanted
    rows = order[at[found]]
    boxes = gt[rows, 2:6].copy()
    boxes[:, :2] += offset[run[found]]
    return gt[rows, 0], boxes


def uniform(rng: np.random.Generator, bounds: tuple[float, float], n: int) -> np.ndarray:
    """n draws uniform in the (low, high) range `bounds` (scores, IoUs)."""
    return rng.uniform(bounds[0], bounds[1], n)


def degrade(
    gt: np.ndarray,
    e: DetectorErrors,
    rng: np.random.Generator,
    *,
    width: int,
    height: int,
    false_score: tuple[float, float],
) -> tuple[np.ndarray, ExtraBoxes]:
    """Usable gt rows (N, >=7) -> (the rows the detector sees, jittered; the boxes it adds).

    Order: merged pairs are chosen on the full ground truth, then miss streaks and the
    merged parts are dropped, the kept boxes get the core jitter, and duplicates copy kept
    boxes. Persistent false boxes follow the full ground truth's tracks.
    """
    first, second = _neighbour_pairs(gt, e.merge_ratio)
    chosen = rng.permutation(len(first))[: round(e.merge_rate * len(first))]
    first, second = first[chosen], second[chosen]
    missed = _miss_mask(gt, e, rng)
    for part in (first, second):
        missed[part[rng.random(len(part)) < e.merge_drop]] = True
    kept = gt[~missed].copy()
    if e.core_sigma > 0:
        kept[:, 2:6] = jitter_boxes(kept[:, 2:6], e.core_sigma, e.core_sigma, rng)
    dup = rng.permutation(len(kept))[: round(e.dup_rate * len(kept))]
    dup_boxes = _duplicates(kept[dup, 2:6], uniform(rng, e.dup_iou, len(dup)), rng)
    false_frames, false_boxes = _persistent_false(gt, e, rng, np.array([width, height], float))
    extra = ExtraBoxes(
        frames=np.concatenate([gt[first, 0], kept[dup, 0], false_frames]),
        boxes=np.vstack([_union(gt[first, 2:6], gt[second, 2:6]), dup_boxes, false_boxes]),
        scores=np.concatenate(
            [
                uniform(rng, e.merge_score, len(first)),
                uniform(rng, e.dup_score, len(dup)),
                uniform(rng, false_score, len(false_frames)),
            ]
        ),
    )
    return kept, extra
