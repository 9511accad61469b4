"""`croptrack track` end to end through Typer's runner: every source kind, outputs, errors."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError
from croptrack.io import read_det, read_results, write_det

N_FRAMES, WIDTH, HEIGHT = 20, 320, 192
CLOSEUP1 = (
    Path(__file__).resolve().parents[2]
    / "shared"
    / "data"
    / "public-detections"
    / "AgriSORT-Grapes"
    / "CloseUp1"
)
SUMMARY_KEYS = {
    "source",
    "detections",
    "config",
    "embedder",
    "tracker",
    "outputs",
    "frames",
    "fps",
    "tracks",
    "counted",
    "min_track_length",
    "interrupted",
    "versions",
}


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data")
    return render_sequence("cotton", out, n_frames=N_FRAMES, width=WIDTH, height=HEIGHT, seed=0)


def _track(*args: str | Path):
    return CliRunner().invoke(app, ["track", *map(str, args), "--no-progress"])


def _check_outputs(
    out: Path, name: str, frames: int, size: tuple[int, int], min_len: int = 5
) -> dict:
    """Every output exists and is valid; returns summary.json."""
    res = read_results(out / f"{name}.txt")
    assert len(res) and res[:, 0].max() <= frames
    cap = cv2.VideoCapture(str(out / f"{name}.mp4"))
    assert cap.isOpened()
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == frames
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == size
    cap.release()
    _, lengths = np.unique(res[:, 1], return_counts=True)
    rows = list(csv.DictReader((out / "counts.csv").open()))
    assert rows[-1]["class"] == "all"
    assert int(rows[-1]["objects"]) == int((lengths >= min_len).sum())
    assert sum(int(r["objects"]) for r in rows[:-1]) == int(rows[-1]["objects"])
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["frames"] == frames and summary["interrupted"] is False
    assert summary["tracks"] == len(lengths)
    assert set(summary["versions"]) >= {"croptrack", "numpy", "opencv"}
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    return summary


def test_mot_sequence_folder(seq: Path, tmp_path: Path) -> None:
    result = _track(seq, "--embedder", "hsv", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    summary = _check_outputs(tmp_path, seq.name, N_FRAMES, (WIDTH, HEIGHT))
    assert summary["embedder"] == "hsv" and summary["tracker"]["frame_rate"] == 30.0


def test_image_folder_with_dets(seq: Path, tmp_path: Path) -> None:
    result = _track(
        seq / "img1", "--dets", seq / "det" / "det.txt", "--embedder", "hsv", "--out", tmp_path,
        "--min-track-length", "3", "--config", "reid",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = _check_outputs(tmp_path, seq.name, N_FRAMES, (WIDTH, HEIGHT), min_len=3)
    assert summary["config"] == "reid"


def test_video_file_with_dets(seq: Path, tmp_path: Path) -> None:
    video = tmp_path / "field.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 15, (WIDTH, HEIGHT))
    for image in sorted((seq / "img1").iterdir()):
        writer.write(cv2.imread(str(image)))
    writer.release()
    out = tmp_path / "out"
    result = _track(video, "--dets", seq / "det" / "det.txt", "--embedder", "hsv", "--out", out)
    assert result.exit_code == 0, result.output
    summary = _check_outputs(out, "field", N_FRAMES, (WIDTH, HEIGHT))
    assert summary["tracker"]["frame_rate"] == pytest.approx(15.0)  # the container's rate


def test_no_video_and_fps_override(seq: Path, tmp_path: Path) -> None:
    result = _track(seq, "--embedder", "none", "--out", tmp_path, "--no-video", "--fps", "10")
    assert result.exit_code == 0, result.output
    assert not (tmp_path / f"{seq.name}.mp4").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["tracker"]["frame_rate"] == 10.0 and summary["embedder"] == "none"


@pytest.mark.skipif(not CLOSEUP1.is_dir(), reason="shared AgriSORT-Grapes data not present")
def test_detections_only_sequence_with_blank_frames(tmp_path: Path) -> None:
    result = _track(CLOSEUP1, "--no-images", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    summary = _check_outputs(tmp_path, "CloseUp1", 300, (1920, 1080))  # det.txt's last frame
    assert summary["images"] is False and summary["embedder"] == "none"


def test_sequence_without_images_asks_for_no_images(seq: Path, tmp_path: Path) -> None:
    bare = tmp_path / "bare"
    shutil.copytree(seq / "det", bare / "det")
    result = _track(bare, "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert result.output.strip() == f"error: {bare}: sequence has no images; use --no-images " \
        "(motion only)"  # fmt: skip
    result = _track(bare, "--no-images", "--width", "320", "--height", "192", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    _check_outputs(tmp_path, "bare", N_FRAMES, (320, 192))


DETECTOR = """
import numpy as np
calls = 0

