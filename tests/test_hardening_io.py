"""Hostile and careless files (issue 11, classes 1, 2 and 6): no file runs code, no number in a
file makes work or memory grow, and precision or format quirks give a clear `file:line` error."""

from __future__ import annotations

import json
import logging
import os
import pickle
import struct
import tracemalloc
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from trackeval.datasets._base_dataset import _BaseDataset
from typer.testing import CliRunner

import croptrack.cli.experiment as experiment_cli
import croptrack.pipeline as pipeline
from croptrack import CropTrack, TrackerConfig
from croptrack.appearance.torch_weights import LEGACY_MAGIC, read_legacy_state_dict
from croptrack.batch.sources import find_sources
from croptrack.batch.tune import TrialStore
from croptrack.cli import app
from croptrack.data.synth import read_camera_motion
from croptrack.errors import ConfigError, CropTrackError, InputError
from croptrack.eval import evaluate
from croptrack.experiments import sequences
from croptrack.io import (
    BlankFrames,
    convert_named_class_gt,
    read_det,
    read_features,
    read_gt,
    read_results,
    read_seqinfo,
)
from croptrack.io import mot as mot_io
from croptrack.pipeline import TrackOptions, embed_detections, open_source, track_source

MB = 2**20
WORK_LIMIT = 100_000  # frames or timesteps: far above what any test here needs

SEQINFO = (
    "[Sequence]\nname=s\nimDir=img1\nframeRate=30\nseqLength={n}\n"
    "imWidth=64\nimHeight=48\nimExt=.jpg\n"
)
BOX = "10,10,20,20"


def _raises(path: Path, line: int | None, problem: str, call: Callable[[], Any]) -> InputError:
    """`call()` raises InputError whose message is `path:line: ...problem...`."""
    with pytest.raises(InputError) as info:
        call()
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert str(info.value).startswith(where), str(info.value)
    assert problem in str(info.value), str(info.value)
    return info.value


def _peak_mb(call: Callable[[], Any]) -> tuple[Any, float]:
    """(what `call` returned or raised, peak traced Python memory during it in MB)."""
    tracemalloc.start()
    try:
        try:
            out: Any = call()
        except CropTrackError as exc:
            out = exc
        return out, tracemalloc.get_traced_memory()[1] / MB
    finally:
        tracemalloc.stop()


