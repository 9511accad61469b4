"""Issue 12, item 3: a CLI that fits users' habits (roboflow `trackers track`, BoxMOT).

`--set` on track / batch / tune, webcam and stream sources (a fake VideoCapture), `--show`
with and without a display (monkeypatched), the frame rate's source, `--no-images`' frame
size, `--classes` and per-class counts in the video header, tune's embedder and best.yaml,
and summary.json's frame count after a Ctrl-C between two outputs.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import croptrack.batch
import croptrack.batch.cluster
import croptrack.batch.tune
from croptrack.appearance import DEFAULT_EMBEDDER
from croptrack.cli import app
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError
from croptrack.io import read_results
from croptrack.io.frames import camera_or_stream
from croptrack.sinks import video as video_sink
from croptrack.sinks.video import VideoSink, header_text

N_FRAMES, WIDTH, HEIGHT = 8, 320, 192
FAST = ["--embedder", "none", "--no-progress"]

DETECTOR = """
import numpy as np

class Detect:
    names = {2: "cotton", 7: "weed"}

    def __call__(self, frame):
        h, w = frame.shape[:2]
        return np.array([[10, 10, 50, 60, 0.9, 2], [w - 60, h - 60, w - 20, h - 10, 0.8, 7]])

detect = Detect()

def plain(frame):
    return detect(frame)
"""


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("habits")
    return render_sequence("cotton", out, n_frames=N_FRAMES, width=WIDTH, height=HEIGHT, seed=3)


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A detector module (boxes of classes 2 and 7; `detect` has names, `plain` has none)."""
    name = f"habits_det_{abs(hash(tmp_path)) % 10**8}"
    (tmp_path / f"{name}.py").write_text(DETECTOR)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def _cli(*args: str | Path):
    return CliRunner().invoke(app, [*map(str, args)])


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _one_line_error(result, *parts: str) -> str:
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert all(p in lines[0] for p in parts), lines[0]
    return lines[0]


# --------------------------------------------------------------------------- --set


