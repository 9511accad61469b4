"""Objects counted twice, missed and false: each counted id matched to the true object it
overlaps (IoU > 0.5) in most of its frames, on hand-built tracks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from croptrack.eval import COMBINED, count_matches, count_scores, count_sequences
from croptrack.io import write_gt, write_results

BOXES = {1: (0.0, 0.0), 2: (100.0, 0.0), 3: (200.0, 0.0)}  # objects A, B, C: 20 px boxes


def _gt(frames: range = range(1, 11)) -> np.ndarray:
    return np.array(
        [[t, k, x, y, 20, 20, 1, 1, 1] for t in frames for k, (x, y) in BOXES.items()], float
    )


def _on(tid: int, frames: range, x: float, dx: float = 0.0) -> list[list[float]]:
    return [[t, tid, x + dx, 0, 20, 20, 0.9, -1, -1, -1] for t in frames]


def _results() -> np.ndarray:
    rows = (
        _on(1, range(1, 11), 0.0, dx=2.0)  # A throughout (IoU 0.82)
        + _on(2, range(1, 5), 100.0)  # B, then B again under another id: one double
        + _on(3, range(5, 11), 100.0)
        + _on(4, range(1, 7), 500.0)  # on nothing: false
        + _on(5, range(1, 3), 200.0)  # C, 2 frames: not counted at length 3, so C is missed
    )
    return np.array(rows, float)


def test_double_missed_and_false_by_hand() -> None:
    scores = count_scores(_gt(), _results(), min_track_length=3)
    # counted 1, 2, 3, 4; predicted - true = double + false - missed = 1 + 1 - 1
    assert scores == {
        "true": 3,
        "predicted": 4,
        "CountErr": pytest.approx(1 / 3),
        "double": 1,
        "missed": 1,
        "false": 1,
    }
    assert count_matches(_gt(), _results(), min_track_length=1) == {
        "double": 1,
        "missed": 0,
        "false": 1,
    }


def test_an_id_goes_to_the_object_of_most_of_its_frames() -> None:
    # id 7: on A in 4 frames, on B in 3: it is A's, so B is missed; off every box IoU <= 0.5
    rows = np.array(_on(7, range(1, 5), 0.0) + _on(7, range(5, 8), 100.0), float)
    assert count_matches(_gt(), rows) == {"double": 0, "missed": 2, "false": 0}
    shifted = np.array(_on(8, range(1, 4), 0.0) + _on(8, range(4, 8), 0.0, dx=8.0), float)
    # IoU of a box 8 px off: 12*20 / (800 - 240) = 0.43, no match in 4 of 7 frames: false
    assert count_matches(_gt(), shifted) == {"double": 0, "missed": 3, "false": 1}


def test_ignored_gt_is_no_object_and_nothing_found_misses_all() -> None:
    gt = _gt()
    gt[gt[:, 1] == 3, 6] = 0
    assert count_matches(gt, np.empty((0, 10))) == {"double": 0, "missed": 2, "false": 0}


def test_count_sequences_sums_double_missed_false(tmp_path: Path) -> None:
    for seq in ("a", "b"):
        write_gt(tmp_path / "gt" / seq / "gt" / "gt.txt", _gt())
        write_results(tmp_path / "res" / f"{seq}.txt", _results())
    write_results(tmp_path / "res" / "b.counted.txt", _results()[_results()[:, 1] != 4])
    out = count_sequences(tmp_path / "gt", tmp_path / "res", ["a", "b"], 3)
    assert {k: out[COMBINED][k] for k in ("true", "double", "missed", "false")} == {
        "true": 6,
        "double": 2,
        "missed": 2,
        "false": 2,
    }
    counted = count_sequences(tmp_path / "gt", tmp_path / "res", ["b"], 1, suffix=".counted.txt")
    assert counted["b"]["false"] == 0 and counted["b"]["predicted"] == 4  # 1, 2, 3 and 5


def test_unseen_objects_are_those_no_detection_covers() -> None:
    from croptrack.eval import unseen_objects

    gt = _gt()
    gt[gt[:, 1] == 3, 6] = 0  # C is ignored: no object at all
    det = np.array(
        [[t, -1, 2.0, 0.0, 20, 20, 0.9, -1, -1, -1] for t in range(1, 11)]  # A (IoU 0.82)
        + [[5, -1, 108.0, 0.0, 20, 20, 0.9, -1, -1, -1]]  # B 8 px off: IoU 0.43, no cover
        + [[5, -1, 200.0, 0.0, 20, 20, 0.9, -1, -1, -1]]  # on C, which is ignored
    )
    assert unseen_objects(gt, det) == 1
    det[-2, 2] = 104.0  # 4 px off: IoU 16*20 / (800 - 320) = 0.67
    assert unseen_objects(gt, det) == 0
    assert unseen_objects(gt, det[:0]) == 2
