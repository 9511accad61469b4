"""`croptrack eval`: table, JSON and CSV output; one-line errors with exit code 2."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.eval import METRIC_KEYS
from croptrack.io import SeqInfo, write_det, write_gt, write_results, write_seqinfo

BOX_A = (10.0, 10.0, 20.0, 20.0)
BOX_B = (100.0, 10.0, 20.0, 20.0)


@pytest.fixture
def folders(tmp_path: Path) -> tuple[Path, Path]:
    """Sequence "good": perfect results; "half": object 2 never tracked (MOTA 50, IDR 50)."""
    gt = np.array(
        [[t, obj, *box, 1, 1, 1] for t in range(1, 5) for obj, box in ((1, BOX_A), (2, BOX_B))]
    )
    gt_dir, res_dir = tmp_path / "gt", tmp_path / "res"
    for seq in ("good", "half"):
        write_gt(gt_dir / seq / "gt" / "gt.txt", gt)
        write_seqinfo(gt_dir / seq, SeqInfo(seq, 30.0, 4, 640, 480))
    write_results(res_dir / "good.txt", gt[:, :7])
    write_results(res_dir / "half.txt", gt[gt[:, 1] == 1, :7])
    return gt_dir, res_dir


def _run(*args: str):
    return CliRunner().invoke(app, ["eval", *args])


def test_eval_writes_table_json_and_csv(folders: tuple[Path, Path], tmp_path: Path) -> None:
    gt_dir, res_dir = folders
    out_json, out_csv = tmp_path / "out" / "scores.json", tmp_path / "out" / "scores.csv"
    result = _run(
        "--gt",
        str(gt_dir),
        "--results",
        str(res_dir),
        "--json",
        str(out_json),
        "--csv",
        str(out_csv),
    )
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert any(line.split()[:2] == ["good", "100.00"] for line in lines if line.strip())
    # "half": DetA = 4/8 = 0.5, AssA = 1, HOTA = sqrt(0.5); MOTA = 4/8; IDP = 1, IDR = 0.5
    half_row = next(line.split() for line in lines if line.strip().startswith("half"))
    assert half_row == [
        "half",
        "70.71",
        "50.00",
        "100.00",
        "50.00",
        "66.67",
        "100.00",
        "50.00",
        "0",
        "0",
    ]
    assert any(line.strip().startswith("COMBINED") for line in lines)

    scores = json.loads(out_json.read_text())
    assert list(scores) == ["good", "half", "COMBINED"]
    assert list(scores["half"]) == list(METRIC_KEYS)
    assert scores["half"]["MOTA"] == pytest.approx(50.0)
    assert scores["COMBINED"]["MOTA"] == pytest.approx(75.0)  # 12 of 16 boxes, no FP
    assert scores["COMBINED"]["IDsw"] == 0

    rows = list(csv.DictReader(out_csv.open()))
    assert [r["seq"] for r in rows] == ["good", "half", "COMBINED"]
    assert list(rows[0]) == ["seq", *METRIC_KEYS]
    assert float(rows[1]["IDF1"]) == pytest.approx(200 / 3)  # 2*4 / (2*4 + 0 + 4)


def test_eval_selected_sequences(folders: tuple[Path, Path], tmp_path: Path) -> None:
    gt_dir, res_dir = folders
    out_json = tmp_path / "s.json"
    result = _run(
        "--gt", str(gt_dir), "--results", str(res_dir), "--seqs", "half", "--json", str(out_json)
    )
    assert result.exit_code == 0, result.output
    assert list(json.loads(out_json.read_text())) == ["half", "COMBINED"]


def test_missing_folder_is_one_line_error(folders: tuple[Path, Path], tmp_path: Path) -> None:
    _, res_dir = folders
    result = _run("--gt", str(tmp_path / "nope"), "--results", str(res_dir))
    assert result.exit_code == 2
    assert result.output.strip() == f"error: {tmp_path / 'nope'}: ground-truth folder not found"


def test_bad_result_file_is_one_line_error(folders: tuple[Path, Path]) -> None:
    gt_dir, res_dir = folders
    bad = res_dir / "half.txt"
    bad.write_text("1,1,10,10,20,20,1\n2,1,10,ten,20,20,1\n")
    result = _run("--gt", str(gt_dir), "--results", str(res_dir))
    assert result.exit_code == 2
    assert result.output.strip() == f"error: {bad}:2: column 4 ('ten') is not a number"


def test_eval_prints_and_writes_counting_error(folders: tuple[Path, Path], tmp_path: Path) -> None:
    gt_dir, res_dir = folders
    out_counts = tmp_path / "counts.csv"
    result = _run(
        "--gt", str(gt_dir), "--results", str(res_dir), "--min-track-length", "4",
        "--counts", str(out_counts),
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    # second table: "half" counts 1 of 2 objects, an error of 0.5; both together 3 of 4
    # (nothing counted twice or false; object 2 missed)
    lines = [line.split() for line in result.output.splitlines()]
    assert ["half", "2", "1", "0.50", "0", "1", "0"] in lines
    rows = list(csv.DictReader(out_counts.open()))
    assert list(rows[0]) == ["seq", "true", "predicted", "CountErr", "double", "missed", "false"]
    assert [(r["seq"], float(r["CountErr"])) for r in rows] == [
        ("good", 0.0),
        ("half", 0.5),
        ("COMBINED", 0.25),
    ]
    # tracks shorter than --min-track-length are not counted
    result = _run("--gt", str(gt_dir), "--results", str(res_dir), "--min-track-length", "5")
    assert ["good", "2", "0", "1.00", "0", "2", "0"] in [
        line.split() for line in result.output.splitlines()
    ]


def test_eval_scores_a_counted_file_as_its_own_row(folders: tuple[Path, Path]) -> None:
    gt_dir, res_dir = folders
    rows = np.loadtxt(res_dir / "half.txt", delimiter=",")[:, :7]
    write_results(res_dir / "half.counted.txt", np.vstack([rows, rows[:1] + [0, 1, 0, 0, 0, 0, 0]]))
    result = _run("--gt", str(gt_dir), "--results", str(res_dir), "--min-track-length", "2")
    assert result.exit_code == 0, result.output
    lines = [line.split() for line in result.output.splitlines()]
    # a counted file's ids all count: object 1's id, and a one-frame id on object 1 (a double)
    assert ["half", "2", "1", "0.50", "0", "1", "0"] in lines
    assert ["half.counted", "2", "2", "0.00", "1", "1", "0"] in lines
    assert ["COMBINED.counted", "2", "2", "0.00", "1", "1", "0"] in lines
    assert "half.counted" in [row[0] for row in lines if len(row) == 10]  # TrackEval's table too


def test_eval_gives_the_objects_no_detection_covers(
    folders: tuple[Path, Path], tmp_path: Path
) -> None:
    gt_dir, res_dir = folders

    # "good": both objects detected, in frame 2 only; "half": object 1 in frames 1-4, object 2
    # never, then once 8 px off (IoU 12*20 / (800 - 240) = 0.43: it covers nothing)
    def det(rows: list[tuple[int, tuple[float, ...]]]) -> np.ndarray:
        return np.array([[t, -1, *box, 0.9, -1, -1, -1] for t, box in rows])

    write_det(gt_dir / "good" / "det" / "det.txt", det([(2, BOX_A), (2, BOX_B)]))
    shifted = (BOX_B[0] + 8, *BOX_B[1:])
    write_det(gt_dir / "half" / "det" / "det.txt", det([(t, BOX_A) for t in range(1, 5)]))
    result = _run("--gt", str(gt_dir), "--results", str(res_dir), "--min-track-length", "1")
    assert result.exit_code == 0, result.output
    lines = [line.split() for line in result.output.splitlines()]
    # half: object 2 never detected (unseen 1) and never tracked (missed 1)
    assert ["half", "2", "1", "0.50", "0", "1", "0", "1"] in lines
    assert ["good", "2", "2", "0.00", "0", "0", "0", "0"] in lines
    assert ["COMBINED", "4", "3", "0.25", "0", "1", "0", "1"] in lines
    write_det(gt_dir / "half" / "det" / "det.txt", det([(1, BOX_A), (3, shifted)]))
    write_results(res_dir / "half.counted.txt", np.loadtxt(res_dir / "half.txt", delimiter=","))
    out_counts = tmp_path / "counts.csv"
    result = _run(
        "--gt", str(gt_dir), "--results", str(res_dir), "--counts", str(out_counts),
        "--min-track-length", "1",
    )  # fmt: skip
    lines = [line.split() for line in result.output.splitlines()]
    assert ["half.counted", "2", "1", "0.50", "0", "1", "0", "1"] in lines
    assert ["COMBINED.counted", "2", "1", "0.50", "0", "1", "0", "1"] in lines
    rows = list(csv.DictReader(out_counts.open()))
    assert [(r["seq"], r["unseen"]) for r in rows] == [
        ("good", "0"), ("half", "1"), ("half.counted", "1"), ("COMBINED", "1"),
        ("COMBINED.counted", "1"),
    ]  # fmt: skip
    # one sequence without its detections: no floor, no column
    (gt_dir / "good" / "det" / "det.txt").unlink()
    result = _run("--gt", str(gt_dir), "--results", str(res_dir), "--min-track-length", "1")
    assert result.exit_code == 0, result.output
    assert "unseen" not in result.output
