"""Output sinks: each writes a valid file atomically on close, also after an interruption."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from croptrack.counting import ZoneSpec
from croptrack.counting.stitch import drawn_rows
from croptrack.errors import ConfigError, InputError
from croptrack.io import read_results
from croptrack.pipeline import FrameResult, TrackOptions, run_sinks
from croptrack.sinks import CountsSink, MotSink, SummarySink, VideoSink, output_sinks
from croptrack.sinks.video import Mpeg4Writer, id_colour


def _tracks(*rows: tuple[float, ...]) -> np.ndarray:
    """(M, 8) tracks x1, y1, x2, y2, id, score, cls, det_index."""
    return np.array(rows, dtype=np.float64).reshape(-1, 8)


def test_mot_sink_writes_rows_on_close(tmp_path: Path) -> None:
    sink = MotSink(tmp_path / "seq.txt")
    sink.add(1, None, _tracks((10, 20, 30, 60, 1, 0.9, 0, 0)))
    sink.add(2, None, _tracks())
    sink.add(3, None, _tracks((12, 20, 32, 60, 1, 0.8, 0, 0), (0, 0, 5, 5, 2, 0.7, 0, 1)))
    assert not sink.path.exists()
    sink.close()
    rows = read_results(sink.path)
    assert rows[:, :2].tolist() == [[1, 1], [3, 1], [3, 2]]
    np.testing.assert_allclose(rows[0, 2:7], [10, 20, 20, 40, 0.9])
    # each row's detection among its frame's, for the counting stage (and which are drawn)
    assert sink.det_index.tolist() == [0, 0, 1] and not drawn_rows(sink.det_index).any()


def test_counts_sink_filters_short_tracks_and_uses_majority_class(tmp_path: Path) -> None:
    sink = CountsSink(tmp_path, min_track_length=3, names={4: "ripe"})
    for frame, cls in enumerate((4, 4, 1, 4), start=1):  # id 1: class 4 three times of four
        sink.add(frame, None, _tracks((0, 0, 9, 9, 1, 0.9, cls, 0), (20, 0, 29, 9, 9, 0.9, 1, 1)))
    sink.add(5, None, _tracks((40, 0, 49, 9, 5, 0.9, 1, 0)))  # id 5: one frame, not counted
    assert sink.counts() == {1: 1, 4: 1}
    sink.close()
    rows = list(csv.reader((tmp_path / "counts.csv").open()))
    assert rows == [
        ["class", "objects", "min_track_length", "name"],
        ["1", "1", "3", "1"],
        ["4", "1", "3", "ripe"],
        ["all", "2", "3", "all"],
    ]
    assert (tmp_path / "counts.png").read_bytes().startswith(b"\x89PNG")
    assert not (tmp_path / "zones.csv").exists()  # no line, no zone
    with pytest.raises(ValueError):
        CountsSink(tmp_path, min_track_length=0)


def test_video_sink_renames_a_complete_file_at_close(tmp_path: Path) -> None:
    sink = VideoSink(tmp_path / "run.mp4", fps=10, min_track_length=2)
    image = np.full((96, 128, 3), 40, np.uint8)
    for f in range(1, 8):
        sink.add(f, image, _tracks((5 + f, 10, 40 + f, 50, 3, 0.9, 0, 0)))
    assert not sink.path.exists()  # still writing under a temporary name
    sink.close()
    cap = cv2.VideoCapture(str(sink.path))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 7
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (128, 96)
    assert [p.name for p in tmp_path.iterdir()] == ["run.mp4"]


def test_mpeg4_writer_keeps_the_frames_codec_and_rate(tmp_path: Path) -> None:
    # A smooth gradient that moves 2 px a frame: what comes back is the same picture (MPEG-4 at
    # 0.25 bit/pixel leaves a mean absolute error of a few grey levels), as mp4v, at 12.5 fps.
    x = np.arange(160, dtype=np.float64)
    frames = [
        np.dstack([np.tile(np.uint8(128 + 100 * np.sin((x + 2 * f) / 20)), (120, 1))] * 3)
        for f in range(10)
    ]
    writer = Mpeg4Writer(tmp_path / "w.mp4", fps=12.5, size=(160, 120))
    for frame in frames:
        writer.write(frame)
    writer.release()
    writer.release()  # a second release is a no-op
    with av.open(str(tmp_path / "w.mp4")) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.codec_tag) == ("mpeg4", "mp4v")
    cap = cv2.VideoCapture(str(tmp_path / "w.mp4"))
    assert cap.get(cv2.CAP_PROP_FPS) == 12.5
    back = [cap.read()[1] for _ in range(10)]
    assert cap.read()[0] is False  # exactly the 10 frames written
    errors = [np.abs(a.astype(int) - b).mean() for a, b in zip(frames, back, strict=True)]
    assert max(errors) < 4.0


def test_video_sink_pads_odd_frame_sizes_and_names_unwritable_files(tmp_path: Path) -> None:
    sink = VideoSink(tmp_path / "odd.mp4", fps=10)
    for f in range(1, 4):  # 4:2:0 needs even sizes: one column and one row are repeated
        sink.add(f, np.full((45, 61, 3), 200, np.uint8), _tracks())
    sink.close()
    cap = cv2.VideoCapture(str(sink.path))
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (62, 46)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    bad = VideoSink(tmp_path / "video.notaformat", fps=10)
    with pytest.raises(InputError, match=r"video\.notaformat: cannot write an mp4v video"):
        bad.add(1, np.zeros((8, 8, 3), np.uint8), _tracks())
    assert list(tmp_path.glob("*notaformat*")) == []  # nothing left behind
    with pytest.raises(ValueError, match="frame rate must be > 0, got 0"):
        VideoSink(tmp_path / "v.mp4", fps=0)


def test_video_sink_draws_boxes_in_the_id_colour(tmp_path: Path) -> None:
    sink = VideoSink(tmp_path / "v.mp4", fps=10)
    image = np.zeros((100, 100, 3), np.uint8)
    drawn = sink.draw(1, image, _tracks((20, 40, 80, 90, 7, 0.9, 0, 0)))
    assert image.max() == 0  # the input frame is left alone
    assert tuple(drawn[65, 20]) == id_colour(7)  # left edge of the box
    assert id_colour(7) != id_colour(8)


def test_video_sink_shrinks_wide_frames_and_their_boxes(tmp_path: Path) -> None:
    # 128 x 96 frames into a 64 px wide video: 64 x 48, and a box at (20, 40)-(80, 90) is drawn
    # at half of it, (10, 20)-(40, 45). The caller's tracks keep their full-size coordinates.
    sink = VideoSink(tmp_path / "small.mp4", fps=10, max_width=64)
    seen = []
    draw = sink.draw

    def spy(frame: int, image: np.ndarray, tracks: np.ndarray) -> np.ndarray:
        seen.append((image.shape, tracks.copy()))
        return draw(frame, image, tracks)

    sink.draw = spy  # type: ignore[method-assign]
    tracks = _tracks((20, 40, 80, 90, 7, 0.9, 0, 0))
    for f in range(1, 4):
        sink.add(f, np.full((96, 128, 3), 90, np.uint8), tracks)
    sink.close()
    assert seen[0][0] == (48, 64, 3)
    np.testing.assert_allclose(seen[0][1][0, :5], [10, 20, 40, 45, 7])
    np.testing.assert_allclose(tracks[0, :4], [20, 40, 80, 90])
    cap = cv2.VideoCapture(str(sink.path))
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (64, 48)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    # Frames no wider than max_width are written as they are.
    narrow = VideoSink(tmp_path / "as-is.mp4", fps=10, max_width=640)
    narrow.add(1, np.zeros((96, 128, 3), np.uint8), _tracks())
    narrow.close()
    cap = cv2.VideoCapture(str(narrow.path))
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (128, 96)
    for bad in (10, -1, 2.5):
        with pytest.raises(ConfigError, match="--video-width must be 0 .* or at least 64 px"):
            VideoSink(tmp_path / "x.mp4", fps=10, max_width=bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="--video-width"):
        TrackOptions(video_width=32)  # checked before a run (or a batch) starts


def test_video_sink_draws_a_run_without_images_on_black_at_its_own_size(tmp_path: Path) -> None:
    # Blank frames of 16000 x 8000 (guessed from far boxes) are never made: the video is black
    # at 1920 x 960 (MAX_BLANK_SIDE), a box at (8000, 4000)-(8800, 4400) drawn at 0.12 of it,
    # (960, 480)-(1056, 528); the caller's tracks keep their coordinates.
    sink = VideoSink(tmp_path / "blank.mp4", fps=10, blank=(16000, 8000))
    seen = []
    draw = sink.draw

    def spy(frame: int, image: np.ndarray, tracks: np.ndarray) -> np.ndarray:
        seen.append((image.shape, int(image.max()), tracks.copy()))
        return draw(frame, image, tracks)

    sink.draw = spy  # type: ignore[method-assign]
    tracks = _tracks((8000, 4000, 8800, 4400, 3, 0.9, 0, 0))
    for f in (1, 2):
        sink.add(f, None, tracks)
    sink.close()
    assert [(shape, peak) for shape, peak, _ in seen] == [((960, 1920, 3), 0)] * 2
    np.testing.assert_allclose(seen[0][2][0, :4], [960, 480, 1056, 528])
    np.testing.assert_allclose(tracks[0, :4], [8000, 4000, 8800, 4400])
    cap = cv2.VideoCapture(str(sink.path))
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (1920, 960)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 2


def test_summary_sink(tmp_path: Path) -> None:
    sink = SummarySink(tmp_path / "summary.json", min_track_length=2, meta={"source": "x"})
    sink.add(1, None, _tracks((0, 0, 9, 9, 1, 0.9, 0, 0), (20, 0, 29, 9, 2, 0.9, 0, 1)))
    sink.add(2, None, _tracks((0, 0, 9, 9, 1, 0.9, 0, 0)))
    sink.close(interrupted=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["source"] == "x"
    assert (summary["frames"], summary["tracks"], summary["counted"]) == (2, 2, 1)
    assert summary["interrupted"] is True
    assert set(summary["versions"]) == {"croptrack", "numpy", "opencv", "python"}


class _Recorder:
    def __init__(self) -> None:
        self.frames: list[int] = []
        self.closed: bool | None = None

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        self.frames.append(frame)

    def close(self, interrupted: bool = False) -> None:
        self.closed = interrupted


def test_run_sinks_closes_sinks_after_ctrl_c() -> None:
    def results():
        for f in range(1, 4):
            yield FrameResult(f, _tracks())
        raise KeyboardInterrupt

    sink = _Recorder()
    with pytest.raises(KeyboardInterrupt):
        run_sinks(results(), [sink])
    assert sink.frames == [1, 2, 3] and sink.closed is True

    sink = _Recorder()
    stats = run_sinks((FrameResult(f, _tracks()) for f in (1, 2)), [sink], total=2, progress=True)
    assert stats.frames == 2 and stats.fps > 0 and sink.closed is False


def test_output_sinks_lists_the_outputs(tmp_path: Path) -> None:
    sinks = output_sinks(tmp_path, "seq", fps=30, min_track_length=5, video=False)
    assert [type(s).__name__ for s in sinks] == [
        "MotSink",
        "CountedSink",
        "CountsSink",
        "SummarySink",
    ]
    counts = ["counts.csv", "counts.png"]
    assert sinks[-1].meta["outputs"] == ["seq.txt", "seq.counted.txt", *counts, "summary.json"]
    line = ZoneSpec("line1", (0, 5, 9, 5))
    sinks = output_sinks(tmp_path, "seq", fps=30, min_track_length=5, video=False, zones=[line])
    assert sinks[-1].meta["outputs"][2:-1] == [*counts, "zones.csv"]
