"""Frames paired with detections by number, bounded frames, wide videos, streams, and the
warnings a run gives in summary.json (issue 25, items 2, 3, 6, 7)."""

from __future__ import annotations

import json
import logging
import os
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig, backfill
from croptrack.appearance import get_embedder
from croptrack.backfill import HeldImages
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError, InputError
from croptrack.io.frames import ImageFolderFrames, StreamFrames, image_size, open_frames
from croptrack.io.mot import read_det, read_results
from croptrack.pipeline import (
    TrackOptions,
    embed_detections,
    track_sequence,
    track_stream,
    track_to_folder,
)
from croptrack.sinks import SummarySink, VideoSink
from croptrack.sinks.summary import Warnings
from croptrack.threads import ReadAhead

N_FRAMES, GAP = 24, 12
OPTIONS = TrackOptions(embedder="hsv", min_track_length=1)


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data")
    return render_sequence("cotton", out, n_frames=N_FRAMES, width=256, height=160, seed=2)


@pytest.fixture(scope="module")
def holed(seq: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sequence with the image of frame GAP deleted."""
    copy = tmp_path_factory.mktemp("holed") / seq.name
    shutil.copytree(seq, copy)
    (copy / "img1" / f"{GAP:06d}.jpg").unlink()
    return copy


def _run(source: Path, out: Path, options: TrackOptions = OPTIONS) -> tuple[np.ndarray, dict]:
    track_to_folder(source, out, "run", options)
    return read_results(out / "run.txt"), json.loads((out / "summary.json").read_text())


# --------------------------------------------------------------------------- pairing by number


def test_a_missing_image_is_a_gap_not_a_shift(seq: Path, holed: Path, tmp_path: Path) -> None:
    full, _ = _run(seq, tmp_path / "full")
    rows, summary = _run(holed, tmp_path / "holed")
    window = OPTIONS.config.replace(frame_rate=30.0).confirm_window
    before = GAP - window  # frames whose rows no later frame can change (the backfill's window)
    np.testing.assert_array_equal(rows[rows[:, 0] < before], full[full[:, 0] < before])
    at_gap = rows[rows[:, 0] == GAP]
    assert len(at_gap) > 0  # the gap frame's detections are tracked, on motion alone
    assert set(at_gap[:, 1]) <= set(rows[rows[:, 0] == GAP - 1][:, 1])  # by the same tracks
    assert rows[:, 0].max() == full[:, 0].max() == N_FRAMES  # the last frame is not dropped
    assert summary["frames"] == N_FRAMES and summary["status"] == "done"
    gap_line = f"{holed / 'img1'}: 1 missing image (frame {GAP}); tracked on detections alone"
    assert gap_line in summary["warnings"]
    assert any("has no image: shown on the image before it" in w for w in summary["warnings"])
    video = cv2.VideoCapture(str(tmp_path / "holed" / "run.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == N_FRAMES  # one video frame per frame


def test_a_run_without_warnings_lists_none(seq: Path, tmp_path: Path) -> None:
    _, summary = _run(seq, tmp_path, TrackOptions(embedder="hsv", video=False))
    assert summary["warnings"] == []


def test_track_sequence_pairs_by_number_too(seq: Path, holed: Path) -> None:
    config = TrackerConfig.preset("default")
    full = track_sequence(seq, config)
    rows = track_sequence(holed, config)
    before = GAP - config.replace(frame_rate=30.0).confirm_window
    np.testing.assert_array_equal(rows[rows[:, 0] < before], full[full[:, 0] < before])
    assert rows[:, 0].max() == N_FRAMES and (rows[:, 0] == GAP).any()


def test_features_and_a_detector_see_the_gap_as_a_frame_without_an_image(
    seq: Path, holed: Path
) -> None:
    det = read_det(seq / "det" / "det.txt")
    embedder = get_embedder("hsv")
    with open_frames(seq) as frames:
        full = embed_detections(embedder, det, frames, N_FRAMES)
    with open_frames(holed) as frames:
        feats = embed_detections(embedder, det, frames, N_FRAMES)
    at_gap = det[:, 0] == GAP
    assert at_gap.any() and not feats[at_gap].any()  # no image: zero rows, as past the end
    np.testing.assert_array_equal(feats[~at_gap], full[~at_gap])
    seen: list[int] = []

    def detector(image: np.ndarray) -> np.ndarray:
        seen.append(int(image[0, 0, 0]))
        return np.array([[10.0, 10, 40, 40, 0.9, 0]])

    with open_frames(holed) as frames:
        results = list(track_stream(CropTrack(), detector, frames, hold_back=False))
    assert [r.frame for r in results] == list(range(1, N_FRAMES + 1))
    assert results[GAP - 1].image is None and len(seen) == N_FRAMES - 1  # not run on the gap


def _images(folder: Path, names: list[str], size: tuple[int, int] = (8, 6)) -> Path:
    folder.mkdir()
    for i, name in enumerate(names):
        assert cv2.imwrite(str(folder / name), np.full((size[1], size[0], 3), 40 * i, np.uint8))
    return folder


def test_images_are_numbered_by_the_digits_in_their_names(tmp_path: Path) -> None:
    folder = _images(tmp_path / "a", ["frame_0007.png", "frame_0002.png", "cam2_0003.jpg"])
    frames = ImageFolderFrames(folder)
    assert frames.numbers == [2, 3, 7] and frames.n_frames == 7  # the last run of digits
    assert [n for n, _ in frames] == [2, 3, 7]
    zero = ImageFolderFrames(_images(tmp_path / "b", ["000000.jpg", "000001.jpg"]))
    assert zero.numbers == [1, 2]  # numbered from 0: counted from 1, as det.txt's frames
    plain = ImageFolderFrames(_images(tmp_path / "c", ["b.png", "a.png"]))
    assert plain.numbers == [1, 2] and [f.name for f in plain.files] == ["a.png", "b.png"]


def test_ambiguous_numbers_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="frame 1 is also"):
        ImageFolderFrames(_images(tmp_path / "a", ["1.jpg", "001.png"]))
    with pytest.raises(InputError, match="cover.jpg: image name has no frame number"):
        ImageFolderFrames(_images(tmp_path / "b", ["000001.jpg", "cover.jpg"]))
    with pytest.raises(InputError, match="frame 99999999 leaves 99999997 frames without"):
        ImageFolderFrames(_images(tmp_path / "c", ["1.jpg", "99999999.jpg"]))


# --------------------------------------------------------------------------- bounded frames


def _huge_png(path: Path, side: int = 20_000) -> Path:
    """A valid PNG header for side x side RGB with a tiny payload (a few kB on disk)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    header = struct.pack(">IIBBBBB", side, side, 8, 2, 0, 0, 0)
    payload = zlib.compress(bytes(side * 3 + 1) * 8, 9)  # 8 rows of zeros; decoding would go on
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", payload))
    return path


def test_a_huge_image_is_refused_from_its_header(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "img1"
    folder.mkdir()
    png = _huge_png(folder / "000001.png")
    assert png.stat().st_size < 10_000  # decoded, 20000 x 20000 x 3 would be 1.2 GB

    def no_decoding(*args: object) -> None:
        raise AssertionError("decoded")

    monkeypatch.setattr(cv2, "imread", no_decoding)
    with pytest.raises(InputError, match=r"000001\.png: image is 20000x20000: at most 16384"):
        open_frames(folder)


def test_image_size_reads_png_jpeg_and_bmp_headers(tmp_path: Path) -> None:
    image = np.zeros((37, 53, 3), np.uint8)
    for ext in (".png", ".jpg", ".bmp"):
        assert cv2.imwrite(str(tmp_path / f"x{ext}"), image)
        assert image_size(tmp_path / f"x{ext}") == (53, 37)
    (tmp_path / "y.jpg").write_bytes(b"GIF89a not one of ours")
    with pytest.raises(InputError, match="cannot read image"):
        image_size(tmp_path / "y.jpg")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_in_an_image_folder_is_refused_not_opened(tmp_path: Path) -> None:
    folder = _images(tmp_path / "img1", ["000001.jpg", "000002.jpg"])
    os.mkfifo(folder / "000003.jpg")  # opening it for reading would wait for a writer
    with pytest.raises(InputError, match=r"000003\.jpg: not a regular file"):
        ImageFolderFrames(folder)


def test_held_images_stay_within_their_budget(caplog: pytest.LogCaptureFixture) -> None:
    # 100 x 100 x 3 = 30,000 bytes a frame; a flat one is a JPEG of a few hundred bytes. A
    # budget of two raw images and ten JPEGs: frames 1-2 raw, 3-12 JPEG, 13 left out. They
    # come back as the image (flat: JPEG keeps it).
    image = np.full((100, 100, 3), 90, np.uint8)
    jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, backfill.JPEG_QUALITY])[1]
    assert 10 * jpeg.nbytes < 30_000
    held = HeldImages(window=50, max_bytes=2 * 30_000 + 10 * jpeg.nbytes)
    with caplog.at_level(logging.WARNING, logger="croptrack"):
        kept = [held.hold(f, image) for f in range(1, 14)]
    assert [type(k).__name__ for k in kept] == ["ndarray"] * 2 + ["bytes"] * 10 + ["NoneType"]
    back = [held.release(k) for k in kept[:12]]
    assert held.bytes == 0
    assert all(b is not None and np.abs(b.astype(int) - 90).max() <= 2 for b in back)
    assert len(caplog.messages) == 2
    assert "images held as JPEG from frame 3" in caplog.messages[0]
    assert (
        "images left out of the video (it shows the image before) from frame 13"
        in (caplog.messages[1])
    )
    noisy = np.random.default_rng(0).integers(0, 256, (100, 100, 3), dtype=np.uint8)
    tight = HeldImages(window=50, max_bytes=40_000)  # noise hardly compresses: left out
    assert [tight.hold(f, noisy) is None for f in range(1, 4)] == [False, True, True]


