"""TrackEval metrics on tiny hand-made sequences whose scores are computed by hand."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from croptrack.errors import InputError
from croptrack.eval import METRIC_KEYS, evaluate, evaluate_arrays
from croptrack.io import SeqInfo, write_gt, write_results, write_seqinfo

# Two objects, far apart, so any IoU between different objects is 0.
BOX_A = (10.0, 10.0, 20.0, 20.0)
BOX_B = (100.0, 10.0, 20.0, 20.0)
BOX_FP = (300.0, 300.0, 20.0, 20.0)


def _gt_5_frames() -> np.ndarray:
    """Objects 1 (box A) and 2 (box B) visible in frames 1-5: 10 gt boxes."""
    return np.array(
        [[t, obj, *box, 1, 1, 1] for t in range(1, 6) for obj, box in ((1, BOX_A), (2, BOX_B))]
    )


def _tracker_with_errors() -> np.ndarray:
    """Boxes equal to gt (IoU 1); one id switch, one miss, one false positive.

    - object 1: id 10 in frames 1-2, then id 11 in frames 3-5 (an id switch at frame 3)
    - object 2: id 20 in frames 1, 2, 4, 5 (missed in frame 3, so its track is fragmented)
    - id 30 in frame 3 on empty ground (false positive)
    """
    rows = [[t, 10 if t <= 2 else 11, *BOX_A, 1] for t in range(1, 6)]
    rows += [[t, 20, *BOX_B, 1] for t in (1, 2, 4, 5)]
    rows += [[3, 30, *BOX_FP, 1]]
    return np.array(rows, dtype=float)


# Hand computation for _tracker_with_errors (GT = 10 boxes, tracker = 10 boxes):
#   CLEAR: TP = 9, FN = 1, FP = 1, IDSW = 1
#          MOTA = 1 - (FN + FP + IDSW) / GT = 1 - 3/10 = 0.7
#          Frag = 1 (object 2 is tracked, lost in frame 3, tracked again)
#   Identity: best one-to-one id pairing is 1<->11 (3 boxes), 2<->20 (4 boxes): IDTP = 7,
#          IDFN = 10 - 7 = 3, IDFP = 10 - 7 = 3
#          IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN) = 14/20 = 0.7, IDP = 7/10, IDR = 7/10
#   HOTA (IoU is 1 or 0, so every alpha threshold gives the same numbers):
#          DetA = TP / (TP + FN + FP) = 9/11
#          AssA = (1/TP) sum over TPs of TPA/(TPA + FNA + FPA), per (gt id, tracker id) pair:
#              (1, 10): 2 TPs, each 2/(5 + 2 - 2) = 2/5
#              (1, 11): 3 TPs, each 3/(5 + 3 - 3) = 3/5
#              (2, 20): 4 TPs, each 4/(5 + 4 - 4) = 4/5
#          AssA = (2*2/5 + 3*3/5 + 4*4/5) / 9 = 29/45
#          HOTA = sqrt(DetA * AssA) = sqrt(9/11 * 29/45) = sqrt(29/55)
EXPECTED_ERRORS = {
    "HOTA": 100 * math.sqrt(29 / 55),  # 72.6135...
    "DetA": 100 * 9 / 11,  # 81.8181...
    "AssA": 100 * 29 / 45,  # 64.4444...
    "MOTA": 70.0,
    "IDF1": 70.0,
    "IDP": 70.0,
    "IDR": 70.0,
    "IDsw": 1,
    "Frag": 1,
}
PERFECT = dict.fromkeys(("HOTA", "DetA", "AssA", "MOTA", "IDF1", "IDP", "IDR"), 100.0) | {
    "IDsw": 0,
    "Frag": 0,
}
NOTHING = dict.fromkeys(METRIC_KEYS, 0.0) | {"IDsw": 0, "Frag": 0}


def _assert_scores(got: dict[str, float | int], expected: dict[str, float | int]) -> None:
    assert list(got) == list(METRIC_KEYS)
    for key in METRIC_KEYS:
        assert got[key] == pytest.approx(expected[key], abs=1e-9), key
    assert isinstance(got["IDsw"], int) and isinstance(got["Frag"], int)
    assert isinstance(got["HOTA"], float)


def test_hand_computed_errors() -> None:
    scores = evaluate_arrays(_gt_5_frames(), _tracker_with_errors(), name="toy")
    assert list(scores) == ["toy", "COMBINED"]
    _assert_scores(scores["toy"], EXPECTED_ERRORS)
    _assert_scores(scores["COMBINED"], EXPECTED_ERRORS)


def test_perfect_tracker() -> None:
    gt = _gt_5_frames()
    results = gt[:, :7].copy()
    results[:, 1] += 100  # ids need not match gt ids, only be consistent
    _assert_scores(evaluate_arrays(gt, results)["seq"], PERFECT)


def test_empty_results() -> None:
    _assert_scores(evaluate_arrays(_gt_5_frames(), np.empty((0, 10)))["seq"], NOTHING)


def test_ignored_gt_regions() -> None:
    gt = _gt_5_frames()
    ignored = [6, 1, 200, 200, 20, 20, 0, 1, 1]  # conf 0: an ignore region in frame 6
    results = np.vstack([gt[:, :7], [6, 50, 205, 200, 20, 20, 1]])  # IoU 15*20/(2*400-300) = 0.6
    _assert_scores(evaluate_arrays(np.vstack([gt, ignored]), results)["seq"], PERFECT)
    # a box overlapping the ignore region by less than IoU 0.5 is an ordinary false positive:
    # IoU 5*20/(800-100) = 1/7; TP = 10, FP = 1: MOTA = 1 - 1/10, DetA = 10/11, IDP = 10/11
    results[-1, 2] = 215
    got = evaluate_arrays(np.vstack([gt, ignored]), results)["seq"]
    assert got["MOTA"] == pytest.approx(90.0)
    assert got["DetA"] == pytest.approx(100 * 10 / 11)
    assert got["IDP"] == pytest.approx(100 * 10 / 11)
    assert got["IDR"] == pytest.approx(100.0)


def test_classes_are_ignored() -> None:
    gt = _gt_5_frames()
    gt[:, 7] = 2  # e.g. a "ripe" class: MOTChallenge's pedestrian logic would drop it
    _assert_scores(evaluate_arrays(gt, gt[:, :7])["seq"], PERFECT)


def test_duplicate_ids_in_arrays() -> None:
    gt = _gt_5_frames()
    gt[1, 1] = 1
    with pytest.raises(ValueError, match="gt has id 1 twice in frame 1"):
        evaluate_arrays(gt, np.empty((0, 10)))


def _write_sequence(gt_dir: Path, seq: str, gt: np.ndarray, seq_length: int | None) -> None:
    write_gt(gt_dir / seq / "gt" / "gt.txt", gt)
    if seq_length is not None:
        write_seqinfo(gt_dir / seq, SeqInfo(seq, 30.0, seq_length, 640, 480))


def test_evaluate_folders_combines_sequences(tmp_path: Path) -> None:
    gt_dir, res_dir = tmp_path / "gt", tmp_path / "res"
    _write_sequence(gt_dir, "toy", _gt_5_frames(), 5)
    _write_sequence(gt_dir, "clean", _gt_5_frames(), None)
    write_results(res_dir / "toy.txt", _tracker_with_errors())
    write_results(res_dir / "clean.txt", _gt_5_frames()[:, :7])
    scores = evaluate(gt_dir, res_dir)
    assert list(scores) == ["clean", "toy", "COMBINED"]
    _assert_scores(scores["toy"], EXPECTED_ERRORS)
    _assert_scores(scores["clean"], PERFECT)
    # Combined over 20 gt boxes: TP = 19, FN = 1, FP = 1, IDSW = 1: MOTA = 1 - 3/20 = 0.85;
    # IDTP = 7 + 10 = 17 of 20 gt and 20 tracker boxes: IDF1 = 34/40 = 0.85;
    # DetA = 19/21; AssA is the TP-weighted mean (9 * 29/45 + 10 * 1) / 19 = 79/95.
    combined = scores["COMBINED"]
    assert combined["MOTA"] == pytest.approx(85.0)
    assert combined["IDF1"] == pytest.approx(85.0)
    assert combined["DetA"] == pytest.approx(100 * 19 / 21)
    assert combined["AssA"] == pytest.approx(100 * 79 / 95)
    assert combined["HOTA"] == pytest.approx(100 * math.sqrt(19 / 21 * 79 / 95))
    assert (combined["IDsw"], combined["Frag"]) == (1, 1)
    assert list(evaluate(gt_dir, res_dir, ["toy"])) == ["toy", "COMBINED"]


def test_frames_without_gt_count_as_timesteps(tmp_path: Path) -> None:
    # seqLength 6: a tracker box in frame 6 (no gt there) is a false positive
    gt_dir, res_dir = tmp_path / "gt", tmp_path / "res"
    _write_sequence(gt_dir, "s", _gt_5_frames(), 6)
    write_results(res_dir / "s.txt", np.vstack([_gt_5_frames()[:, :7], [6, 1, *BOX_A, 1]]))
    got = evaluate(gt_dir, res_dir)["s"]
    assert got["MOTA"] == pytest.approx(90.0)  # 1 - 1/10
    assert got["IDP"] == pytest.approx(100 * 10 / 11)


def test_missing_result_file_is_empty_with_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    gt_dir, res_dir = tmp_path / "gt", tmp_path / "res"
    _write_sequence(gt_dir, "s", _gt_5_frames(), 5)
    _write_sequence(gt_dir, "t", _gt_5_frames(), 5)
    write_results(res_dir / "t.txt", _gt_5_frames()[:, :7])
    with caplog.at_level(logging.WARNING):
        scores = evaluate(gt_dir, res_dir)
    _assert_scores(scores["s"], NOTHING)
    _assert_scores(scores["t"], PERFECT)
    assert "no result file" in caplog.text and str(res_dir / "s.txt") in caplog.text
    (res_dir / "t.txt").unlink()  # no sequence has a result file: a wrong folder, an error
    with pytest.raises(InputError, match=r"no result file matches .* expected <seq>.txt for s, t"):
        evaluate(gt_dir, res_dir)


def test_evaluate_input_errors(tmp_path: Path) -> None:
    gt_dir, res_dir = tmp_path / "gt", tmp_path / "res"
    _write_sequence(gt_dir, "s", _gt_5_frames(), 5)
    res_dir.mkdir()
    with pytest.raises(InputError, match="ground truth of sequence 'other' not found") as info:
        evaluate(gt_dir, res_dir, ["other"])
    assert str(gt_dir / "other" / "gt" / "gt.txt") in str(info.value)
    with pytest.raises(InputError, match="results folder not found"):
        evaluate(gt_dir, tmp_path / "nope")
    with pytest.raises(InputError, match="no sequences found"):
        evaluate(res_dir, res_dir)
    write_results(res_dir / "s.txt", np.array([[7, 1, *BOX_A, 1]]))
    with pytest.raises(InputError, match="frame 7 is beyond seqLength=5") as info:
        evaluate(gt_dir, res_dir)
    assert str(info.value).startswith(f"{res_dir / 's.txt'}:1: ")
