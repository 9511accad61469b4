"""Frame sources: a video file, an image folder, a MOTChallenge sequence, or blank frames.

Every source yields `(frame_number, image)` with frame numbers from 1 (MOTChallenge's
convention, so frame numbers match det/gt rows) and BGR uint8 images of shape (H, W, 3).
A video's frames are numbered by position; an image folder's by the digits in the names
(000057.jpg is frame 57), so that a missing image is a gap, never a shift of the later ones.
Image sizes are read from the file's header before it is decoded: a small file cannot ask for
gigabytes.
"""

from __future__ import annotations

import logging
import os
import re
import struct
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO
from urllib.parse import urlsplit

import cv2
import numpy as np

from croptrack.errors import ConfigError, InputError
from croptrack.io.mot import (
    BLANK_FRAMES_FREE,
    BLANK_FRAMES_PER_ROW,
    MAX_FRAMES,
    MAX_SIDE,
    SeqInfo,
    read_seqinfo,
)

__all__ = [
    "IMAGE_EXTENSIONS",
    "FrameSource",
    "VideoFrames",
    "ImageFolderFrames",
    "BlankFrames",
    "StreamFrames",
    "camera_or_stream",
    "image_size",
    "open_frames",
]

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp")
STREAM_PREFIXES = ("rtsp://", "rtsps://", "rtmp://", "http://", "https://")
# Pixels of one frame, at most: 2**26 (8192 x 8192, 192 MiB decoded; a DJI P1's 8192 x 5460
# fits). With MAX_SIDE a side, checked before a frame is decoded.
MAX_PIXELS = 2**26
STREAM_TIMEOUT = 10.0  # seconds a stream may take to open, and to give each frame


class FrameSource:
    """Iterable of (frame number from 1, BGR uint8 image); also a context manager."""

    width: int
    height: int
    fps: float | None
    n_frames: int | None

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        raise NotImplementedError

    def close(self) -> None:
        """Release the underlying file handles (nothing to do for most sources)."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _numbered(cap: cv2.VideoCapture, first: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """(1, `first`), then `cap`'s next frames numbered on, until a read fails."""
    number, frame = 1, first
    while True:
        yield number, frame
        ok, frame = cap.read()
        if not ok:
            return
        number += 1


class _CaptureFrames(FrameSource):
    """Frames of a `cv2.VideoCapture` whose first frame was read when it was opened (to know
    the size), numbered from 1."""

    _cap: cv2.VideoCapture
    _first: np.ndarray | None

    def _again(self) -> None:
        """Before a second pass: nothing (a live feed cannot rewind, it goes on from now)."""

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        first, self._first = self._first, None
        if first is None:
            self._again()
            ok, first = self._cap.read()
            if not ok:
                return
        yield from _numbered(self._cap, first)

    def close(self) -> None:
        self._cap.release()


