"""Counting error (NTrack's |predicted - true| / true) on hand-made results."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from croptrack.errors import InputError
from croptrack.eval import (
    COMBINED,
    count_error,
    count_scores,
    count_sequences,
    unique_objects,
)
from croptrack.io import write_gt, write_results


def test_unique_objects_applies_the_minimum_track_length() -> None:
    ids = np.array([1, 1, 1, 2, 2, 3])
    assert unique_objects(ids) == 3
    assert unique_objects(ids, 2) == 2
    assert unique_objects(ids, 3) == 1
    assert unique_objects(np.empty(0), 5) == 0
    with pytest.raises(ValueError):
        unique_objects(ids, 0)


def test_count_error() -> None:
    assert count_error(12, 10) == pytest.approx(0.2)
    assert count_error(8, 10) == pytest.approx(0.2)
    assert count_error(0, 0) == 0.0
    assert math.isinf(count_error(3, 0))


def _gt(objects: int, frames: int = 3) -> np.ndarray:
    return np.array(
        [
            [t, k, 10 * k, 0, 5, 5, 1, 1, 1]
            for t in range(1, frames + 1)
            for k in range(1, objects + 1)
        ],
        dtype=np.float64,
    )


def test_count_scores_ignores_gt_ids_of_ignored_regions() -> None:
    gt = _gt(4)
    gt[gt[:, 1] == 4, 6] = 0  # object 4 is an ignored region, not an object to count
    res = np.array(
        [[t, k, 0, 0, 5, 5, 1, -1, -1, -1] for t in (1, 2) for k in (1, 2)]
        + [[1, 9, 0, 0, 5, 5, 1, -1, -1, -1]]
    )
    scores = count_scores(gt, res, min_track_length=2)
    assert scores == {
        "true": 3,
        "predicted": 2,
        "CountErr": pytest.approx(1 / 3),
        "double": 0,
        "missed": 3,  # the results' boxes at x 0 lie on no object (object k is at x 10 k)
        "false": 2,
    }


def test_count_sequences_combines_absolute_errors(tmp_path: Path) -> None:
    for seq, objects, found in (("a", 10, 12), ("b", 10, 8)):
        write_gt(tmp_path / "gt" / seq / "gt" / "gt.txt", _gt(objects))
        write_results(tmp_path / "res" / f"{seq}.txt", _gt(found)[:, :7])
    out = count_sequences(tmp_path / "gt", tmp_path / "res", ["a", "b"])
    assert out["a"]["CountErr"] == pytest.approx(0.2)
    assert out["b"]["predicted"] == 8
    # +2 and -2 do not cancel: 4 missed of 20
    assert out[COMBINED]["predicted"] == 20
    assert out[COMBINED]["CountErr"] == pytest.approx(0.2)
    (tmp_path / "res" / "b.txt").unlink()
    assert count_sequences(tmp_path / "gt", tmp_path / "res", ["b"])["b"]["predicted"] == 0
    with pytest.raises(InputError, match="ground truth of sequence 'c'"):
        count_sequences(tmp_path / "gt", tmp_path / "res", ["c"])
