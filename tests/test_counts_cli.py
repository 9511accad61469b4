"""`croptrack track --line/--zone/--class-names` and `croptrack count` end to end: two boxes
cross a line, one up and one down, on blank frames."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.io.mot import SeqInfo, write_det, write_seqinfo

N_FRAMES = 24
LINE = "0,100,320,100"  # left to right across the frame at y = 100: up is in


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Box A (x 40-60) rises from y 180 to 4, box B (x 200-220) falls from 4 to 180, 8 px a
    frame: each crosses y = 100 once, A up (in), B down (out)."""
    folder = tmp_path_factory.mktemp("data") / "gate"
    write_seqinfo(folder / "seqinfo.ini", SeqInfo("gate", 10.0, N_FRAMES, 320, 240))
    rows = [
        [f, -1, x, top, 20, 20, 0.95]
        for f in range(1, N_FRAMES + 1)
        for x, top in ((40, 188 - 8 * f), (200, -4 + 8 * f))
    ]
    write_det(folder / "det" / "det.txt", np.array(rows, dtype=np.float64))
    return folder


def _run(*args: str | Path):
    return CliRunner().invoke(app, list(map(str, args)))


def _table(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.open()))


def test_track_counts_a_line_both_ways_and_names_the_class(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["track", seq, "--no-images", "--embedder", "none", "--no-video", "--no-progress"]
    result = _run(*args, "--out", out, "--line", LINE, "--zone", "0,0,320,0,320,100,0,100",
                  "--class-names", "0=strawberry")  # fmt: skip
    assert result.exit_code == 0, result.output
    zones = [
        (r["zone"], r["direction"], r["name"], r["objects"]) for r in _table(out / "zones.csv")
    ]
    assert zones == [
        ("line1", "in", "strawberry", "1"),
        ("line1", "in", "all", "1"),
        ("line1", "out", "strawberry", "1"),
        ("line1", "out", "all", "1"),
        ("zone1", "entered", "strawberry", "2"),  # A from below, B first seen inside
        ("zone1", "entered", "all", "2"),
        ("zone1", "left", "strawberry", "1"),  # B, down out of it
        ("zone1", "left", "all", "1"),
    ]
    counts = _table(out / "counts.csv")
    assert [(r["class"], r["name"], r["objects"]) for r in counts] == [
        ("0", "strawberry", "2"),
        ("all", "all", "2"),
    ]
    summary = json.loads((out / "summary.json").read_text())
    assert {"counts.csv", "counts.png", "zones.csv"} <= set(summary["outputs"])
    # the standalone command on the run's tracks gives the same table
    again = _run("count", out / "gate.txt", "--line", LINE, "--zone", "0,0,320,0,320,100,0,100")
    assert again.exit_code == 0, again.output
    assert [r["objects"] for r in csv.DictReader(again.output.splitlines())] == [
        r[3] for r in zones
    ]
    assert _run(*args, "--out", out).exit_code == 2  # an earlier run: --overwrite needed
    result = _run(*args, "--out", out, "--overwrite")
    assert result.exit_code == 0, result.output
    assert not (out / "zones.csv").exists()  # the earlier run's, listed in its summary


def test_track_names_classes_from_the_sequences_classes_json(seq: Path, tmp_path: Path) -> None:
    named = tmp_path / "gate"
    shutil.copytree(seq, named)
    (named / "classes.json").write_text('{"Unripe_": 0}')  # as `croptrack convert` writes it
    out = tmp_path / "out"
    result = _run("track", named, "--no-images", "--embedder", "none", "--no-video",
                  "--no-progress", "--out", out)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert [r["name"] for r in _table(out / "counts.csv")] == ["Unripe_", "all"]


def test_count_without_zones_prints_counts_csv(seq: Path, tmp_path: Path) -> None:
    tracks = tmp_path / "tracks.txt"
    tracks.write_text("".join(f"{f},7,0,0,5,5,0.9,-1,-1,-1\n" for f in (1, 2, 3)))
    result = _run("count", tracks, "--min-track-length", "3", "--class-names", "-1=fruit")
    assert result.exit_code == 2 and "expected ID=NAME pairs" in result.output
    result = _run("count", tracks, "--min-track-length", "3")
    assert result.exit_code == 0, result.output
    assert result.output.splitlines() == [
        "class,objects,min_track_length,name",
        "-1,1,3,-1",
        "all,1,3,all",
    ]


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--line", "0,100,320", "--line '0,100,320': expected x1,y1,x2,y2 (4 numbers), got 3"),
        ("--zone", "0,0,1,1,2,2", "--zone '0,0,1,1,2,2': its points enclose no area"),
        ("--class-names", "ripe", "--class-names 'ripe': expected ID=NAME pairs"),
    ],
)
def test_bad_values_are_one_line_errors(
    seq: Path, tmp_path: Path, option: str, value: str, message: str
) -> None:
    for command in (["track", seq, "--no-images", "--out", tmp_path / "out"], ["count", "x.txt"]):
        result = _run(*command, option, value)
        assert result.exit_code == 2, result.output
        assert result.output.startswith(f"error: {message}") and result.output.count("\n") == 1
    assert not (tmp_path / "out").exists()  # refused before any work
