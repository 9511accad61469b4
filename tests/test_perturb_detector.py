"""Level R: a real detector's correlated errors (miss streaks, duplicates, merges, false runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.data.perturb import NOISE_LEVELS, DetectorErrors, NoiseParams, perturb
from croptrack.errors import ConfigError
from croptrack.io.mot import SeqInfo, read_det, write_gt, write_seqinfo

W, H = 4000, 4000


def _tracks(n_tracks: int, frames: int, *, speed: float = 0.0, size: float = 20.0) -> np.ndarray:
    """Tracks on a grid 100 px apart (no two touch), each in every frame, moving right."""
    frame = np.tile(np.arange(1, frames + 1, dtype=float), n_tracks)
    tid = np.repeat(np.arange(1, n_tracks + 1, dtype=float), frames)
    x = 100.0 + 100.0 * ((tid - 1) % 30) + speed * (frame - 1)
    y = 100.0 + 100.0 * ((tid - 1) // 30)
    ones = np.ones_like(frame)
    return np.column_stack([frame, tid, x, y, size * ones, size * ones, ones, ones, ones])


def _keys(rows: np.ndarray, box: slice = slice(2, 6)) -> list[tuple]:
    return [(r[0], *np.round(r[box], 2)) for r in rows]


def _is_gt(det: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per det row, whether it is exactly a gt box of its frame."""
    known = set(_keys(gt))
    return np.array([k in known for k in _keys(det)], bool)


def _errors(**kwargs: float) -> NoiseParams:
    return NoiseParams(detector=DetectorErrors(**kwargs))