def detect(frame):
    global calls
    calls += 1
    if calls > STOP_AT:
        raise KeyboardInterrupt
    h, w = frame.shape[:2]
    return np.array([[10, 10, 50, 60, 0.9, 2], [w - 60, h - 60, w - 20, h - 10, 0.8, 7]])
"""


def _plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, stop_at: int) -> str:
    (tmp_path / f"{name}.py").write_text(DETECTOR.replace("STOP_AT", str(stop_at)))
    monkeypatch.syspath_prepend(str(tmp_path))
    return f"{name}:detect"


def test_detector_plugin(seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = _plugin(tmp_path, monkeypatch, "fake_detector_ok", 10**6)
    out = tmp_path / "out"
    result = _track(seq / "img1", "--detector", spec, "--embedder", "hsv", "--out", out)
    assert result.exit_code == 0, result.output
    summary = _check_outputs(out, seq.name, N_FRAMES, (WIDTH, HEIGHT))  # img1: its parent
    assert summary["detections"] == spec
    counts = {r["class"]: int(r["objects"]) for r in csv.DictReader((out / "counts.csv").open())}
    assert counts == {"2": 1, "7": 1, "all": 2}


REPLAY = """
import numpy as np
rows = np.loadtxt(DET, delimiter=",", ndmin=2)
calls = 0

def detect(frame):
    global calls
    calls += 1
    mine = rows[rows[:, 0] == calls]
    return np.column_stack([mine[:, 2:4], mine[:, 2:4] + mine[:, 4:6], mine[:, 6], 0 * mine[:, 6]])
