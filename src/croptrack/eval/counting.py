"""Counting: how many distinct objects a run saw, and how far that is from the truth.

Growers want a yield count, not track boxes. A track id counts as one object once it has been
seen in at least `min_track_length` frames, which drops the short spurious tracks a detector's
false positives start. The counting error is NTrack's measure for cotton boll counting:
|predicted objects - true objects| / true objects.

A net error hides errors that cancel (an object counted twice, another missed), so each
counted id is also matched to the true object its boxes overlap (IoU > 0.5) in the most of its
frames: `double` counts the ids beyond the first matched to one object, `missed` the objects no
counted id matched, `false` the counted ids that match no object in most of their frames.
predicted - true = double + false - missed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from croptrack.errors import InputError
from croptrack.eval.keys import COMBINED
from croptrack.io.mot import frame_index, read_det, read_gt, read_results, tlwh_to_xyxy
from croptrack.names import DEFAULT_MIN_TRACK_LENGTH  # frames; `track`, `demo`, `eval`

__all__ = [
    "COUNT_KEYS",
    "DEFAULT_MIN_TRACK_LENGTH",
    "count_error",
    "count_matches",
    "count_scores",
    "count_sequences",
    "unique_objects",
    "unseen_objects",
    "unseen_sequences",
]

COUNT_KEYS = ("true", "predicted", "CountErr", "double", "missed", "false")
MATCH_IOU = 0.5  # a counted id's box is on a true object above this IoU (MOTChallenge's)

Counts = dict[str, float | int]


def unique_objects(ids: np.ndarray, min_track_length: int = 1) -> int:
    """Ids that occur in at least `min_track_length` rows (one row per frame of a track)."""
    if min_track_length < 1:
        raise ValueError(f"min_track_length must be >= 1, got {min_track_length}")
    ids = np.asarray(ids)
    if ids.size == 0:
        return 0
    _, lengths = np.unique(ids, return_counts=True)
    return int((lengths >= min_track_length).sum())


def count_error(predicted: int, true: int) -> float:
    """|predicted - true| / true; 0 for an exact count of nothing, inf for objects out of none."""
    if true == 0:
        return 0.0 if predicted == 0 else float("inf")
    return abs(predicted - true) / true


def _box_objects(gt: np.ndarray, objects: np.ndarray, results: np.ndarray) -> np.ndarray:
    """For each result row, the object (index into `objects`, gt's labels) its box overlaps
    best with IoU > MATCH_IOU in its frame, or -1: one IoU matrix per frame."""
    from croptrack.association import iou_distance  # SciPy: on first use, not at import

    out = np.full(len(results), -1, dtype=np.int64)
    gt_rows = frame_index(gt[:, 0])
    for frame, rows in frame_index(results[:, 0]).items():
        g = gt_rows.get(frame)
        if g is None:
            continue
        iou = 1.0 - iou_distance(tlwh_to_xyxy(results[rows, 2:6]), tlwh_to_xyxy(gt[g, 2:6]))
        best = iou.argmax(axis=1)
        hit = iou[np.arange(len(rows)), best] > MATCH_IOU
        out[rows[hit]] = objects[g[best[hit]]]
    return out


def unseen_objects(gt: np.ndarray, detections: np.ndarray) -> int:
    """True objects (gt ids with a row of conf != 0) that no detection covers (IoU >
    MATCH_IOU) in any of their frames: the detector never saw them, so no tracker and no
    counting stage can count them, and `missed` holds them too. It is the floor under
    `missed` that the detections set (a fruit seen in one frame whose one box was dropped)."""
    gt, detections = np.asarray(gt), np.asarray(detections)
    gt = gt[gt[:, 6] != 0] if len(gt) else np.empty((0, 9))
    _, objects = np.unique(gt[:, 1], return_inverse=True)
    n_objects = int(objects.max(initial=-1)) + 1
    if len(detections) == 0:
        return n_objects
    found = _box_objects(gt, objects.reshape(-1), detections)
    return n_objects - len(np.unique(found[found >= 0]))


def unseen_sequences(gt_dir: str | Path, seqs: list[str]) -> dict[str, int] | None:
    """`unseen_objects` of each sequence against its `gt_dir/<seq>/det/det.txt`, plus
    COMBINED (their sum); None unless every sequence has one (no floor from part of them)."""
    files = {seq: Path(gt_dir) / seq / "det" / "det.txt" for seq in seqs}
    if not seqs or not all(f.is_file() for f in files.values()):
        return None
    out = {
        seq: unseen_objects(read_gt(Path(gt_dir) / seq / "gt" / "gt.txt"), read_det(f))
        for seq, f in files.items()
    }
    out[COMBINED] = sum(out.values())
    return out


def count_matches(gt: np.ndarray, results: np.ndarray, min_track_length: int = 1) -> Counts:
    """{"double", "missed", "false"} of one sequence (gt as from read_gt, results as from
    read_results): each id counted (seen in >= `min_track_length` rows) is matched to the
    object it overlaps in the most of its frames; it is false when it overlaps none in more
    than half of them. Ties go to the object of the smaller gt id."""
    gt, results = np.asarray(gt), np.asarray(results)
    gt = gt[gt[:, 6] != 0] if len(gt) else np.empty((0, 9))
    _, objects = np.unique(gt[:, 1], return_inverse=True)
    n_objects = int(objects.max(initial=-1)) + 1
    if len(results) == 0:
        return {"double": 0, "missed": n_objects, "false": 0}
    _, row_id, lengths = np.unique(results[:, 1], return_inverse=True, return_counts=True)
    counted = lengths >= min_track_length
    keep = counted[row_id]
    row_id, found = row_id[keep], _box_objects(gt, objects.reshape(-1), results[keep])
    unmatched = np.bincount(row_id[found < 0], minlength=len(lengths))
    false = counted & (2 * unmatched > lengths)
    on = found >= 0
    pairs, frames = np.unique(np.column_stack([row_id[on], found[on]]), axis=0, return_counts=True)
    # per id, its pair with the most frames (then the smaller object): the first after sorting
    order = np.lexsort((pairs[:, 1], -frames, pairs[:, 0]))
    ids, first = np.unique(pairs[order, 0], return_index=True)
    best = pairs[order[first], 1]
    per_object = np.bincount(best[~false[ids]], minlength=n_objects)
    return {
        "double": int(np.maximum(per_object - 1, 0).sum()),
        "missed": int((per_object == 0).sum()),
        "false": int(false.sum()),
    }


def count_scores(gt: np.ndarray, results: np.ndarray, min_track_length: int = 1) -> Counts:
    """COUNT_KEYS of one sequence: gt as from read_gt, results as from read_results. Gt ids with
    only ignored rows (conf 0) are not objects to count; see `count_matches` for the rest."""
    gt, results = np.asarray(gt), np.asarray(results)
    true = len(np.unique(gt[gt[:, 6] != 0, 1])) if len(gt) else 0
    predicted = unique_objects(results[:, 1] if len(results) else [], min_track_length)
    return {
        "true": true,
        "predicted": predicted,
        "CountErr": count_error(predicted, true),
        **count_matches(gt, results, min_track_length),
    }


def count_sequences(
    gt_dir: str | Path,
    results_dir: str | Path,
    seqs: list[str],
    min_track_length: int = 1,
    *,
    suffix: str = ".txt",
) -> dict[str, Counts]:
    """Counts of `results_dir/<seq><suffix>` against `gt_dir/<seq>/gt/gt.txt`, plus COMBINED.

    COMBINED sums the absolute errors over the true totals, so over-counting one sequence and
    under-counting another do not cancel out, and sums double, missed and false. A missing
    result file counts nothing.
    """
    out: dict[str, Counts] = {}
    for seq in seqs:
        gt_file = Path(gt_dir) / seq / "gt" / "gt.txt"
        if not gt_file.is_file():
            raise InputError(gt_file, f"ground truth of sequence {seq!r} not found")
        res_file = Path(results_dir) / f"{seq}{suffix}"
        results = read_results(res_file) if res_file.is_file() else np.empty((0, 10))
        out[seq] = count_scores(read_gt(gt_file), results, min_track_length)
    total = {k: sum(int(c[k]) for c in out.values()) for k in COUNT_KEYS if k != "CountErr"}
    off = sum(abs(int(c["predicted"]) - int(c["true"])) for c in out.values())
    err = off / total["true"] if total["true"] else count_error(total["predicted"], 0)
    out[COMBINED] = {k: err if k == "CountErr" else total[k] for k in COUNT_KEYS}
    return out
