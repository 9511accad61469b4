"""Named-class (strawberry) ground truth -> MOTChallenge sequence."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.errors import InputError
from croptrack.eval import evaluate
from croptrack.io import SeqInfo, convert_named_class_gt, read_gt, read_seqinfo

SHARED = Path(__file__).resolve().parents[2] / "shared"
STRAWBERRY = SHARED / "data" / "strawberry-gt" / "aiwei_1" / "gt" / "gt.txt"

SMALL = (
    "3,Ripe_,7,10,20,30,40,-1,-1,-1,0\n"
    "\n"
    "1,Unripe_,2,1.5,2,3,4,-1,-1,-1,0\n"
    "3,Unripe_,2,5,6,7,8,-1,-1,-1,0,\n"
    "4,Disease_,9,0,0,1,1\n"
)


def _src(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "src.txt"
    path.write_text(text)
    return path


def test_small_file(tmp_path: Path) -> None:
    out = tmp_path / "berries"
    classes = convert_named_class_gt(_src(tmp_path, SMALL), out, frame_rate=10.0)
    assert classes == {"Disease_": 1, "Ripe_": 2, "Unripe_": 3}
    assert json.loads((out / "classes.json").read_text()) == classes
    assert read_seqinfo(out) == SeqInfo("berries", 10.0, 4, 1280, 720)
    np.testing.assert_array_equal(
        read_gt(out / "gt" / "gt.txt"),
        [
            [3, 7, 10, 20, 30, 40, 1, 2, 1],
            [1, 2, 1.5, 2, 3, 4, 1, 3, 1],
            [3, 2, 5, 6, 7, 8, 1, 3, 1],
            [4, 9, 0, 0, 1, 1, 1, 1, 1],
        ],
    )


@pytest.mark.parametrize(
    ("bad_line", "problem"),
    [
        ("2,Ripe_,1,2,3", "found 5 columns, expected 7 to 11"),
        ("2,1,1,2,3,4,5,-1,-1,-1,0", "column 2 ('1') is not a class name: unknown layout"),
        ("2,Ripe_,1,2,x,4,5", "column 5 ('x') is not a number"),
        ("2,Ripe_,1,2,3,nan,5", "column 6 is nan (must be finite)"),
        ("2,Ripe_,1,2,3,0,5", "width 0 is not positive"),
        ("0,Ripe_,1,2,3,4,5", "frame 0 is < 1"),
        ("1,Ripe_,7,2,3,4,5", "id 7 appears twice in frame 1 (first at line 1)"),
    ],
)
def test_errors_name_file_and_line(tmp_path: Path, bad_line: str, problem: str) -> None:
    src = _src(tmp_path, f"1,Ripe_,7,1,1,2,2,-1,-1,-1,0\n\n{bad_line}\n")
    with pytest.raises(InputError) as info:
        convert_named_class_gt(src, tmp_path / "out")
    assert str(info.value).startswith(f"{src}:3: ")
    assert problem in str(info.value)
    assert not (tmp_path / "out").exists()  # nothing written on failure


def test_empty_source(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no boxes to convert"):
        convert_named_class_gt(_src(tmp_path, "\n"), tmp_path / "out")


def test_cli(tmp_path: Path) -> None:
    out = tmp_path / "seq"
    result = CliRunner().invoke(
        app, ["convert", "strawberry", str(_src(tmp_path, SMALL)), "--out", str(out), "--fps", "15"]
    )
    assert result.exit_code == 0, result.output
    assert "Disease_=1, Ripe_=2, Unripe_=3" in result.output
    assert read_seqinfo(out).frame_rate == 15.0
    bad = CliRunner().invoke(app, ["convert", "strawberry", str(tmp_path / "no.txt"), "--out", "x"])
    assert bad.exit_code == 2
    assert bad.output.strip() == f"error: {tmp_path / 'no.txt'}: ground truth file not found"


def test_real_strawberry_file(tmp_path: Path) -> None:
    if not STRAWBERRY.is_file():
        pytest.skip(f"shared data not found at {STRAWBERRY}")
    out = tmp_path / "aiwei_1"
    classes = convert_named_class_gt(STRAWBERRY, out)
    names = ["Disease_", "Flower_", "Ripe2_", "Ripe4_", "Ripe7_", "Ripe_", "Unripe_"]
    assert classes == {name: k for k, name in enumerate(names, start=1)}
    info = read_seqinfo(out)
    assert (info.seq_length, info.width, info.height, info.frame_rate) == (2289, 1280, 720, 30.0)
    gt = read_gt(out / "gt" / "gt.txt")
    assert gt.shape == (4840, 9)
    assert (gt[:, 0].min(), gt[:, 0].max()) == (25, 2289)
    assert len(np.unique(gt[:, 1])) == 169
    counts = dict(zip(*np.unique(gt[:, 7], return_counts=True), strict=True))
    assert counts == {1: 118, 2: 56, 3: 161, 4: 266, 5: 378, 6: 358, 7: 3503}
    results = tmp_path / "results"
    results.mkdir()
    shutil.copy(out / "gt" / "gt.txt", results / "aiwei_1.txt")
    scores = evaluate(tmp_path, results, ["aiwei_1"])["aiwei_1"]
    for key in ("HOTA", "DetA", "AssA", "MOTA", "IDF1", "IDP", "IDR"):
        assert scores[key] == pytest.approx(100.0), key
    assert scores["IDsw"] == 0