class VideoFrames(_CaptureFrames):
    """Frames of a video file read with OpenCV; `n_frames` is the container's count (or None)."""

    def __init__(self, path: str | Path, *, fps: float | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(self.path, "video file not found")
        self._cap = self._open()
        size = (
            int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
        if (problem := size_problem(*size)) is not None:
            self._cap.release()
            raise InputError(self.path, problem)
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise InputError(self.path, "video has no readable frames")
        self._first: np.ndarray | None = first
        self.height, self.width = first.shape[:2]
        container_fps = self._cap.get(cv2.CAP_PROP_FPS)
        self.fps = fps if fps is not None else (container_fps if container_fps > 0 else None)
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.n_frames = count if count > 0 else None

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise InputError(self.path, "cannot open video (unsupported or corrupt file)")
        return cap

    def _again(self) -> None:
        """A second pass: start the file again."""
        self._cap.release()
        self._cap = self._open()


def size_problem(width: int, height: int) -> str | None:
    """Why a `width` x `height` frame is refused (too large to decode safely), or None."""
    if max(width, height) > MAX_SIDE or width * height > MAX_PIXELS:
        return (
            f"image is {width}x{height}: at most {MAX_SIDE} px a side and {MAX_PIXELS} pixels "
            "are read (shrink the images first)"
        )
    return None


_PNG = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (C0-CF but DHT C4, JPG C8, DAC CC): they carry the image size.
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


_DAMAGED = "cannot read image (corrupt or unsupported format)"


def image_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of a PNG, JPEG or BMP file, read from its header without decoding it;
    InputError for another format, a damaged header, or a size `size_problem` refuses."""
    path = Path(path)
    with path.open("rb") as file:
        head = file.read(26)
        if head.startswith(_PNG) and head[12:16] == b"IHDR":
            width, height = struct.unpack(">II", head[16:24])
        elif head.startswith(b"BM") and len(head) >= 26:
            if int.from_bytes(head[14:18], "little") == 12:  # OS/2 1.x header: 16-bit sizes
                width, height = struct.unpack("<HH", head[18:22])
            else:  # BITMAPINFOHEADER and later: 32-bit, a negative height stores rows top-down
                width, height = struct.unpack("<ii", head[18:26])
                height = abs(height)
        elif head.startswith(b"\xff\xd8"):
            file.seek(2)
            width, height = _jpeg_size(file, path)
        else:
            raise InputError(path, _DAMAGED)
    if width <= 0 or height <= 0:
        raise InputError(path, f"image header gives no size ({width}x{height})")
    if (problem := size_problem(width, height)) is not None:
        raise InputError(path, problem)
    return width, height


def _jpeg_size(file: BinaryIO, path: Path) -> tuple[int, int]:
    """(width, height) from a JPEG's start-of-frame segment, skipping the segments before it
    (each one read as its 4-byte header and a seek)."""
    while True:
        marker = file.read(2)
        if len(marker) < 2 or marker[0] != 0xFF:
            raise InputError(path, _DAMAGED)
        kind = marker[1]
        if kind == 0xFF:  # fill byte: the marker comes next
            file.seek(-1, 1)
            continue
        if kind in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            continue
        if kind in (0xD9, 0xDA):  # end of image, start of scan: no size came first
            raise InputError(path, _DAMAGED)
        length = int.from_bytes(file.read(2), "big")
        if kind in _SOF:
            segment = file.read(5)
            if len(segment) < 5:
                break
            height, width = struct.unpack(">HH", segment[1:5])
            return width, height
        if length < 2:
            break
        file.seek(length - 2, 1)
    raise InputError(path, _DAMAGED)


def _natural_key(name: str) -> list[int | str]:
    """Sort key so that frame2.jpg comes before frame10.jpg."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name.lower())]


def _frame_number(file: Path) -> int | None:
    """The frame number in an image's name: its last run of digits (000057.jpg, frame_57.png:
    57), or None."""
    digits = re.findall(r"\d+", file.stem)
    return int(digits[-1]) if digits else None


def number_images(files: list[Path]) -> tuple[list[Path], list[int]]:
    """`files` in frame order and their frame numbers: by the digits in their names (numbers
    from 0 count from 1: 000000.jpg is frame 1), else, where no name has digits, in natural
    order from 1. InputError for two images of one number, a name without digits among named
    ones, or gaps that would ask for more frames than the images justify."""
    numbers = [_frame_number(f) for f in files]
    unnumbered = [f for f, n in zip(files, numbers, strict=True) if n is None]
    if len(unnumbered) == len(files):
        ordered = sorted(files, key=lambda p: _natural_key(p.name))
        return ordered, list(range(1, len(ordered) + 1))
    if unnumbered:
        raise InputError(
            unnumbered[0], "image name has no frame number, the others do: rename or remove it"
        )
    pairs = sorted(zip(numbers, files, strict=True), key=lambda pair: pair[0])
    ordered, found = [f for _, f in pairs], [int(n) for n, _ in pairs]
    for i in range(1, len(found)):
        if found[i] == found[i - 1]:
            raise InputError(ordered[i], f"frame {found[i]} is also {ordered[i - 1].name}")
    if found[0] == 0:
        found = [n + 1 for n in found]
    limit = BLANK_FRAMES_FREE + BLANK_FRAMES_PER_ROW * len(found)
    if found[-1] > MAX_FRAMES or found[-1] - len(found) > limit:
        raise InputError(
            ordered[-1],
            f"frame {found[-1]} leaves {found[-1] - len(found)} frames without an image "
            f"(at most {BLANK_FRAMES_FREE} + {BLANK_FRAMES_PER_ROW} per image = {limit})",
        )
    return ordered, found


def missing_frames(numbers: list[int], shown: int = 5) -> tuple[int, list[int]]:
    """(how many frames 1..last have no image, the first `shown` of them) of sorted `numbers`."""
    first: list[int] = []
    expected = 1
    for number in numbers:
        first.extend(range(expected, min(number, expected + shown - len(first))))
        expected = number + 1
    return numbers[-1] - len(numbers), first


class ImageFolderFrames(FrameSource):
    """Images of a folder (.jpg .jpeg .png .bmp) numbered by their names (`number_images`).

    `n_frames` is the last frame number; frames without an image are gaps (said once, as a
    warning): the images yield their own numbers and the frame loop pairs detections by
    number. An entry that is not a regular file (a FIFO named x.jpg) is refused, not opened.
    """

    def __init__(self, folder: str | Path, *, seqinfo: SeqInfo | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(self.folder, "image folder not found")
        files = [
            p
            for p in self.folder.iterdir()
            if p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith(".")
        ]
        if odd := next((p for p in files if not p.is_file()), None):  # a FIFO would hang
            raise InputError(odd, "not a regular file (a FIFO or a folder?): move it out")
        if not files:
            raise InputError(self.folder, f"no images ({', '.join(IMAGE_EXTENSIONS)}) in folder")
        self.files, self.numbers = number_images(files)
        # Every header before the first decode (about 20 us an image): a frame too large or of
        # another size is refused before any work, not after the frames before it.
        self._header = image_size(self.files[0])
        for file in self.files[1:]:
            self._check_size(file)
        first = self._read(self.files[0])
        self.height, self.width = first.shape[:2]
        self.n_frames = self.numbers[-1]
        self.fps = seqinfo.frame_rate if seqinfo is not None else None
        if seqinfo is not None:
            if (seqinfo.width, seqinfo.height) != (self.width, self.height):
                raise InputError(
                    self.files[0],
                    f"image is {self.width}x{self.height} but seqinfo.ini says "
                    f"{seqinfo.width}x{seqinfo.height}",
                )
            if seqinfo.seq_length != self.n_frames:
                log.warning(
                    "%s: seqinfo.ini says seqLength=%d, the last image is frame %d",
                    self.folder,
                    seqinfo.seq_length,
                    self.n_frames,
                )
        missing, first_missing = missing_frames(self.numbers)
        if missing:
            shown = ", ".join(map(str, first_missing)) + (
                ", ..." if missing > len(first_missing) else ""
            )
            log.warning(
                "%s: %d missing image%s (frame%s %s); tracked on detections alone",
                self.folder,
                missing,
                "s" * (missing > 1),
                "s" * (missing > 1),
                shown,
            )

    def _check_size(self, file: Path) -> None:
        """InputError unless `file` is a regular file whose header gives the first image's size."""
        if not file.is_file():  # replaced by a FIFO or a folder since it was listed
            raise InputError(file, "not a regular file")
        size, header = image_size(file), self._header
        if size != header:
            raise InputError(
                file, f"image is {size[0]}x{size[1]}, earlier frames are {header[0]}x{header[1]}"
            )

    def _read(self, file: Path) -> np.ndarray:
        """The decoded image, its header checked first (it may have changed since `__init__`)."""
        self._check_size(file)
        image = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(file, "cannot read image (corrupt or unsupported format)")
        return image

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        for number, file in zip(self.numbers, self.files, strict=True):
            image = self._read(file)
            if image.shape[:2] != (self.height, self.width):  # its EXIF turned it
                raise InputError(
                    file,
                    f"image is {image.shape[1]}x{image.shape[0]}, earlier frames are "
                    f"{self.width}x{self.height}",
                )
            yield number, image


class BlankFrames(FrameSource):
    """Black frames, for motion-only runs on detections that have no images."""

    def __init__(self, width: int, height: int, n_frames: int, fps: float | None = None) -> None:
        if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE and n_frames >= 0):
            raise ConfigError(
                f"BlankFrames needs width, height >= 1 and <= {MAX_SIDE}, n_frames >= 0: got "
                f"{width}x{height}, {n_frames} frames"
            )
        self.width, self.height, self.n_frames, self.fps = width, height, n_frames, fps

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        for number in range(1, self.n_frames + 1):
            yield number, np.zeros((self.height, self.width, 3), dtype=np.uint8)


def open_frames(source: str | Path, *, seqinfo: SeqInfo | None = None) -> FrameSource:
    """Open a video file, an image folder or a MOTChallenge sequence folder (img1/ + seqinfo.ini).

    `seqinfo` supplies the frame rate (and the expected image size) where the source lacks it;
    a sequence folder's own seqinfo.ini is read when `seqinfo` is not given.
    """
    source = Path(source)
    if source.is_file():
        return VideoFrames(source, fps=seqinfo.frame_rate if seqinfo is not None else None)
    if not source.is_dir():
        raise InputError(source, "no such video file or image folder")
    is_sequence = (source / "seqinfo.ini").is_file()
    if is_sequence and seqinfo is None:
        seqinfo = read_seqinfo(source / "seqinfo.ini")
    if is_sequence or (source / "img1").is_dir():
        source = source / (seqinfo.im_dir if seqinfo is not None else "img1")
    return ImageFolderFrames(source, seqinfo=seqinfo)


def camera_or_stream(source: str | Path) -> int | str | None:
    """What `cv2.VideoCapture` takes for a webcam index ("0") or a stream URL (rtsp://,
    http(s)://), else None (a path). An existing file or folder named "0" stays a path, so a
    source that worked before still does. A URL must come as a str: Path() folds its `//`."""
    text = str(source).strip()
    if isinstance(source, str) and text.lower().startswith(STREAM_PREFIXES):
        return text
    if text.isdigit() and not Path(text).exists():
        return int(text)
    return None


def stream_name(target: int | str) -> str:
    """The outputs' name for a live source: camera0, or the URL's last path part or host
    (never its user:password)."""
    if isinstance(target, int):
        return f"camera{target}"
    url = urlsplit(target)
    name = Path(url.path).stem or url.hostname or "stream"
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


@contextmanager
def _quiet_opencv() -> Iterator[None]:
    """OpenCV's log, and whatever its backends print (FFmpeg's "Connection refused"), off
    meanwhile: probing a missing camera prints a dozen lines before the one-line error that
    says it. The backends write to file descriptor 2 from C, so that is what is muted."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    sys.stderr.flush()
    try:
        saved: int | None = os.dup(2)
    except OSError:  # no stderr at all: nothing to mute
        saved = None
    try:
        if saved is not None:
            with open(os.devnull, "wb") as null:
                os.dup2(null.fileno(), 2)
        yield
    finally:
        if saved is not None:
            os.dup2(saved, 2)
            os.close(saved)
        cv2.utils.logging.setLogLevel(level)


class StreamFrames(_CaptureFrames):
    """A webcam or network stream through `cv2.VideoCapture`: no frame count, runs until a read
    fails (the stream ended or dropped) or the user stops it (Ctrl-C keeps the outputs).

    A stream URL must open, and give each frame, within `timeout` seconds (OpenCV's FFmpeg
    backend: CAP_PROP_OPEN_TIMEOUT_MSEC, CAP_PROP_READ_TIMEOUT_MSEC); a server that accepts
    and never answers fails then, in one line. A camera keeps its driver's own timeouts.
    """

    def __init__(
        self, target: int | str, *, fps: float | None = None, timeout: float = STREAM_TIMEOUT
    ) -> None:
        if not (isinstance(timeout, int | float) and 0 < timeout <= 3600):
            raise ConfigError(f"--timeout must be > 0 and at most 3600 seconds, got {timeout!r}")
        self.target = target
        self.label = f"camera {target}" if isinstance(target, int) else str(target)
        self.name = stream_name(target)
        ms = round(timeout * 1000)
        within = "" if isinstance(target, int) else f" within {timeout:g} s"
        with _quiet_opencv():
            if isinstance(target, int):
                self._cap = cv2.VideoCapture(target)
            else:
                limits = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]
                self._cap = cv2.VideoCapture(target, cv2.CAP_FFMPEG, limits)
            if not self._cap.isOpened():
                self._cap.release()
                raise ConfigError(
                    f"{self.label}: cannot open it{within} (no such camera, or unreachable)"
                )
            ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise ConfigError(f"{self.label}: opened, but gave no frame{within}")
        self._first: np.ndarray | None = first
        self.height, self.width = first.shape[:2]
        if (problem := size_problem(self.width, self.height)) is not None:
            self._cap.release()
            raise ConfigError(f"{self.label}: {problem}")
        rate = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if fps is not None else (rate if 0 < rate <= 1000 else None)
        self.n_frames = None