@pytest.fixture
def work(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Counts frames enumerated for tracking and timesteps scored, failing (not hanging) past
    WORK_LIMIT: code whose work follows a frame number stops here instead of running for days."""
    done = {"frames": 0, "timesteps": 0}
    frame_detections = pipeline.frame_detections
    box_ious = _BaseDataset._calculate_box_ious

    def counted_frames(det: np.ndarray, n_frames: int | None = None) -> Iterator[Any]:
        for item in frame_detections(det, n_frames):
            done["frames"] += 1
            assert done["frames"] <= WORK_LIMIT, "work grows with a frame number"
            yield item

    def counted_ious(*args: Any, **kwargs: Any) -> np.ndarray:
        done["timesteps"] += 1
        assert done["timesteps"] <= WORK_LIMIT, "work grows with a frame number"
        return box_ious(*args, **kwargs)

    monkeypatch.setattr("croptrack.loop.frame_detections", counted_frames)
    monkeypatch.setattr("croptrack.runs.frame_detections", counted_frames)
    monkeypatch.setattr(sequences, "frame_detections", counted_frames)
    monkeypatch.setattr(_BaseDataset, "_calculate_box_ious", staticmethod(counted_ious))
    return done


def _sequence(root: Path, det: str, gt: str | None = None, seq_length: int | None = None) -> Path:
    seq = root / "s"
    (seq / "det").mkdir(parents=True)
    (seq / "det" / "det.txt").write_text(det)
    if gt is not None:
        (seq / "gt").mkdir()
        (seq / "gt" / "gt.txt").write_text(gt)
    if seq_length is not None:
        (seq / "seqinfo.ini").write_text(SEQINFO.format(n=seq_length))
    return seq


def _images(folder: Path, n: int) -> Path:
    folder.mkdir(parents=True)
    for i in range(n):
        assert cv2.imwrite(str(folder / f"{i + 1:06d}.jpg"), np.full((48, 64, 3), 40 * i, np.uint8))
    return folder


class _FrameLog:
    """A sink that keeps the frame numbers it was given."""

    def __init__(self) -> None:
        self.frames: list[int] = []

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        self.frames.append(frame)

    def close(self, interrupted: bool = False) -> None:
        pass


# --------------------------------------------------------------------------- 1: no code runs


class _Touch:
    """Unpickles as a call that creates `path`: what a hostile weights file would do."""

    def __init__(self, call: Callable[..., Any], path: Path) -> None:
        self.call, self.path = call, path

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        if self.call is os.system:
            return os.system, (f"touch {self.path}",)
        return self.call, (str(self.path), "w")


def _legacy(path: Path, pieces: list[bytes]) -> Path:
    path.write_bytes(b"".join(pieces))
    return path


def _pieces() -> list[bytes]:
    """A legacy torch file's pickles (magic, protocol, system info, state dict, storage keys)
    holding an empty state dict: a valid file that loads as {}."""
    info = {"protocol_version": 1001, "little_endian": True, "type_sizes": {"int": 4}}
    return [pickle.dumps(v, protocol=2) for v in (LEGACY_MAGIC, 1001, info, {}, [])]


@pytest.mark.parametrize("call", [os.system, open], ids=["os.system", "open"])
@pytest.mark.parametrize("piece", [1, 2, 4], ids=["protocol", "system-info", "storage-keys"])
def test_weights_file_pickles_run_no_code(tmp_path: Path, piece: int, call: Any) -> None:
    assert read_legacy_state_dict(_legacy(tmp_path / "ok.pt", _pieces())) == {}
    marker = tmp_path / "pwned"
    pieces = _pieces()
    pieces[piece] = pickle.dumps(_Touch(call, marker), protocol=2)
    path = _legacy(tmp_path / "evil.pt", pieces)
    name = "posix.system" if call is os.system else "io.open"
    _raises(
        path,
        None,
        f"unexpected object {name} in a weights file",
        lambda: read_legacy_state_dict(path),
    )
    assert not marker.exists()


def test_weights_file_length_fields_allocate_nothing(tmp_path: Path) -> None:
    # a BINBYTES8 opcode claiming 2^62 bytes in the protocol pickle: a raw MemoryError before
    pieces = _pieces()
    pieces[1] = b"\x80\x04\x8e" + struct.pack("<Q", 2**62) + b"abc."
    path = _legacy(tmp_path / "huge.pt", pieces)
    _raises(
        path, None, "not a readable legacy torch weights file", lambda: read_legacy_state_dict(path)
    )


# --------------------------------------------------------------------------- 2: bounded work


@pytest.mark.parametrize("reader", [read_det, read_gt, read_results])
def test_frame_1e9_is_a_clear_error_in_every_table(tmp_path: Path, reader: Any) -> None:
    path = tmp_path / "t.txt"
    path.write_text(f"1,1,{BOX},0.9\n10000000,1,{BOX},0.9\n")  # the limit itself is read
    assert reader(path)[:, 0].tolist() == [1, 10_000_000]
    path.write_text(f"1,1,{BOX},0.9\n1000000000,1,{BOX},0.9\n")
    problem = "frame 1000000000 is above the limit of 10000000 frames"
    _raises(path, 2, problem, lambda: reader(path))


@pytest.mark.parametrize("number", [10**9, 5 * 10**6], ids=["1e9", "5e6"])
def test_large_frame_number_without_seqinfo(
    tmp_path: Path, work: dict[str, int], number: int
) -> None:
    seq = _sequence(
        tmp_path, f"1,-1,{BOX},0.9\n{number},-1,{BOX},0.9\n", f"1,1,{BOX}\n{number},1,{BOX}\n"
    )
    det = seq / "det" / "det.txt"
    # tracking without images: an error at det.txt's line (10^9 in the reader, 5*10^6 because
    # two rows do not justify 5*10^6 empty frames), before a single frame is run
    options = TrackOptions(images=False, video=False)
    err, peak = _peak_mb(lambda: pipeline.track_to_folder(seq, tmp_path / "out", None, options))
    assert isinstance(err, InputError) and (err.path, err.line) == (det, 2), err
    assert work["frames"] == 0 and peak < 200, (work, peak)
    # scoring: 10^9 is refused by the reader; 5*10^6 is scored on the 3 frames that have rows
    res = tmp_path / "res"
    res.mkdir()
    (res / "s.txt").write_text(f"1,7,{BOX},1\n2000000,7,{BOX},1\n{number},7,{BOX},1\n")
    scores, peak = _peak_mb(lambda: evaluate(tmp_path, res))
    if number == 10**9:
        assert isinstance(scores, InputError) and scores.line == 2, scores
    else:
        # gt 1 matched in both its frames by track 7, which has one false positive: MOTA = 1/2,
        # IDF1 = 2 * 2 / (2 + 3), no switch or fragmentation
        got = scores["s"]
        assert got["MOTA"] == pytest.approx(50.0) and got["IDF1"] == pytest.approx(80.0)
        assert (got["IDsw"], got["Frag"]) == (0, 0)
        assert work["timesteps"] == 3
    assert peak < 200, peak


@pytest.mark.parametrize("seq_length", [10**9, 5 * 10**6], ids=["1e9", "5e6"])
def test_large_seq_length(tmp_path: Path, work: dict[str, int], seq_length: int) -> None:
    seq = _sequence(tmp_path, f"1,-1,{BOX},0.9\n2,-1,{BOX},0.9\n", f"1,1,{BOX}\n", seq_length)
    ini = seq / "seqinfo.ini"
    problem = "seqLength must be at most" if seq_length == 10**9 else "asks for a run without"
    options = TrackOptions(images=False, video=False)
    calls: list[Callable[[], Any]] = [
        lambda: pipeline.track_to_folder(seq, tmp_path / "out", None, options),
        lambda: pipeline.track_sequence(seq, TrackerConfig.preset("bytetrack")),
        lambda: sequences.run_sequence(seq, ["bytetrack"], "none", tmp_path / "c", tmp_path / "r"),
    ]
    for call in calls:
        err, peak = _peak_mb(call)
        assert isinstance(err, InputError) and (err.path, err.line) == (ini, 5), err
        assert problem in str(err) and peak < 200, (err, peak)
    assert work["frames"] == 0
    res = tmp_path / "res"
    res.mkdir()
    (res / "s.txt").write_text(f"1,7,{BOX},1\n")
    scores, peak = _peak_mb(lambda: evaluate(tmp_path, res))
    if seq_length == 10**9:
        assert isinstance(scores, InputError) and (scores.path, scores.line) == (ini, 5)
    else:  # scored on the one frame with rows
        assert scores["s"]["MOTA"] == pytest.approx(100.0) and work["timesteps"] == 1
    assert peak < 200, peak


def test_runs_without_images_step_through_every_frame_up_to_the_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(mot_io, "BLANK_FRAMES_FREE", 50)  # 2 rows: at most 50 + 2 * 100 frames
    seq = _sequence(tmp_path, f"1,-1,{BOX},0.9\n250,-1,{BOX},0.9\n")
    sink = _FrameLog()
    stats = track_source(open_source(seq, images=False), CropTrack(), [sink])
    assert stats.frames == 250 and sink.frames == list(range(1, 251))  # empty frames too
    (seq / "det" / "det.txt").write_text(f"1,-1,{BOX},0.9\n251,-1,{BOX},0.9\n")
    _raises(
        seq / "det" / "det.txt",
        2,
        "(at most 50 + 100 per row = 250 frames)",
        lambda: open_source(seq, images=False),
    )


def test_frame_numbers_beyond_the_images_cost_nothing(tmp_path: Path, work: dict[str, int]) -> None:
    # three images, a detection at frame 5*10^6: the run ends with the images
    folder = _images(tmp_path / "img", 3)
    det = tmp_path / "det.txt"
    det.write_text(f"2,-1,{BOX},0.9\n5000000,-1,{BOX},0.9\n")
    sink = _FrameLog()
    src = open_source(folder, dets=det)
    assert src.n_frames == 5_000_000  # what a progress bar may show; not what is run
    stats, peak = _peak_mb(lambda: track_source(src, CropTrack(), [sink]))
    assert stats.frames == 3 and sink.frames == [1, 2, 3] and peak < 200
    frames = [(f, np.zeros((48, 64, 3), np.uint8)) for f in (1, 2, 3)]

    class Width:
        def embed(self, frame: np.ndarray, boxes: np.ndarray) -> np.ndarray:
            return boxes[:, 2:3] - boxes[:, 0:1]

    feats = embed_detections(Width(), read_det(det), frames, n_frames=5_000_000)
    np.testing.assert_array_equal(feats, [[20], [0]])  # frame 5*10^6 has no image: zero
    assert work["frames"] <= 2 * 4  # two passes, each at most one frame past the images


def test_runner_with_images_runs_over_the_images_only(tmp_path: Path, work: dict[str, int]) -> None:
    seq = _sequence(tmp_path, f"1,-1,{BOX},0.9\n3,-1,{BOX},0.9\n", seq_length=5_000_000)
    _images(seq / "img1", 3)
    run = sequences.run_sequence(seq, ["bytetrack"], "none", tmp_path / "c", tmp_path / "r")
    assert run.frames == 3 and run.images and work["frames"] <= 4


def test_blank_frame_size_guessed_from_boxes_is_bounded(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    seq = _sequence(tmp_path, "1,-1,9e5,10,20,20,0.9\n")  # (beyond 1e6 px: refused on reading)
    with caplog.at_level(logging.WARNING):
        src = open_source(seq, images=False)
    assert (src.frames.width, src.frames.height) == (16384, 30)
    assert "boxes reach 900020x30" in caplog.text
    assert next(iter(src.frames))[1].shape == (30, 16384, 3)
    det = read_det(seq / "det" / "det.txt")
    ctx = sequences._context("s", None, det, False, False)
    assert (ctx.width, ctx.height) == (16384, 30)  # adapters allocate a frame of this size
    with pytest.raises(ConfigError, match="<= 16384"):
        BlankFrames(10**6, 10, 1)


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("imWidth", "1000000000", "imWidth must be at most 16384, got 1000000000"),
        ("imHeight", "70000", "imHeight must be at most 16384, got 70000"),
    ],
)
def test_seqinfo_image_size_is_bounded(tmp_path: Path, key: str, value: str, problem: str) -> None:
    # blank frames of this size would be allocated for every frame of a run without images
    ini = tmp_path / "seqinfo.ini"
    lines = SEQINFO.format(n=10).splitlines()
    line = next(i for i, s in enumerate(lines, start=1) if s.startswith(key))
    lines[line - 1] = f"{key}={value}"
    ini.write_text("\n".join(lines) + "\n")
    _raises(ini, line, problem, lambda: read_seqinfo(ini))


def test_features_header_promising_more_rows_than_the_file_holds(tmp_path: Path) -> None:
    # 24 bytes of data under a header saying 10^11 x 3 float32: 1.1 TiB allocated before
    path = tmp_path / "f.npy"
    with path.open("wb") as fh:
        header = {"descr": "<f4", "fortran_order": False, "shape": (10**11, 3)}
        np.lib.format.write_array_header_1_0(fh, header)
        fh.write(np.zeros(6, np.float32).tobytes())
    _raises(path, None, "not a readable .npy array", lambda: read_features(path, 10**11))


# --------------------------------------------------------------------------- 6: precision, format


def test_ids_are_read_exactly_or_refused(tmp_path: Path) -> None:
    path = tmp_path / "gt.txt"
    # 2^53 - 1 and 2^53 - 2 are distinct float64 values: read exactly
    path.write_text(f"1,9007199254740991,{BOX}\n1,9007199254740990,{BOX}\n1,-1.0,{BOX}\n")
    assert read_gt(path)[:, 1].tolist() == [2**53 - 1, 2**53 - 2, -1]
    # 2^53 + 1 would read as 2^53 and "appear twice"
    path.write_text(f"1,9007199254740993,{BOX}\n1,9007199254740992,{BOX}\n")
    _raises(
        path, 1, "id 9007199254740993 is too large (ids must be below 2^53", lambda: read_gt(path)
    )
    path.write_text(f"1,1,{BOX}\n1,-99999999999999999999,{BOX}\n")  # beyond int64
    _raises(path, 2, "id -99999999999999999999 is too large", lambda: read_gt(path))
    # float64 rounds these to integers; their text is not one
    path.write_text(f"1,1.0000000000000001,{BOX}\n")
    _raises(path, 1, "id 1.0000000000000001 is not an integer", lambda: read_gt(path))
    path.write_text(f"1,1,{BOX}\n2.00000000000000001,1,{BOX}\n")
    _raises(path, 2, "frame 2.00000000000000001 is not an integer", lambda: read_gt(path))


def test_utf8_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    bom = "\ufeff"
    for reader, text in (
        (read_det, f"1,-1,{BOX},0.9\n"),
        (read_gt, f"1,3,{BOX}\n"),
        (read_results, f"1,3,{BOX},1\n"),
    ):
        path = tmp_path / "t.txt"
        path.write_text(bom + text, encoding="utf-8")
        assert reader(path)[0, :6].tolist() == [1, float(text.split(",")[1]), 10, 10, 20, 20]
    ini = tmp_path / "seqinfo.ini"
    ini.write_text(bom + SEQINFO.format(n=10), encoding="utf-8")
    assert read_seqinfo(ini).seq_length == 10
    src = tmp_path / "named.txt"
    src.write_text(f"{bom}1,leaf,4,{BOX}\n", encoding="utf-8")
    assert convert_named_class_gt(src, tmp_path / "conv") == {"leaf": 1}
    assert read_gt(tmp_path / "conv" / "gt" / "gt.txt")[0, :2].tolist() == [1, 4]


def test_other_text_readers_accept_a_bom_and_name_a_file_that_is_not_utf8(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Source lists, trial logs, camera.txt and report preambles (before: the BOM became part
    of the first name, JSON line, number or heading, and other bytes a UnicodeDecodeError)."""
    bom, bad = b"\xef\xbb\xbf", b"caf\xe9\n"
    listing = tmp_path / "sources.txt"
    listing.write_bytes(bom + b"a.mp4\n# note\nb\n")
    assert [s.name for s in find_sources(listing)[0]] == ["a", "b"]
    listing.write_bytes(bad)
    _raises(listing, None, "not UTF-8 text", lambda: find_sources(listing))

    trials, search = tmp_path / "trials.jsonl", {"preset": "default"}
    record = {"trial": 0, "params": {}, "status": "ok", "metrics": {"HOTA": 1.0}}
    trials.write_bytes(bom + json.dumps({**record, "search": search}).encode() + b"\n")
    assert TrialStore(trials, search).scored() == {"{}": {**record, "search": search}}
    trials.write_bytes(bad)
    _raises(trials, None, "not UTF-8 text", lambda: TrialStore(trials, search))
    for line in (b"[1]", b'{"params": {}, "status": "ok"}', b'{"params": 1, "status": "failed"}'):
        first = json.dumps({"params": {}, "status": "failed", "search": search}).encode()
        trials.write_bytes(first + b"\n" + line + b"\n")
        _raises(trials, 2, "not a trial record", lambda: TrialStore(trials, search))

    camera = tmp_path / "camera.txt"
    camera.write_bytes(bom + b"1,1,0,0,0,1,0,0,0,1\n")
    assert list(read_camera_motion(camera)) == [1]
    camera.write_bytes(bad)
    _raises(camera, None, "not UTF-8 text", lambda: read_camera_motion(camera))

    seen: dict[str, str] = {}
    monkeypatch.setattr(experiment_cli, "write_report", lambda *a, **kw: seen.update(kw))
    preamble = tmp_path / "preamble.md"
    runs = tmp_path / "runs"  # a report lies outside the runs it reads (the output policy)
    runs.mkdir()
    args = ["experiment", "report", runs, "-o", tmp_path / "r.md", "--preamble", preamble]
    preamble.write_bytes(bom + b"# Notes\n")
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 0 and seen["preamble"] == "# Notes\n", result.output
    preamble.write_bytes(bad)
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 2, result.output
    assert (
        result.output.strip() == f"error: {preamble}: not UTF-8 text (invalid continuation "
        "byte at byte 3)"
    )


@pytest.mark.parametrize("im_dir", ["../../..", "img1/../../x", "/etc"])
def test_im_dir_must_stay_inside_the_sequence_folder(tmp_path: Path, im_dir: str) -> None:
    ini = tmp_path / "seqinfo.ini"
    ini.write_text(SEQINFO.format(n=10).replace("imDir=img1", f"imDir={im_dir}"))
    _raises(
        ini,
        3,
        f"imDir={im_dir!r} is not a folder inside the sequence folder",
        lambda: read_seqinfo(ini),
    )
    ini.write_text(SEQINFO.format(n=10).replace("imDir=img1", "imDir=frames/left"))
    assert read_seqinfo(ini).im_dir == "frames/left"


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", "a\\b"])
def test_seqinfo_name_must_be_a_plain_name(tmp_path: Path, name: str) -> None:
    # the name becomes <out>/<name>.txt and .mp4 in `croptrack track`
    ini = tmp_path / "seqinfo.ini"
    ini.write_text(SEQINFO.format(n=10).replace("name=s", f"name={name}"))
    _raises(ini, 2, f"name={name!r} is not a plain name", lambda: read_seqinfo(ini))


def test_indented_continuation_line_is_refused(tmp_path: Path) -> None:
    ini = tmp_path / "seqinfo.ini"
    ini.write_text(SEQINFO.format(n=10).replace("name=s\n", "name=s\n  extra words\n"))
    _raises(ini, 3, "indented line continues name=", lambda: read_seqinfo(ini))
    # a blank line ends a value: the indented key after it is a key of its own
    ini.write_text(SEQINFO.format(n=10).replace("imExt=.jpg", "imExt=.jpg\n\n   comment=x"))
    assert read_seqinfo(ini).im_ext == ".jpg"
