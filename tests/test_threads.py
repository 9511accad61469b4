"""The pipeline's threads: order kept, errors raised on the loop's thread, outputs closed."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack import CropTrack, TrackerConfig
from croptrack.appearance import get_embedder
from croptrack.cli import app
from croptrack.data.synth import render_sequence
from croptrack.errors import InputError
from croptrack.io import read_results
from croptrack.pipeline import open_source, output_sinks, run_sinks, track_source
from croptrack.sinks import VideoSink
from croptrack.threads import Behind, ReadAhead

N_FRAMES, WIDTH, HEIGHT = 16, 256, 160


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data")
    return render_sequence("cotton", out, n_frames=N_FRAMES, width=WIDTH, height=HEIGHT, seed=1)


def _our_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("croptrack-")]


# --------------------------------------------------------------------------- ReadAhead


def test_read_ahead_keeps_order_and_stays_bounded() -> None:
    produced: list[int] = []

    def items() -> Iterator[int]:
        for i in range(200):
            produced.append(i)
            yield i

    ahead = ReadAhead(items(), depth=3)
    first = next(ahead)
    time.sleep(0.05)
    assert first == 0 and len(produced) <= 1 + 3 + 1  # the queue, plus one being handed over
    assert [first, *ahead] == list(range(200))
    ahead.close()
    assert not _our_threads()


def test_read_ahead_raises_the_producers_error_at_its_place() -> None:
    def items() -> Iterator[int]:
        yield 1
        yield 2
        raise InputError("frames/000003.jpg", "cannot read image (corrupt or unsupported format)")

    got: list[int] = []
    with ReadAhead(items()) as ahead, pytest.raises(InputError, match="000003.jpg: cannot read"):
        for item in ahead:
            got.append(item)
    assert got == [1, 2]
    assert next(ahead, None) is None  # ended


def test_read_ahead_hands_ctrl_c_over() -> None:
    def items() -> Iterator[int]:
        yield 1
        raise KeyboardInterrupt  # e.g. a detector plug-in stopping the run

    ahead = ReadAhead(items())
    assert next(ahead) == 1
    with pytest.raises(KeyboardInterrupt):
        next(ahead)
    ahead.close()


def test_read_ahead_close_stops_and_joins_the_thread_then_closes_the_generator() -> None:
    closed = threading.Event()

    def endless() -> Iterator[int]:
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()

    ahead = ReadAhead(endless(), depth=2)
    assert next(ahead) == 0
    ahead.close()
    assert not _our_threads() and closed.is_set()
    assert next(ahead, None) is None


# --------------------------------------------------------------------------- Behind


def test_behind_runs_calls_in_order() -> None:
    seen: list[int] = []
    behind = Behind(depth=2)
    for i in range(50):
        behind.submit(seen.append, i)
    behind.finish()
    assert seen == list(range(50)) and not _our_threads()


def test_behind_raises_a_calls_error_once_on_the_callers_thread() -> None:
    seen: list[int] = []

    def write(i: int) -> None:
        if i == 2:
            raise InputError("out/v.mp4", "disk full")
        seen.append(i)

    behind = Behind(depth=1)
    with pytest.raises(InputError, match="disk full"):
        for i in range(100):
            behind.submit(write, i)
    behind.finish()  # raised already: not again
    assert seen == [0, 1] and not _our_threads()
    late = Behind()
    late.submit(write, 2)
    with pytest.raises(InputError, match="disk full"):
        late.finish()  # the last call failed: finish raises it


# --------------------------------------------------------------------------- the pipeline


def _run(seq: Path, out: Path, *, threaded: bool, embedder: str = "hsv") -> np.ndarray:
    src = open_source(seq)
    cfg = TrackerConfig().replace(frame_rate=src.fps)
    tracker = CropTrack(cfg, embedder=get_embedder(embedder, threads=1))
    sinks = output_sinks(out, "run", fps=src.fps, min_track_length=2, summary={})
    for sink in sinks:
        if isinstance(sink, VideoSink):
            sink.threaded = threaded
    track_source(src, tracker, sinks, read_ahead=threaded)
    return read_results(out / "run.txt")


def _frames(video: Path) -> list[np.ndarray]:
    cap, frames = cv2.VideoCapture(str(video)), []
    while (item := cap.read())[0]:
        frames.append(item[1])
    cap.release()
    return frames


@pytest.mark.parametrize("embedder", ["hsv", "mobilenet"])
def test_threads_give_the_same_tracks_and_video_as_one_thread(
    seq: Path, tmp_path: Path, embedder: str
) -> None:
    serial = _run(seq, tmp_path / "serial", threaded=False, embedder=embedder)
    threaded = _run(seq, tmp_path / "threaded", threaded=True, embedder=embedder)
    assert len(serial) and np.array_equal(serial, threaded)
    one, other = (
        _frames(tmp_path / "serial" / "run.mp4"),
        _frames(tmp_path / "threaded" / "run.mp4"),
    )
    assert len(one) == len(other) == N_FRAMES
    assert all(np.array_equal(a, b) for a, b in zip(one, other, strict=True))
    assert not _our_threads()


def test_a_reader_threads_error_is_the_one_line_error_and_outputs_are_closed(
    seq: Path, tmp_path: Path
) -> None:
    images = tmp_path / "frames"
    images.mkdir()
    for file in sorted((seq / "img1").iterdir()):
        (images / file.name).write_bytes(file.read_bytes())
    broken = sorted(images.iterdir())[5]
    # Frame 6: its header gives the right size (checked on opening), its body cannot be decoded
    # (no colour components), so the decoding thread fails there.
    data = bytearray(broken.read_bytes())
    data[data.find(b"\xff\xc0") + 9] = 0  # the start-of-frame segment's component count
    broken.write_bytes(bytes(data))
    out = tmp_path / "out"
    args = ["track", images, "--dets", seq / "det" / "det.txt", "--out", out, "--embedder", "hsv"]
    result = CliRunner().invoke(app, [*map(str, args), "--no-progress"])
    assert result.exit_code == 2, result.output
    assert (
        result.output.strip()
        == f"error: {broken}: cannot read image (corrupt or unsupported format)"
    )
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["status"], summary["frames"]) == ("failed", 5)
    assert len(_frames(out / "frames.mp4")) == 5  # the writer thread wrote what it was given
    assert read_results(out / "frames.txt")[:, 0].max() == 5
    assert not list(out.glob(".*"))  # no temporary file left behind
    assert not _our_threads()


class _FailingWriter:
    """A cv2.VideoWriter whose `fail_at`-th write raises (on the writer thread)."""

    def __init__(self, writer: cv2.VideoWriter, fail_at: int) -> None:
        self.writer, self.fail_at, self.written = writer, fail_at, 0

    def write(self, image: np.ndarray) -> None:
        if self.written + 1 == self.fail_at:
            assert threading.current_thread().name == "croptrack-video-writer"
            raise RuntimeError("encoder exploded")
        self.writer.write(image)
        self.written += 1

    def release(self) -> None:
        self.writer.release()


@pytest.mark.parametrize("fail_at", [3, N_FRAMES], ids=["mid-run", "last-frame"])
def test_a_writer_threads_error_surfaces_and_every_output_is_closed(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fail_at: int
) -> None:
    open_writer = VideoSink._open
    monkeypatch.setattr(
        VideoSink, "_open", lambda self, w, h: _FailingWriter(open_writer(self, w, h), fail_at)
    )
    src = open_source(seq)
    sinks = output_sinks(tmp_path, "run", fps=src.fps, min_track_length=2, summary={})
    tracker = CropTrack(TrackerConfig().replace(frame_rate=src.fps))
    with pytest.raises(RuntimeError, match="encoder exploded"):
        track_source(src, tracker, sinks)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["status"], summary["error"]) == ("failed", "encoder exploded")
    assert len(_frames(tmp_path / "run.mp4")) == fail_at - 1  # the frames before it
    assert (tmp_path / "run.txt").is_file() and (tmp_path / "counts.csv").is_file()
    assert not list(tmp_path.glob(".*")) and not _our_threads()


def test_ctrl_c_with_the_writer_behind_keeps_every_frame_handed_over(tmp_path: Path) -> None:
    from croptrack.pipeline import FrameResult

    image = np.full((64, 96, 3), 90, np.uint8)
    tracks = np.array([[10.0, 10, 40, 50, 1, 0.9, 0, 0]])

    def results() -> Iterator[FrameResult]:
        for f in range(1, 9):
            yield FrameResult(f, tracks, image)
        raise KeyboardInterrupt

    sinks = output_sinks(tmp_path, "run", fps=10, min_track_length=1, summary={})
    with pytest.raises(KeyboardInterrupt):
        run_sinks(results(), sinks)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["frames"] == 8
    assert len(_frames(tmp_path / "run.mp4")) == 8 and not _our_threads()
