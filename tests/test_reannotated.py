"""Joining ground-truth tracks that are one fruit annotated again under a new id."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.errors import ConfigError
from croptrack.io import Join, convert_named_class_gt, join_reannotated, read_gt

SHARED = Path(__file__).resolve().parents[2] / "shared"
STRAWBERRY = SHARED / "data" / "strawberry-gt" / "aiwei_1" / "gt" / "gt.txt"
SIDE = 20.0


def _track(
    track_id: int,
    frames: range | list[int],
    x: float,
    vx: float = 10.0,
    side: float = SIDE,
    y: float = 100,
) -> np.ndarray:
    """MOT gt rows of a square box at left edge `x` in the first frame, moving `vx` px a frame."""
    f = np.asarray(frames, dtype=float)
    rows = np.ones((len(f), 9))
    rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = f, track_id, x + vx * (f - f[0]), y
    rows[:, 4:6] = side
    return rows


# A fruit moving +10 px a frame: frames 1-10, last centre x = 100 + 20 / 2 = 110; hidden in
# frames 11-18, so at frame 19 (gap 9) its centre should be at 110 + 9 * 10 = 200 (left 190).
FRUIT = _track(1, range(1, 11), 10)


def _ids(gt: np.ndarray) -> list[int]:
    return sorted({int(i) for i in gt[:, 1]})


def test_a_fruit_seen_again_where_its_motion_puts_it_is_joined() -> None:
    # back at frame 19 3 px ahead (centre 203), now moving +12 px a frame: forward miss 3 px,
    # backward 203 - 9 * 12 = 95 against 110, 15 px: the smaller, 3 px = 0.15 box sides
    again = _track(2, range(19, 25), 193, vx=12)
    gt = np.vstack([again, FRUIT])
    joined, joins = join_reannotated(gt)
    assert joins == [Join(1, 2, 9, pytest.approx(0.15))]
    np.testing.assert_array_equal(joined[:, 1], 1)
    np.testing.assert_array_equal(np.delete(joined, 1, axis=1), np.delete(gt, 1, axis=1))
    assert join_reannotated(gt, max_gap=8)[1] == []  # 9 frames unseen: beyond the gap
    assert join_reannotated(gt, max_error=0.14)[1] == []


def test_a_box_twice_the_size_at_the_same_place_is_not_joined() -> None:
    big = _track(2, range(19, 25), 180, side=2 * SIDE, y=90)  # centre (200, 110): exact
    gt = np.vstack([FRUIT, big])
    joined, joins = join_reannotated(gt)
    assert joins == []
    np.testing.assert_array_equal(joined, gt)
    assert join_reannotated(gt, size_ratio=2.0)[1] == [Join(1, 2, 9, 0.0)]


def test_a_box_three_sides_off_the_extrapolated_place_is_not_joined() -> None:
    off = _track(2, range(19, 25), 190 + 3 * SIDE)  # 60 px ahead both ways: 60 / 20 = 3 sides
    gt = np.vstack([FRUIT, off])
    assert join_reannotated(gt)[1] == []
    assert join_reannotated(gt, max_error=3.5)[1] == [Join(1, 2, 9, pytest.approx(3.0))]


def test_of_two_candidates_the_nearer_wins_and_the_other_keeps_its_id() -> None:
    near = _track(2, range(19, 25), 193)  # 3 px ahead: 0.15 sides
    far = _track(3, range(19, 25), 190, y=110)  # 10 px below: 0.5 sides
    joined, joins = join_reannotated(np.vstack([FRUIT, far, near]))
    assert joins == [Join(1, 2, 9, pytest.approx(0.15))]
    assert _ids(joined) == [1, 3]
    assert join_reannotated(np.vstack([FRUIT, far]))[1] == [Join(1, 3, 9, pytest.approx(0.5))]


def test_a_chain_takes_its_first_id() -> None:
    first = _track(9, range(1, 11), 10)
    second = _track(4, range(15, 21), 150)  # where the motion puts it, 4 frames unseen
    third = _track(7, range(25, 31), 250)
    joined, joins = join_reannotated(np.vstack([third, second, first]))
    assert joins == [Join(4, 7, 5, 0.0), Join(9, 4, 5, 0.0)]  # equal errors: lower ids first
    assert _ids(joined) == [9]


def test_a_one_row_track_borrows_the_other_ones_velocity() -> None:
    single = _track(1, [10], 100)  # centre 110 at frame 10
    later = _track(2, range(13, 18), 130)  # centre 140 at frame 13, +10 a frame
    assert join_reannotated(np.vstack([single, later]))[1] == [Join(1, 2, 3, 0.0)]
    two_singles = np.vstack([single, _track(2, [13], 130)])
    assert join_reannotated(two_singles)[1] == []  # no velocity to extrapolate with


@pytest.mark.parametrize(
    ("gt", "kwargs", "message"),
    [
        (FRUIT, {"max_gap": 0}, "max_gap: a whole number of frames >= 1, got 0"),
        (FRUIT, {"max_gap": 2.5}, "max_gap: a whole number"),
        (FRUIT, {"max_error": float("nan")}, "max_error: a finite number of box sides > 0"),
        (FRUIT, {"size_ratio": 0.5}, "size_ratio: a finite ratio >= 1, got 0.5"),
        (FRUIT, {"size_ratio": "2"}, "size_ratio: a finite ratio >= 1, got '2'"),
        (FRUIT[:, :4], {}, r"gt: finite rows \(N, >=6\) .*, got \(10, 4\)"),
        (np.vstack([FRUIT, FRUIT[:1]]), {}, "gt: id 1 appears twice in frame 1"),
    ],
)
def test_bad_arguments(gt: np.ndarray, kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        join_reannotated(gt, **kwargs)


def _named_class_file(path: Path, gt: np.ndarray) -> Path:
    path.write_text(
        "".join(
            f"{f:g},Ripe_,{i:g},{x:g},{y:g},{w:g},{h:g},-1,-1,-1,0\n"
            for f, i, x, y, w, h in gt[:, :6]
        )
    )
    return path


def test_cli_writes_joined_ids_and_joins_csv(tmp_path: Path) -> None:
    src = _named_class_file(tmp_path / "src.txt", np.vstack([FRUIT, _track(5, range(19, 25), 193)]))
    out = tmp_path / "seq"
    args = ["convert", "strawberry", str(src), "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--join-reannotated"])
    assert result.exit_code == 0, result.output
    assert "joined 1 re-annotated ids: 2 -> 1" in result.output
    assert (out / "joins.csv").read_text() == "from_id,to_id,gap_frames,error_sides\n1,5,9,0.1500\n"
    assert _ids(read_gt(out / "gt" / "gt.txt")) == [1]
    assert "joins.csv" in json.loads((out / "croptrack.json").read_text())["outputs"]
    # without the flag the ids stay as annotated, and the earlier joins.csv goes with --overwrite
    assert CliRunner().invoke(app, args).exit_code == 2
    result = CliRunner().invoke(app, [*args, "--overwrite"])
    assert result.exit_code == 0, result.output
    assert "re-annotated" not in result.output
    assert _ids(read_gt(out / "gt" / "gt.txt")) == [1, 5]
    assert not (out / "joins.csv").exists()
    assert "joins.csv" not in json.loads((out / "croptrack.json").read_text())["outputs"]


def test_cli_never_replaces_a_joins_csv_it_did_not_write(tmp_path: Path) -> None:
    src = _named_class_file(tmp_path / "src.txt", FRUIT)
    out = tmp_path / "seq"
    out.mkdir()
    (out / "joins.csv").write_text("mine\n")
    args = ["convert", "strawberry", str(src), "--out", str(out), "--overwrite"]
    result = CliRunner().invoke(app, [*args, "--join-reannotated"])
    assert result.exit_code == 2
    assert "joins.csv: exists and no croptrack run wrote it" in result.output
    assert CliRunner().invoke(app, args).exit_code == 0  # not an output without the flag
    assert (out / "joins.csv").read_text() == "mine\n"


def test_real_strawberry_file(tmp_path: Path) -> None:
    if not STRAWBERRY.is_file():
        pytest.skip(f"shared data not found at {STRAWBERRY}")
    convert_named_class_gt(STRAWBERRY, tmp_path / "aiwei_1")
    gt = read_gt(tmp_path / "aiwei_1" / "gt" / "gt.txt")
    joined, joins = join_reannotated(gt)
    assert (len(joins), len(_ids(gt)), len(_ids(joined))) == (31, 169, 138)
    errors = np.array([j.error_sides for j in joins])
    assert (errors <= 0.91).sum() == 27
    np.testing.assert_allclose(errors[27:], [1.14, 1.32, 1.59, 1.76], atol=0.005)
    assert Join(310, 311, 2, pytest.approx(0.1775, abs=1e-4)) in joins
    assert join_reannotated(gt, max_error=100)[1][31].error_sides == pytest.approx(3.12, abs=0.005)