def test_a_high_frame_rate_keeps_the_results_with_images_bounded(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # --fps 3000: a window of (min_hits 3 - 1) * (unconfirmed_buffer 2 * 3000 / 30 + 1) = 402
    # frames; with a budget of 2 frames' images the results are those of the unbounded run
    fast = TrackOptions(embedder="hsv", min_track_length=1, fps=3000.0)
    full, _ = _run(seq, tmp_path / "full", fast)
    monkeypatch.setattr(backfill, "IMAGE_BYTES", 2 * 256 * 160 * 3)
    rows, summary = _run(seq, tmp_path / "bounded", fast)
    np.testing.assert_array_equal(rows, full)
    assert any(w.startswith("backfill: holding 402 frames") for w in summary["warnings"])


# --------------------------------------------------------------------------- wide frames


def test_frames_wider_than_the_codec_are_scaled_for_the_video(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    sink = VideoSink(tmp_path / "wide.mp4", fps=10)
    tracks = np.array([[8000.0, 2, 8100, 12, 1, 0.9, 0, 0]])
    with caplog.at_level(logging.WARNING, logger="croptrack"):
        for frame in (1, 2):
            sink.add(frame, np.full((16, 8200, 3), 100, np.uint8), tracks)
        sink.close()
    video = cv2.VideoCapture(str(tmp_path / "wide.mp4"))
    assert (video.get(cv2.CAP_PROP_FRAME_WIDTH), video.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (
        8190,
        16,  # 8190 x 15 (8200 x 16 scaled), padded to an even height
    )
    assert tracks[0, 0] == 8000.0  # the caller's tracks keep their coordinates
    assert [p.name for p in tmp_path.iterdir()] == ["wide.mp4"]  # no temporary file left
    assert caplog.messages == [
        f"{tmp_path / 'wide.mp4'}: frames of 8200x16 are scaled to 8190x15 for the video "
        "(MPEG-4 takes at most 8190 px a side); the tracks keep full-size coordinates"
    ]


# --------------------------------------------------------------------------- streams


def test_a_stream_that_never_answers_fails_within_its_timeout() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    accepted: list[socket.socket] = []
    stop = threading.Event()

    def serve() -> None:  # accepts, never answers; stops with the test
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    url = f"rtsp://127.0.0.1:{server.getsockname()[1]}/field"
    try:
        started = time.perf_counter()
        with pytest.raises(ConfigError, match=r"field: cannot open it within 1 s") as info:
            StreamFrames(url, timeout=1.0)
        assert time.perf_counter() - started < 10.0  # OpenCV's own default is 30 s
        assert "\n" not in str(info.value)
    finally:
        stop.set()
        thread.join()
        server.close()
        for conn in accepted:
            conn.close()
    with pytest.raises(ConfigError, match="--timeout must be > 0"):
        TrackOptions(timeout=0)


# --------------------------------------------------------------------------- warnings


def test_warnings_are_collected_once_each_from_the_runs_threads(tmp_path: Path) -> None:
    log = logging.getLogger("croptrack.test")
    with Warnings() as said:
        log.warning("one\nline")
        log.warning("one\nline")
        thread_sink = SummarySink(tmp_path / "summary.json")  # takes the open collection
        worker = threading.Thread(target=log.warning, args=("from a thread not the run's",))
        worker.start()
        worker.join()

        def decoded() -> Iterator[int]:
            log.warning("from the run's read-ahead thread")
            yield 1

        with ReadAhead(decoded()) as ahead:
            assert list(ahead) == [1]
        log.info("not a warning")
        thread_sink.close()
    log.warning("after the run")
    said_in_run = ["one line", "from the run's read-ahead thread"]
    assert said.lines == said_in_run
    assert json.loads((tmp_path / "summary.json").read_text())["warnings"] == said_in_run
    alone = SummarySink(tmp_path / "alone.json")  # no run collecting: its own, to its close
    log.error("failed %d", 3)
    alone.close()
    assert json.loads((tmp_path / "alone.json").read_text())["warnings"] == ["failed 3"]


def test_a_config_frame_rate_that_is_not_the_sources_is_refused(seq: Path, tmp_path: Path) -> None:
    config = TrackerConfig().replace(frame_rate=12.5)
    options = TrackOptions(config=config, config_name="mine.yaml", video=False)
    with pytest.raises(ConfigError) as info:
        track_to_folder(seq, tmp_path / "out", "run", options)
    assert str(info.value) == (
        f"--config mine.yaml: frame_rate 12.5 is not the source's 30 fps (from "
        f"{seq / 'seqinfo.ini'}); remove it from the file, or pass --fps 12.5 to run at it"
    )
    assert not (tmp_path / "out").exists()  # refused before any output
    at_its_rate = TrackOptions(config=config, config_name="mine.yaml", video=False, fps=12.5)
    _, summary = _run(seq, tmp_path / "fps", at_its_rate)
    assert summary["tracker"]["frame_rate"] == 12.5 and summary["warnings"] == []


def test_a_config_files_frame_rate_30_is_refused_too(seq: Path, tmp_path: Path) -> None:
    # 30 is the default, so only the file's keys tell that it was set: at 25 fps (--fps 25) a
    # file saying 30 is refused; the same file without the key runs.
    said, plain = tmp_path / "said.yaml", tmp_path / "plain.yaml"
    said.write_text("frame_rate: 30\nmin_hits: 2\n")
    plain.write_text("min_hits: 2\n")
    options = TrackOptions(
        config=TrackerConfig.load(said), config_name=str(said), video=False, fps=25.0
    )
    with pytest.raises(ConfigError, match=r"frame_rate 30 is not the source's 25 fps \(from --fps"):
        track_to_folder(seq, tmp_path / "out", "run", options)
    assert not (tmp_path / "out").exists()
    options = TrackOptions(
        config=TrackerConfig.load(plain), config_name=str(plain), video=False, fps=25.0
    )
    _, summary = _run(seq, tmp_path / "plain", options)
    assert summary["tracker"]["frame_rate"] == 25.0


def test_a_detector_that_finds_nothing_is_said(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "nothing_det.py").write_text(
        "import numpy as np\n\ndef detect(image):\n    return np.empty((0, 6))\n"
    )
    monkeypatch.chdir(tmp_path)  # plug-ins are found in the current folder
    options = TrackOptions(detector="nothing_det:detect", video=False)
    rows, summary = _run(seq, tmp_path / "out", options)
    assert len(rows) == 0
    assert summary["warnings"] == [
        f"the detector found no boxes in {N_FRAMES} frames: nothing to track"
    ]


def test_an_empty_det_file_is_said(seq: Path, tmp_path: Path) -> None:
    empty = tmp_path / "det.txt"
    empty.write_text("")
    options = TrackOptions(dets=empty, embedder="hsv", video=False)
    rows, summary = _run(seq, tmp_path / "out", options)
    assert len(rows) == 0
    assert f"{empty}: no detections: nothing to track" in summary["warnings"]


def test_collected_warnings_still_print_one_line_each_on_stderr() -> None:
    # a handler on the croptrack logger hides Python's last-resort printing: the collector
    # prints instead, one line per record (no traceback), where no other handler would
    script = (
        "import logging\n"
        "from croptrack.sinks.summary import Warnings\n"
        "log = logging.getLogger('croptrack.x')\n"
        "with Warnings():\n"
        "    log.warning('two\\nlines')\n"
        "    try:\n"
        "        1 / 0\n"
        "    except ZeroDivisionError:\n"
        "        log.exception('failed')\n"
        "log.warning('after')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stderr.splitlines() == ["two lines", "failed", "after"]