def _runs(mask: np.ndarray) -> np.ndarray:
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def _streaks(det: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Lengths of the runs of frames in which a track has no box."""
    seen = _is_gt(gt, det)
    return np.concatenate([_runs(~seen[gt[:, 1] == t]) for t in np.unique(gt[:, 1])])


def test_level_r_is_the_documented_measured_constants() -> None:
    r = NOISE_LEVELS["R"]
    e = r.detector
    assert e is not None and r.fn_rate == 0 and r.fp_rate == 0
    assert (e.miss_rate, e.dup_rate, e.merge_rate, e.false_rate) == (0.12, 0.013, 0.004, 0.11)
    assert e.mean_miss_streak == pytest.approx(0.5 + 0.5 * 6.6)


def test_misses_come_in_streaks_of_the_given_mean_length() -> None:
    gt = _tracks(10, 3000)
    # a half of the streaks last one frame, the others 1 + geometric frames with mean 5:
    # mean 0.5 * 1 + 0.5 * 5 = 3 frames
    det = perturb(
        gt, _errors(miss_rate=0.2, miss_single=0.5, miss_run=5.0), width=W, height=H, seed=1
    )
    assert _is_gt(det, gt).all()  # nothing added, nothing moved
    assert abs(1 - len(det) / len(gt) - 0.2) <= 0.015
    streaks = _streaks(det, gt)
    assert abs(streaks.mean() - 3.0) <= 0.2
    assert abs((streaks == 1).mean() - 0.5) <= 0.05
    # the paper's independent misses at the same rate: mean run 1 / (1 - 0.2) = 1.25 frames
    independent = perturb(gt, NoiseParams(fn_rate=0.2), width=W, height=H, seed=1)
    assert abs(_streaks(independent, gt).mean() - 1.25) <= 0.05


def test_a_duplicate_is_its_source_shifted_to_the_given_iou() -> None:
    gt = _tracks(20, 100)
    params = NoiseParams(detector=DetectorErrors(dup_rate=0.1, dup_iou=(0.3, 0.45)))
    det = perturb(gt, params, width=W, height=H, seed=2)
    dup = det[~_is_gt(det, gt)]
    assert len(dup) == round(0.1 * len(gt))
    np.testing.assert_allclose(dup[:, 4:6], 20, atol=0.011)  # the source's size
    for row in dup:
        frame = gt[gt[:, 0] == row[0]]
        dx = np.abs(frame[:, 2] - row[2])
        dy = np.abs(frame[:, 3] - row[3])
        near = (dx + dy).argmin()
        shift = max(dx[near], dy[near])
        assert min(dx[near], dy[near]) == 0  # moved along one axis
        # two 20 px boxes shifted by s overlap (20 - s) / (20 + s): IoU in [0.3, 0.45]
        assert (20 - 0.45 * 20) / 1.45 - 0.02 <= shift <= (20 - 0.3 * 20) / 1.3 + 0.02
    assert ((dup[:, 6] >= 0.25) & (dup[:, 6] <= 0.85)).all()


def _pairs(frames: int) -> np.ndarray:
    """Per frame: two touching 50 px boxes, and a third 200 px away from them."""
    rows = []
    for f in range(1, frames + 1):
        for tid, x in ((1, 100.0), (2, 150.0), (3, 400.0)):
            rows.append([f, tid, x, 100.0, 50.0, 50.0, 1, 1, 1])
    return np.array(rows)


@pytest.mark.parametrize(("drop", "parts"), [(0.0, 3), (1.0, 1)])
def test_a_merged_box_covers_both_neighbours(drop: float, parts: int) -> None:
    gt = _pairs(50)
    params = _errors(merge_rate=1.0, merge_ratio=1.2, merge_drop=drop)
    det = perturb(gt, params, width=W, height=H, seed=3)
    merged = det[~_is_gt(det, gt)]
    # one merged box a frame: the union of boxes 1 and 2; box 3 is too far to merge
    assert len(merged) == 50
    np.testing.assert_array_equal(merged[:, 2:6], np.tile([100, 100, 100, 50], (50, 1)))
    assert ((merged[:, 6] >= 0.25) & (merged[:, 6] <= 0.65)).all()
    # the neighbours are kept (drop 0) or both missed (drop 1); box 3 always kept
    assert len(det) == 50 * (1 + parts)


def test_false_boxes_persist_and_move_with_a_track() -> None:
    gt = _tracks(30, 400, speed=2.0)
    params = NoiseParams(
        false_score=(0.2, 0.4),
        detector=DetectorErrors(false_rate=0.5, false_single=0.0, false_run=8.0),
    )
    det = perturb(gt, params, width=W, height=H, seed=4)
    false = det[~_is_gt(det, gt)]
    assert abs(len(false) - 0.5 * len(gt)) <= 0.01 * len(gt)  # a few runs leave the image
    assert ((false[:, 6] >= 0.2) & (false[:, 6] <= 0.4)).all()
    # a false box's next frame has one 2 px to the right (it moves with its track), except at
    # the end of its run: runs last 8 frames on average, so 7 of 8 boxes have a successor
    nxt = set(_keys(np.column_stack([false[:, 0] - 1, false[:, 1], false[:, 2] - 2, false[:, 3:]])))
    share = np.mean([k in nxt for k in _keys(false)])
    assert abs(share - 7 / 8) <= 0.03


def test_level_r_is_deterministic_and_bounded() -> None:
    gt = _tracks(40, 300, speed=1.0)
    a = perturb(gt, "R", width=W, height=H, seed=5)
    np.testing.assert_array_equal(a, perturb(gt, "R", width=W, height=H, seed=5))
    assert not np.array_equal(a, perturb(gt, "R", width=W, height=H, seed=6))
    # 12 % missed, 1.3 % duplicated, 11 % false boxes (no touching pairs here)
    assert abs(len(a) / len(gt) - (0.88 * 1.013 + 0.11)) <= 0.02
    # the largest rates still give output in proportion to the rows
    most = _errors(miss_rate=0.9, dup_rate=1.0, false_rate=10.0, false_run=1000.0)
    assert len(perturb(gt, most, width=W, height=H, seed=0)) <= 12 * len(gt)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"miss_rate": 0.95},
        {"miss_run": 1.0},
        {"false_run": 1e9},
        {"dup_iou": (0.0, 0.5)},
        {"merge_ratio": 0.5},
        {"false_rate": -1},
        {"dup_score": (0.9, 0.1)},
    ],
)
def test_bad_detector_errors_raise_config_error(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        DetectorErrors(**kwargs)


def test_noise_params_refuse_a_detector_of_another_type() -> None:
    with pytest.raises(ConfigError, match="DetectorErrors"):
        NoiseParams(detector={"miss_rate": 0.1})  # type: ignore[arg-type]


def test_cli_level_r(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    gt = _tracks(10, 200)
    write_gt(seq / "gt" / "gt.txt", gt)
    write_seqinfo(seq, SeqInfo(name="seq", frame_rate=30, seq_length=200, width=W, height=H))
    res = CliRunner().invoke(app, ["perturb", str(seq), "--level", "r", "--seed", "3"])
    assert res.exit_code == 0, res.output
    assert "misses 0.12 in streaks of 3.8 frames" in res.output
    det = read_det(seq / "det" / "det.txt")
    np.testing.assert_allclose(det, perturb(gt, "R", width=W, height=H, seed=3), atol=1e-9)