def test_set_on_track_overrides_the_config(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = _cli("track", seq, "--out", out, "--no-video", "--set", "track_high_thresh=0.4",
                  "--set", "second_gate=none", *FAST)  # fmt: skip
    assert result.exit_code == 0, result.output
    tracker = _summary(out)["tracker"]
    assert (tracker["detections"]["high_thresh"], tracker["second"]["gate"]) == (0.4, "none")


def test_set_counting_reaches_the_counting_stage(seq: Path, tmp_path: Path) -> None:
    # the rendered detector scores below 1 (at most 0.9999): with every score rule at 1, no
    # track and no detection counts as an object, while the tracks stay as they are
    ones = [f"--set=counting.{k}=1" for k in ("min_score", "strong_score", "new_score")]
    result = _cli("track", seq, "--out", tmp_path / "ones", "--no-video", *ones, *FAST)
    assert result.exit_code == 0, result.output
    assert _cli("track", seq, "--out", tmp_path / "plain", "--no-video", *FAST).exit_code == 0
    counting = _summary(tmp_path / "ones")["counting"]
    assert (counting["min_score"], counting["strong_score"], counting["max_gap"]) == (1, 1, 2.0)
    assert _summary(tmp_path / "plain")["counting"]["min_score"] == 0.3  # the defaults
    tracks = [read_results(d / f"{seq.name}.txt") for d in (tmp_path / "ones", tmp_path / "plain")]
    assert len(tracks[0]) > 0 and np.array_equal(*tracks)
    assert len(read_results(tmp_path / "plain" / f"{seq.name}.counted.txt")) > 0
    assert len(read_results(tmp_path / "ones" / f"{seq.name}.counted.txt")) == 0


TRACK_AND_BATCH, EVERY = ("track", "batch"), ("track", "batch", "tune")  # tune: no counting


@pytest.mark.parametrize(
    ("item", "parts", "commands"),
    [
        ("nope=1", ("--set 'nope=1'", "unknown tracker parameter 'nope'"), EVERY),
        (
            "track_high_thresh=abc",
            ("--set 'track_high_thresh=abc'", "detections.high_thresh must be"),
            EVERY,
        ),
        ("frame_rate=10", ("--set frame_rate", "--fps"), EVERY),
        (
            "counting.nope=1",
            ("--set 'counting.nope=1'", "unknown counting parameter"),
            TRACK_AND_BATCH,
        ),
        (
            "counting.max_gap=0",
            ("--set 'counting.max_gap=0'", "counting.max_gap must be a number > 0"),
            TRACK_AND_BATCH,
        ),
        ("counting.max_gap", ("--set 'counting.max_gap'", "expected KEY=VALUE"), TRACK_AND_BATCH),
    ],
)
def test_set_is_validated_on_track_batch_and_tune(
    seq: Path, tmp_path: Path, item: str, parts: tuple[str, ...], commands: tuple[str, ...]
) -> None:
    for command in commands:
        out = tmp_path / command
        result = _cli(command, seq if command == "track" else seq.parent, "--out", out,
                      "--set", item, "--no-progress")  # fmt: skip
        _one_line_error(result, *parts)
        assert not (out / "summary.json").exists() and not (out / "trials.jsonl").exists()


def test_set_counting_is_refused_with_no_counting(seq: Path, tmp_path: Path) -> None:
    result = _cli("track", seq, "--out", tmp_path / "off", "--no-counting",
                  "--set", "counting.max_gap=3", "--no-progress")  # fmt: skip
    _one_line_error(result, "--set counting.max_gap=3", "never read with --no-counting")
    assert not (tmp_path / "off" / "summary.json").exists()


def _fake_cluster(monkeypatch: pytest.MonkeyPatch) -> None:
    class _Client:
        def __enter__(self) -> _Client:
            return self

        def __exit__(self, *exc: object) -> None:
            return None

    monkeypatch.setattr(croptrack.batch, "dask_client", lambda *a, **k: _Client())
    monkeypatch.setattr(croptrack.batch.cluster, "dashboard", lambda client: None)


def test_set_reaches_the_batch(seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def run_batch(client: object, found: list, out: Path, options: Any, **kw: Any) -> Any:
        seen["options"] = options
        return SimpleNamespace(failed=[], done=["x"], resumed=[], skipped=[], manifest=None)

    _fake_cluster(monkeypatch)
    monkeypatch.setattr(croptrack.batch, "run_batch", run_batch)
    result = _cli("batch", seq.parent, "--out", tmp_path / "out", "--set", "k1=25",
                  "--no-progress")  # fmt: skip
    assert result.exit_code == 0, result.output
    assert seen["options"].config.k1 == 25


# --------------------------------------------------------------------------- tune


def test_tune_defaults_to_tracks_embedder_and_passes_set(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: dict[str, Any] = {}

    def run_tune(client: object, dataset: Path, out: Path, **kw: Any) -> Any:
        seen.update(kw)
        trial = {"trial": 0, "params": {"k1": 20}, "metrics": {"HOTA": 0.5}}
        return SimpleNamespace(default=trial, best=trial, trials=[trial], best_yaml=out / "b.yaml")

    _fake_cluster(monkeypatch)
    monkeypatch.setattr(croptrack.batch.tune, "run_tune", run_tune)
    result = _cli("tune", seq.parent, "--out", tmp_path, "--set", "k2=4", "--no-progress")
    assert result.exit_code == 0, result.output
    assert seen["embedder"] == DEFAULT_EMBEDDER and seen["overrides"] == {"appearance.k2": 4}


class _Done:
    """A finished future (hashable, as Dask's are)."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def result(self) -> Any:
        return self.value

    def release(self) -> None:
        return None


class _SyncClient:
    """Runs each submitted task at once (no cluster: the search logic is what is tested)."""

    def submit(self, func: Any, *args: Any, **kwargs: Any) -> _Done:
        kwargs.pop("pure", None)
        return _Done(func(*args, **kwargs))


def test_tune_writes_only_what_it_searched_and_was_set(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(croptrack.batch.tune, "completed", lambda futures, **kw: list(futures))
    data = tmp_path / "data"
    shutil.copytree(seq, data / seq.name, ignore=shutil.ignore_patterns("img1"))
    result = croptrack.batch.tune.run_tune(
        _SyncClient(), data, tmp_path / "out", preset="default", n_trials=2,
        params=["track_high_thresh"], overrides={"second_gate": "none"}, progress=False,
    )  # fmt: skip
    best = yaml.safe_load(result.best_yaml.read_text())
    assert set(best) == {"preset", "second", "detections"}  # in their sections, as given
    assert best["preset"] == "default" and best["second"] == {"gate": "none"}
    assert set(best["detections"]) == {"high_thresh"}
    with pytest.raises(ConfigError, match="no images to embed .* give --embedder none"):
        croptrack.batch.tune.run_tune(_SyncClient(), data, tmp_path / "o", embedder="mobilenet")
    with pytest.raises(ConfigError, match="cannot be searched"):
        croptrack.batch.tune.run_tune(
            _SyncClient(), data, tmp_path / "out2", params=["track_high_thresh"],
            overrides={"track_high_thresh": 0.4}, progress=False,
        )  # fmt: skip


# --------------------------------------------------------------------------- camera, stream


class _FakeCapture:
    """cv2.VideoCapture of a camera or stream: a few frames at 12 fps, then the feed ends."""

    opened: list[Any] = []

    def __init__(self, target: Any, *backend_and_params: Any) -> None:
        _FakeCapture.opened.append(target)
        self.left = N_FRAMES

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return True

    def read(self) -> tuple[bool, np.ndarray | None]:
        if self.left == 0:
            return False, None
        self.left -= 1
        return True, np.full((HEIGHT, WIDTH, 3), 90, np.uint8)

    def get(self, prop: int) -> float:
        return 12.0 if prop == cv2.CAP_PROP_FPS else 0.0

    def release(self) -> None:
        self.left = 0


def test_camera_index_and_stream_urls_are_recognised(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert camera_or_stream("0") == 0 and camera_or_stream("2") == 2
    assert camera_or_stream("rtsp://cam.local:554/live/ch1") == "rtsp://cam.local:554/live/ch1"
    assert camera_or_stream("https://x.org/a.m3u8") == "https://x.org/a.m3u8"
    assert camera_or_stream("field.mp4") is None and camera_or_stream(Path("seq/img1")) is None
    (tmp_path / "0").mkdir()  # an existing folder named 0 stays a path
    assert camera_or_stream("0") is None


@pytest.mark.parametrize(
    ("source", "target", "name"),
    [("0", 0, "camera0"), ("rtsp://user:pw@cam.local/live/ch1", None, "ch1")],
)
def test_track_a_camera_or_stream(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plugin: str, source: str, target, name: str
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cv2, "VideoCapture", _FakeCapture)
    _FakeCapture.opened = []
    out = tmp_path / "out"
    result = _cli("track", source, "--detector", f"{plugin}:plain", "--out", out, "--no-video",
                  *FAST)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert _FakeCapture.opened == [source if target is None else target]  # the URL unfolded
    assert "frame rate 12 fps (from the stream)" in result.output
    assert _summary(out)["frames"] == N_FRAMES and (out / f"{name}.txt").is_file()


# --------------------------------------------------------------------------- --show


def test_show_without_a_display_says_so_and_tracks_on(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = _cli("track", seq, "--show", "--out", tmp_path, "--no-video", *FAST)
    assert result.exit_code == 0, result.output
    assert "--show: no display (DISPLAY and WAYLAND_DISPLAY are not set); tracking goes on" in (
        result.output
    )
    assert _summary(tmp_path)["frames"] == N_FRAMES


def test_show_with_a_headless_opencv_says_so(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_gui(*args: object) -> None:
        raise cv2.error("The function is not implemented")

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(cv2, "namedWindow", no_gui)
    monkeypatch.setattr(cv2, "imshow", no_gui)
    result = _cli("track", seq, "--show", "--out", tmp_path, "--no-video", *FAST)
    assert result.exit_code == 0, result.output
    assert "--show: this OpenCV has no window support (a headless build)" in result.output


def test_show_displays_frames_and_q_stops_like_ctrl_c(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shown: list[tuple[int, ...]] = []
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(cv2, "namedWindow", lambda *a: None)
    monkeypatch.setattr(cv2, "destroyWindow", lambda *a: None)
    monkeypatch.setattr(cv2, "imshow", lambda window, image: shown.append(image.shape))
    monkeypatch.setattr(cv2, "waitKey", lambda delay: ord("q") if len(shown) == 3 else -1)
    result = _cli("track", seq, "--show", "--out", tmp_path, *FAST)
    assert result.exit_code == 130 and "interrupted" in result.output, result.output
    assert shown == [(HEIGHT, WIDTH, 3)] * 3
    summary = _summary(tmp_path)
    assert summary["frames"] == 3 and summary["interrupted"] is True


# --------------------------------------------------------------------------- frame rate, size


def test_frame_rate_of_an_img1_folder_comes_from_seqinfo_above(seq: Path, tmp_path: Path) -> None:
    copy = tmp_path / seq.name
    shutil.copytree(seq, copy)
    ini = copy / "seqinfo.ini"
    ini.write_text(ini.read_text().replace("frameRate=30", "frameRate=12"))
    out = tmp_path / "out"
    result = _cli("track", copy / "img1", "--dets", copy / "det" / "det.txt", "--out", out,
                  "--no-video", *FAST)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert _summary(out)["tracker"]["frame_rate"] == 12.0
    assert f"frame rate 12 fps (from {ini})" in result.output


def test_frame_rate_of_a_video_comes_from_its_container(seq: Path, tmp_path: Path) -> None:
    video = tmp_path / "field.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 15, (WIDTH, HEIGHT))
    for image in sorted((seq / "img1").iterdir()):
        writer.write(cv2.imread(str(image)))
    writer.release()
    result = _cli("track", video, "--dets", seq / "det" / "det.txt", "--out", tmp_path / "o",
                  "--no-video", *FAST)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "frame rate 15 fps (from the video container)" in result.output
    assert _summary(tmp_path / "o")["frame_rate_from"] == "the video container"


def test_video_width_shrinks_the_annotated_video_only(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = _cli("track", seq, "--out", out, "--video-width", 160, *FAST)
    assert result.exit_code == 0, result.output
    cap = cv2.VideoCapture(str(out / f"{seq.name}.mp4"))
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (160, 96)
    full = tmp_path / "full"
    assert _cli("track", seq, "--out", full, "--no-video", *FAST).exit_code == 0
    np.testing.assert_array_equal(  # the tracks keep the frames' coordinates
        read_results(out / f"{seq.name}.txt"), read_results(full / f"{seq.name}.txt")
    )
    _one_line_error(_cli("track", seq, "--out", tmp_path / "b", "--video-width", 20, *FAST),
                    "--video-width must be 0", "at least 64 px, got 20")  # fmt: skip


def test_no_images_says_the_blank_frame_size(seq: Path, tmp_path: Path) -> None:
    result = _cli("track", seq, "--no-images", "--out", tmp_path / "a", *FAST)
    assert result.exit_code == 0, result.output
    assert f"--no-images: blank frames of 320x192 (from {seq / 'seqinfo.ini'})" in result.output
    bare = tmp_path / "bare"
    shutil.copytree(seq / "det", bare / "det")
    result = _cli("track", bare, "--no-images", "--out", tmp_path / "b", *FAST)
    assert result.exit_code == 0, result.output
    assert "--no-images: blank frames of 640x480 (from the smallest video size" in result.output
    result = _cli("track", bare, "--no-images", "--width", "400", "--out", tmp_path / "c", *FAST)
    assert "blank frames of 400x480 (from the smallest video size of the boxes, --width)" in (
        result.output
    )


# --------------------------------------------------------------------------- --classes


def test_classes_keep_some_classes_and_the_header_counts_them(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plugin: str
) -> None:
    texts: list[str] = []
    label = video_sink._label
    monkeypatch.setattr(
        video_sink, "_label", lambda image, text, *a: (texts.append(text), label(image, text, *a))
    )
    out = tmp_path / "all"
    result = _cli("track", seq, "--detector", f"{plugin}:detect", "--out", out, *FAST)
    assert result.exit_code == 0, result.output
    assert texts[-1] == f"frame {N_FRAMES}  tracks 2  count 2  (cotton: 1, weed: 1)"
    texts.clear()
    out = tmp_path / "cotton"
    result = _cli("track", seq, "--detector", f"{plugin}:detect", "--classes", "cotton",
                  "--out", out, *FAST)  # fmt: skip
    assert result.exit_code == 0, result.output
    rows = {r["class"]: r["objects"] for r in csv.DictReader((out / "counts.csv").open())}
    assert rows == {"2": "1", "all": "1"} and _summary(out)["classes"] == [2]
    assert texts[-1] == f"frame {N_FRAMES}  tracks 1  count 1  (cotton: 1)"
    result = _cli("track", seq, "--detector", f"{plugin}:plain", "--classes", "7",
                  "--out", tmp_path / "weed", *FAST)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert read_results(tmp_path / "weed" / f"{seq.name}.txt")[:, 1].tolist() == [1] * N_FRAMES


def test_classes_errors_are_one_line(seq: Path, tmp_path: Path, plugin: str) -> None:
    result = _cli("track", seq, "--detector", f"{plugin}:detect", "--classes", "tree",
                  "--out", tmp_path / "a", *FAST)  # fmt: skip
    _one_line_error(result, "--classes 'tree'", "the detector's: cotton, weed")
    result = _cli("track", seq, "--classes", "0", "--out", tmp_path / "b", *FAST)
    _one_line_error(result, "--classes", "--detector")


def test_header_text_names_classes_only_where_it_says_more() -> None:
    assert header_text(5, 3, {0: 4}) == "frame 5  tracks 3  count 4"
    assert header_text(5, 3, {2: 4, 7: 1}) == "frame 5  tracks 3  count 5  (class 2: 4, class 7: 1)"
    named = header_text(5, 3, {2: 4, 7: 1}, {2: "cotton"})
    assert named == "frame 5  tracks 3  count 5  (cotton: 4, class 7: 1)"


# --------------------------------------------------------------------------- summary.json


def test_ctrl_c_between_outputs_keeps_the_frame_counts_equal(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    add = VideoSink.add

    def add_then_stop(self: VideoSink, frame: int, image: Any, tracks: np.ndarray) -> None:
        add(self, frame, image, tracks)
        if frame == 4:  # Ctrl-C lands after the video took frame 4, before the counts did
            raise KeyboardInterrupt

    monkeypatch.setattr(VideoSink, "add", add_then_stop)
    result = _cli("track", seq, "--out", tmp_path, *FAST)
    assert result.exit_code == 130, result.output
    summary = _summary(tmp_path)
    cap = cv2.VideoCapture(str(tmp_path / f"{seq.name}.mp4"))
    video_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    last_result = int(read_results(tmp_path / f"{seq.name}.txt")[:, 0].max())
    assert summary["frames"] == video_frames == last_result == 4
    assert summary["outputs"] == [
        f"{seq.name}.txt",
        f"{seq.name}.mp4",
        f"{seq.name}.counted.txt",
        "counts.csv",
        "counts.png",
        "summary.json",
    ]