"""


def test_a_detectors_boxes_reach_the_counting_stage_as_det_txt_ones_do(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the sequence's detections plus a fruit glimpsed in frames 10-11 (two boxes: too few for
    # the tracker to confirm, an object to the counting stage), once from det.txt and once
    # from a detector that gives the same boxes frame by frame: the same counted objects
    det = read_det(seq / "det" / "det.txt")
    glimpse = [[f, -1, 150, 170, 16, 16, 0.95, -1, -1, -1] for f in (10, 11)]
    write_det(tmp_path / "det.txt", np.vstack([det, glimpse]))
    (tmp_path / "replay.py").write_text(REPLAY.replace("DET", repr(str(tmp_path / "det.txt"))))
    monkeypatch.syspath_prepend(str(tmp_path))
    files = _track(seq / "img1", "--dets", tmp_path / "det.txt", "--embedder", "hsv",
                   "--no-video", "--out", tmp_path / "files")  # fmt: skip
    found = _track(seq / "img1", "--detector", "replay:detect", "--embedder", "hsv",
                   "--no-video", "--out", tmp_path / "found")  # fmt: skip
    assert files.exit_code == 0 and found.exit_code == 0, files.output + found.output
    name = f"{seq.name}.counted.txt"
    b = read_results(tmp_path / "found" / name)
    assert (tmp_path / "files" / name).read_bytes() == (tmp_path / "found" / name).read_bytes()
    tracks = read_results(tmp_path / "found" / f"{seq.name}.txt")
    assert not ((tracks[:, 2] == 150) & (tracks[:, 3] == 170)).any()  # never a track
    seen = b[(b[:, 2] == 150) & (b[:, 3] == 170)]
    assert seen[:, 0].tolist() == [10, 11] and seen[0, 1] not in tracks[:, 1]  # one object


def test_ctrl_c_keeps_partial_outputs(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = _plugin(tmp_path, monkeypatch, "fake_detector_stop", 6)
    out = tmp_path / "out"
    result = _track(seq, "--detector", spec, "--embedder", "hsv", "--out", out)
    assert result.exit_code == 130, result.output
    assert "interrupted" in result.output
    assert read_results(out / f"{seq.name}.txt")[:, 0].max() == 6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["frames"] == 6
    cap = cv2.VideoCapture(str(out / f"{seq.name}.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    assert (out / "counts.csv").is_file()


def _one_line_error(result, starts: str) -> None:
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {starts}"), result.output


def test_missing_source(tmp_path: Path) -> None:
    result = _track(tmp_path / "nope.mp4", "--out", tmp_path)
    _one_line_error(result, f"{tmp_path / 'nope.mp4'}: no such video file")


def test_missing_dets_file(seq: Path, tmp_path: Path) -> None:
    result = _track(seq / "img1", "--dets", tmp_path / "det.txt", "--out", tmp_path)
    _one_line_error(result, f"{tmp_path / 'det.txt'}: detection file not found")


def test_bad_det_file_names_file_and_line(seq: Path, tmp_path: Path) -> None:
    bad = tmp_path / "det.txt"
    lines = (seq / "det" / "det.txt").read_text().splitlines()
    lines[2] = lines[2].replace(lines[2].split(",")[3], "abc", 1)
    bad.write_text("\n".join(lines) + "\n")
    result = _track(seq / "img1", "--dets", bad, "--out", tmp_path / "out")
    _one_line_error(result, f"{bad}:3: column 4 ('abc') is not a number")


def test_unknown_preset(seq: Path, tmp_path: Path) -> None:
    result = _track(seq, "--config", "nonsense", "--out", tmp_path)
    _one_line_error(result, "unknown preset 'nonsense'")


def test_unreadable_video(seq: Path, tmp_path: Path) -> None:
    video = tmp_path / "broken.mp4"
    video.write_bytes(b"not a video at all" * 100)
    result = _track(video, "--dets", seq / "det" / "det.txt", "--out", tmp_path / "out")
    _one_line_error(result, f"{video}: ")
    assert not (tmp_path / "out").exists()


def test_unknown_detector_module(seq: Path, tmp_path: Path) -> None:
    result = _track(seq, "--detector", "no_such_module_xyz:detect", "--out", tmp_path)
    _one_line_error(result, "--detector 'no_such_module_xyz:detect': cannot import")


def test_debug_flag_shows_the_exception(seq: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CROPTRACK_DEBUG", "")  # restored after the test
    result = CliRunner().invoke(app, ["--debug", "track", str(seq), "--config", "nonsense"])
    assert isinstance(result.exception, ConfigError)


@pytest.mark.parametrize("command", [[], ["demo"], ["track"], ["synth"], ["perturb"], ["convert"],
                                     ["eval"]])  # fmt: skip
def test_help_is_complete(command: list[str]) -> None:
    result = CliRunner().invoke(app, [*command, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output and "--help" in result.output


def test_default_embedder(seq: Path, tmp_path: Path) -> None:
    """The shipped MobileNetV2 embedder end to end (skipped where it cannot be built)."""
    from croptrack.appearance import get_embedder

    try:
        get_embedder("mobilenet")
    except Exception as exc:  # noqa: BLE001 - any missing runtime or weights file
        pytest.skip(f"mobilenet embedder unavailable: {exc}")
    result = _track(seq, "--out", tmp_path, "--no-video")
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "summary.json").read_text())["embedder"] == "mobilenet"


def test_track_options_are_built_from_the_flags_given() -> None:
    """`track` and `batch` build their TrackOptions with one explicit builder: the flags passed
    by name, --config with its --set overrides, --no-images / --no-video turned round; a
    flag a command lacks keeps the TrackOptions default, a name that is no field fails."""
    from croptrack.cli._common import track_options
    from croptrack.config import TrackerConfig
    from croptrack.runs import TrackOptions

    options = track_options(
        config="bytetrack", sets=None, no_images=True, no_video=False, embedder="none", fps=12.5
    )
    assert options.config == TrackerConfig.preset("bytetrack")
    assert (options.config_name, options.images, options.video) == ("bytetrack", False, True)
    assert (options.embedder, options.fps) == ("none", 12.5)
    assert options.timeout == TrackOptions().timeout  # a flag not given: the default
    with pytest.raises(TypeError):
        track_options(config="default", sets=None, no_images=False, no_video=False, bogus=1)
