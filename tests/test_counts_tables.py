"""The counts people read: counts.csv with class names, the running count and its plot, the
season's table of a batch, and the same counts from a track file's rows as from a live run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from croptrack.batch.manifest import Manifest
from croptrack.counting.tables import (
    count_rows,
    counts_csv,
    parse_class_names,
    read_counts,
    resolve_class_names,
    season_csv,
)
from croptrack.errors import ConfigError, InputError
from croptrack.io.mot import mot_rows
from croptrack.sinks.counts import CountsSink
from croptrack.sinks.video import VideoSink


def _tracks(*rows: tuple[float, ...]) -> np.ndarray:
    return np.array(rows, dtype=np.float64).reshape(-1, 8)


# (frame, tracks): id 1 (class 0) in frames 1-3, id 2 (class 1) in 4-5, id 3 once: with a minimum
# length of 2, id 1 counts at frame 2, id 2 at frame 5, id 3 never.
FRAMES = [
    (1, _tracks((0, 0, 9, 9, 1, 0.9, 0, 0))),
    (2, _tracks((1, 0, 10, 9, 1, 0.9, 0, 0))),
    (3, _tracks((2, 0, 11, 9, 1, 0.9, 0, 0), (50, 0, 59, 9, 3, 0.8, 1, 1))),
    (4, _tracks((20, 0, 29, 9, 2, 0.9, 1, 0))),
    (5, _tracks((21, 0, 30, 9, 2, 0.9, 1, 0))),
    (6, _tracks()),
]


def _rows() -> np.ndarray:
    """FRAMES as MOT rows with the class in column 7 (as a gt.txt has it)."""
    rows = []
    for f, tracks in FRAMES:
        r = mot_rows(f, tracks)
        r[:, 7] = tracks[:, 6]
        rows.append(r)
    return np.concatenate(rows)


def test_counts_csv_keeps_the_old_columns_first_and_names_classes() -> None:
    text = counts_csv({0: 3, 2: 1}, 5, {0: "ripe", 1: "unripe"})
    assert text.splitlines() == [
        "class,objects,min_track_length,name",
        "0,3,5,ripe",
        "2,1,5,2",  # no name known: its id
        "all,4,5,all",
    ]


def test_a_track_files_rows_count_as_the_live_run(tmp_path: Path) -> None:
    live = CountsSink(tmp_path, min_track_length=2, names={1: "unripe"})
    for f, tracks in FRAMES:
        live.add(f, None, tracks)
    replay = count_rows(_rows()[::-1], min_track_length=2, n_frames=6)  # any row order
    assert live.counts() == replay.objects.counts() == {0: 1, 1: 1}
    frames, curves = live.curve()
    assert frames.tolist() == [0, 2, 5, 6]
    assert {c: n.tolist() for c, n in curves.items()} == {0: [0, 1, 1, 1], 1: [0, 0, 1, 1]}
    np.testing.assert_array_equal(replay.curve()[0], frames)
    live.close()
    rows = list(csv.reader((tmp_path / "counts.csv").open()))
    assert rows[1:] == [["0", "1", "2", "0"], ["1", "1", "2", "unripe"], ["all", "2", "2", "all"]]
    plot = cv2.imread(str(tmp_path / "counts.png"))
    assert plot is not None and plot.shape == (400, 800, 3)


def test_the_video_header_shows_the_count_counts_csv_writes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shown = []
    monkeypatch.setattr(
        "croptrack.sinks.video.header_text", lambda f, n, counts, names: shown.append(counts) or ""
    )
    video = VideoSink(tmp_path / "v.mp4", fps=10, min_track_length=2, threaded=False)
    counts = CountsSink(tmp_path, min_track_length=2)
    image = np.zeros((64, 96, 3), np.uint8)
    for f, tracks in FRAMES:
        video.add(f, image, tracks)
        counts.add(f, None, tracks)
        assert shown[-1] == counts.counts()  # frame by frame, not only at the end
    video.close()
    assert shown[1] == {0: 1} and shown[-1] == {0: 1, 1: 1}


def test_class_names_come_from_the_option_the_detector_or_classes_json(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    seq.mkdir()
    (seq / "classes.json").write_text('{"Ripe_": 1, "Unripe_": 7}')
    assert resolve_class_names(None, None, seq) == {1: "Ripe_", 7: "Unripe_"}
    assert resolve_class_names(None, {0: "boll"}, seq) == {0: "boll"}
    assert resolve_class_names({0: "mine"}, {0: "boll"}, seq) == {0: "mine"}
    assert resolve_class_names(None, None, tmp_path / "video.mp4") is None
    assert parse_class_names("3=flower, 0=ripe") == {0: "ripe", 3: "flower"}
    assert parse_class_names(str(seq / "classes.json")) == {1: "Ripe_", 7: "Unripe_"}
    with pytest.raises(ConfigError, match="expected ID=NAME pairs .*'ripe' is neither"):
        parse_class_names("0=unripe,ripe")
    (seq / "classes.json").write_text('{"Ripe_": 1, "Unripe_": 1}')
    with pytest.raises(InputError, match=r"classes.json: expected \{\"name\": id"):
        resolve_class_names(None, None, seq)
    with pytest.raises(InputError, match="class names file not found"):
        parse_class_names(str(tmp_path / "missing.json"))


def _done(out: Path, name: str, text: str) -> None:
    (out / name).mkdir(parents=True)
    (out / name / "counts.csv").write_text(text)


def test_a_batch_writes_the_seasons_counts_with_its_manifest(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _done(out, "row1", counts_csv({0: 3, 2: 1}, 5, {0: "ripe"}))
    _done(out, "row2", counts_csv({0: 4}, 5, {0: "ripe"}))
    _done(out, "old", "class,objects,min_track_length\n2,5,5\nall,5,5\n")  # before names
    manifest = Manifest.load(out)
    for name in ("row1", "row2", "old"):
        manifest.set(name, "pending", save=False)
    manifest.finish("row1", "done")
    manifest.finish("row2", "failed", error="stopped")  # not in the season's counts
    manifest.finish("old", "done")
    rows = list(csv.reader((out / "counts.csv").open()))
    assert rows == [
        ["source", "class", "name", "objects"],
        ["old", "2", "2", "5"],
        ["old", "all", "all", "5"],
        ["row1", "0", "ripe", "3"],
        ["row1", "2", "2", "1"],
        ["row1", "all", "all", "4"],
        ["all", "0", "ripe", "3"],
        ["all", "2", "2", "6"],
        ["all", "all", "all", "9"],
    ]
    assert json.loads((out / "manifest.json").read_text())["outputs"] == ["counts.csv"]
    Manifest.load(out)  # the batch's own table: a rerun may replace it


def test_a_batch_never_replaces_a_counts_csv_it_did_not_write(tmp_path: Path) -> None:
    (tmp_path / "counts.csv").write_text("my own counts\n")
    with pytest.raises(ConfigError, match="counts.csv: exists and no croptrack batch wrote it"):
        Manifest.load(tmp_path)
    (tmp_path / "manifest.json").write_text('{"version": 1, "sources": {}}')  # before the table
    with pytest.raises(ConfigError, match="its manifest.json does not list it"):
        Manifest.load(tmp_path)


def test_the_seasons_table_sums_the_counting_stages_counts_where_every_source_has_them(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    _done(out, "row1", counts_csv({0: 3, 2: 1}, 5, {0: "ripe"}, counted={0: 4, 2: 1}))
    _done(out, "row2", counts_csv({0: 4}, 5, {0: "ripe"}, counted={0: 5}))
    manifest = Manifest.load(out)
    for name in ("row1", "row2"):
        manifest.set(name, "pending", save=False)
        manifest.finish(name, "done")
    rows = list(csv.reader((out / "counts.csv").open()))
    assert rows == [
        ["source", "class", "name", "objects", "counted"],
        ["row1", "0", "ripe", "3", "4"],
        ["row1", "2", "2", "1", "1"],
        ["row1", "all", "all", "4", "5"],
        ["row2", "0", "ripe", "4", "5"],
        ["row2", "all", "all", "4", "5"],
        ["all", "0", "ripe", "7", "9"],
        ["all", "2", "2", "1", "1"],
        ["all", "all", "all", "8", "10"],
    ]
    _done(out, "row3", counts_csv({0: 2}, 5, None))  # --no-counting: no season's counted
    manifest.set("row3", "pending", save=False)
    manifest.finish("row3", "done")
    assert next(csv.reader((out / "counts.csv").open())) == ["source", "class", "name", "objects"]


def test_read_counts_names_a_file_that_is_not_a_counts_csv(tmp_path: Path) -> None:
    (tmp_path / "counts.csv").write_text("class,objects\nripe,many\n")
    with pytest.raises(InputError, match=r"counts.csv: not a croptrack counts.csv"):
        read_counts(tmp_path / "counts.csv")
    assert season_csv({}).splitlines() == ["source,class,name,objects", "all,all,all,0"]
