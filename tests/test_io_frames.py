"""Frame sources: tiny videos and image folders made in the test."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from croptrack.errors import InputError
from croptrack.io import BlankFrames, SeqInfo, open_frames, write_seqinfo

W, H = 64, 48
# one distinct flat colour per frame, far apart so that lossy codecs keep them apart
COLOURS = [(0, 0, 255), (0, 255, 0), (255, 0, 0), (255, 255, 255), (0, 0, 0)]


def _image(colour: tuple[int, int, int], w: int = W, h: int = H) -> np.ndarray:
    return np.full((h, w, 3), colour, dtype=np.uint8)


def _video(path: Path, fps: float = 10.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (W, H))
    assert writer.isOpened()
    for colour in COLOURS:
        writer.write(_image(colour))
    writer.release()
    return path


def _folder(path: Path, names: list[str]) -> Path:
    path.mkdir(parents=True)
    for name, colour in zip(names, COLOURS, strict=False):
        assert cv2.imwrite(str(path / name), _image(colour))
    return path


def test_video_frames(tmp_path: Path) -> None:
    with open_frames(_video(tmp_path / "clip.mp4")) as frames:
        assert (frames.width, frames.height, frames.fps, frames.n_frames) == (W, H, 10.0, 5)
        got = list(frames)
        again = [number for number, _ in frames]  # a second pass starts the file again
    assert [number for number, _ in got] == [1, 2, 3, 4, 5]
    assert again == [1, 2, 3, 4, 5]
    for (_, image), colour in zip(got, COLOURS, strict=True):
        assert image.dtype == np.uint8 and image.shape == (H, W, 3)
        assert np.abs(image.mean(axis=(0, 1)) - colour).max() < 20  # BGR order, lossy codec


def test_video_fps_from_seqinfo(tmp_path: Path) -> None:
    info = SeqInfo("clip", 25.0, 5, W, H)
    with open_frames(_video(tmp_path / "clip.mp4"), seqinfo=info) as frames:
        assert frames.fps == 25.0


def test_image_folder_numbered_by_name(tmp_path: Path) -> None:
    # numbered by the digits: 2 before 10, f10 is frame 10 (4-9 are gaps); .PNG matched
    # case-insensitively; other files ignored
    folder = _folder(tmp_path / "imgs", ["f10.png", "f2.jpg", "f1.bmp", "f3.PNG"])
    (folder / "notes.txt").write_text("not an image")
    with open_frames(folder) as frames:
        assert (frames.width, frames.height, frames.fps, frames.n_frames) == (W, H, None, 10)
        got = list(frames)
    assert [number for number, _ in got] == [1, 2, 3, 10]
    # f1.bmp (COLOURS[2]), f2.jpg (COLOURS[1]), f3.PNG (COLOURS[3]), f10.png (COLOURS[0])
    means = [image.mean(axis=(0, 1)) for _, image in got]
    for mean, colour in zip(means, [COLOURS[2], COLOURS[1], COLOURS[3], COLOURS[0]], strict=True):
        assert np.abs(mean - colour).max() < 3


def test_mot_sequence_folder(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    _folder(seq / "img1", ["000001.jpg", "000002.jpg", "000003.jpg"])
    write_seqinfo(seq, SeqInfo("seq", 15.0, 3, W, H))
    with open_frames(seq) as frames:
        assert (frames.fps, frames.n_frames) == (15.0, 3)
        assert [number for number, _ in frames] == [1, 2, 3]


def test_seqinfo_size_must_match_images(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    _folder(seq / "img1", ["000001.jpg"])
    write_seqinfo(seq, SeqInfo("seq", 15.0, 1, 1920, 1080))
    with pytest.raises(InputError, match="image is 64x48 but seqinfo.ini says 1920x1080") as info:
        open_frames(seq)
    assert str(seq / "img1" / "000001.jpg") in str(info.value)


def test_blank_frames() -> None:
    frames = BlankFrames(8, 4, 3, fps=30.0)
    got = list(frames)
    assert [number for number, _ in got] == [1, 2, 3]
    assert all(image.shape == (4, 8, 3) and not image.any() for _, image in got)
    assert (frames.width, frames.height, frames.n_frames, frames.fps) == (8, 4, 3, 30.0)
    with pytest.raises(ValueError, match="width, height >= 1"):
        BlankFrames(0, 4, 3)


def test_errors_name_the_file(tmp_path: Path) -> None:
    fake = tmp_path / "fake.mp4"
    fake.write_text("this is not a video")
    with pytest.raises(InputError, match="video") as info:
        open_frames(fake)
    assert str(fake) in str(info.value)

    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no images") as info:
        open_frames(empty)
    assert str(empty) in str(info.value)

    folder = _folder(tmp_path / "imgs", ["a1.jpg"])
    broken = folder / "a2.jpg"
    broken.write_bytes(b"\xff\xd8 truncated jpeg")
    with pytest.raises(InputError, match="cannot read image") as info:
        open_frames(folder)  # every header is read on opening: before the first frame's work
    assert str(broken) in str(info.value)

    with pytest.raises(InputError, match="no such video file or image folder"):
        open_frames(tmp_path / "missing.mp4")


def test_images_of_different_size(tmp_path: Path) -> None:
    folder = _folder(tmp_path / "imgs", ["a1.png"])
    cv2.imwrite(str(folder / "a2.png"), _image((1, 2, 3), w=32))
    with pytest.raises(InputError, match="image is 32x48, earlier frames are 64x48") as info:
        list(open_frames(folder))
    assert str(folder / "a2.png") in str(info.value)
