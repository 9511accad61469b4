"""Annotated MP4: boxes coloured by id, id labels, short trails and the running count.

The video is written to a hidden temporary name and renamed at close (`croptrack.files.AtomicFile`),
so a file with the final name is always a complete, playable video (also after Ctrl-C: what was
seen so far).

Codec: MPEG-4 Part 2 (FourCC mp4v) in .mp4, encoded by FFmpeg through PyAV at a bit rate
proportional to the pixels per second (`BITS_PER_PIXEL`). It plays wherever OpenCV's own mp4v
files play, and it is the cheapest encoder here. Measured at 1080p on one core: OpenCV's own mp4v
writer (the one before) spends about 1.7 times its CPU on the same frames (it converts BGR to
YUV in swscale and spends about 30 Mbit/s); libx264 (in PyAV's wheels) at its ultrafast preset
1.5-2 times. Conversion (OpenCV's SIMD BGR -> I420) and encoding run on a writer thread behind
the frame loop (`threaded`), beside it: both release the GIL.
"""

from __future__ import annotations

import colorsys
import contextlib
import logging
import math
from collections import deque
from fractions import Fraction
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from croptrack.counting.tables import ClassCounter
from croptrack.errors import ConfigError, InputError
from croptrack.files import AtomicFile
from croptrack.threads import Behind

_GOLDEN = 0.618033988749895  # hue step: consecutive ids get well separated colours
# Bits per pixel per frame: 15.6 Mbit/s at 1920x1080 and 30 fps. On rendered cotton at 1080p:
# PSNR 38.5 dB against the frames given (OpenCV's mp4v writer: 39.8 dB in 1.7 times the bytes).
BITS_PER_PIXEL = 0.25
MIN_WIDTH = 64  # a narrower review video shows nothing legible
# MPEG-4 Part 2 codes each side in 13 bits (8191 at most; FFmpeg refuses 8192): larger frames
# are scaled down to fit, at an even size for YUV 4:2:0.
MAX_CODED_SIDE = 8190
# A run without images draws its tracks on black: more pixels show nothing more, so its video
# is at most this a side (a blank size is guessed from the boxes and may be 16k px).
MAX_BLANK_SIDE = 1920

log = logging.getLogger(__name__)


def check_video_width(width: int) -> int:
    """`width` if it is 0 (the frames' own size) or at least MIN_WIDTH px; ConfigError if not."""
    if not (isinstance(width, int) and (width == 0 or width >= MIN_WIDTH)):
        raise ConfigError(
            f"--video-width must be 0 (the frames' own) or at least {MIN_WIDTH} px, got {width!r}"
        )
    return width


def video_size(
    width: int, height: int, max_width: int = 0, max_side: int = MAX_CODED_SIDE
) -> tuple[int, int]:
    """The review video's size for frames of `width` x `height`: shrunk to `max_width` (0: no
    limit) and to `max_side` (at most MAX_CODED_SIDE) a side, the aspect kept."""
    side = min(max_side, MAX_CODED_SIDE)
    scale = min(1.0, side / width, side / height)
    if max_width and width > max_width:
        scale = min(scale, max_width / width)
    if scale == 1.0:
        return width, height
    return max(1, math.floor(width * scale)), max(1, math.floor(height * scale))


def id_colour(track_id: int) -> tuple[int, int, int]:
    """A bright BGR colour that is stable for an id across frames and runs."""
    r, g, b = colorsys.hsv_to_rgb((track_id * _GOLDEN) % 1.0, 0.85, 1.0)
    return int(b * 255), int(g * 255), int(r * 255)


class Mpeg4Writer:
    """BGR frames of one size -> an MPEG-4 Part 2 video file at `fps` (`write`, `release`).

    YUV 4:2:0 needs even sizes: an odd last row or column is repeated (the video is then one
    pixel wider or taller than the frames). Raises ValueError where FFmpeg cannot write `path`.
    """

    def __init__(self, path: str | Path, *, fps: float, size: tuple[int, int]) -> None:
        import av  # FFmpeg; only where a video is written

        width, height = size
        self._pad = (height % 2, width % 2)  # rows, columns to add
        rate = Fraction(fps).limit_denominator(1001)
        try:
            self._container: Any = av.open(str(path), "w")
        except av.FFmpegError as exc:
            raise ValueError(str(exc)) from None
        try:
            stream = self._container.add_stream("mpeg4", rate=rate)
        except (av.FFmpegError, ValueError) as exc:
            self._container.close()
            raise ValueError(str(exc)) from None
        stream.width, stream.height = width + self._pad[1], height + self._pad[0]
        stream.pix_fmt = "yuv420p"
        stream.bit_rate = int(BITS_PER_PIXEL * stream.width * stream.height * float(rate))
        stream.thread_count = 1  # the writer thread is the parallelism; FFmpeg's own adds CPU
        self._stream, self._frame_type = stream, av.VideoFrame

    def write(self, image: np.ndarray) -> None:
        if any(self._pad):
            rows, cols = self._pad
            image = cv2.copyMakeBorder(image, 0, rows, 0, cols, cv2.BORDER_REPLICATE)
        i420 = cv2.cvtColor(image, cv2.COLOR_BGR2YUV_I420)
        frame = self._frame_type.from_ndarray(i420, format="yuv420p")
        self._container.mux(self._stream.encode(frame))

    def release(self) -> None:
        """Flush the encoder and close the file (once)."""
        if self._container is None:
            return
        container, self._container = self._container, None
        try:
            container.mux(self._stream.encode(None))
        finally:
            container.close()


class VideoSink:
    """Draws each frame's tracks and appends it to an mp4v video at `fps`.

    With `max_width`, frames wider than that are shrunk (the aspect kept) before drawing: a
    review video at 960 px is a quarter of the pixels of 1080p to draw and encode, the largest
    cost of a run after the embedding. The tracks files keep full-resolution coordinates.
    Frames larger than the codec takes (MAX_CODED_SIDE a side) are scaled down too, said once.
    A frame without an image (a gap in an image folder) shows the image before it under its
    own tracks (black before the first image), said once. With `blank` (width, height), a run
    without images, every frame is drawn on black made at the video's size: a full-size blank
    frame is never allocated (one far box can ask for 16k x 16k).
    Frames are drawn in `add` (on a copy). With `threaded` (the default) they are encoded on
    a writer thread, in order, at most a few frames behind `add`; an error there is raised by
    the next `add` or by `close`, which first writes every frame handed over and keeps the
    frames before the error (where the encoder cannot finish the file at all, its temporary
    file is removed).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float,
        min_track_length: int = 1,
        trail: int = 20,
        class_names: dict[int, str] | None = None,
        threaded: bool = True,
        max_width: int = 0,
        blank: tuple[int, int] | None = None,
    ) -> None:
        self.path = Path(path)
        self.blank = blank
        self.fps = float(fps)
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{self.path}: the video's frame rate must be > 0, got {fps!r}")
        self.max_width = check_video_width(max_width)
        self.threaded = threaded
        self._behind: Behind | None = None  # the writer thread, from the first frame
        self.min_track_length = min_track_length
        self.trail = trail
        self.class_names = class_names
        self._counter = ClassCounter(min_track_length=min_track_length)
        self._file: AtomicFile | None = None  # the video's temporary file, from the first frame
        self._writer: Mpeg4Writer | None = None
        self._size: tuple[int, int] | None = None  # the frames' (width, height)
        self._scaled: tuple[int, int] | None = None  # the video's
        self._trails: dict[int, deque[tuple[int, int]]] = {}
        self._last_seen: dict[int, int] = {}
        self._image: np.ndarray | None = None  # the last image, shown again for a gap
        self._early: list[tuple[int, np.ndarray]] = []  # gap frames before the first image
        self._said_gap = False

    def _open(self, width: int, height: int) -> Mpeg4Writer:
        file = AtomicFile(self.path)  # keeps .mp4: the container is chosen by the name
        side = MAX_BLANK_SIDE if self.blank is not None else MAX_CODED_SIDE
        self._scaled = video_size(width, height, self.max_width, side)
        if self.blank is None and max(width, height) > MAX_CODED_SIDE:
            log.warning(
                "%s: frames of %dx%d are scaled to %dx%d for the video (MPEG-4 takes at most "
                "%d px a side); the tracks keep full-size coordinates",
                self.path,
                width,
                height,
                *self._scaled,
                MAX_CODED_SIDE,
            )
        try:
            writer = Mpeg4Writer(file.tmp, fps=self.fps, size=self._scaled)
        except ValueError as exc:
            file.discard()
            raise InputError(self.path, f"cannot write an mp4v video here ({exc})") from None
        except BaseException:
            file.discard()
            raise
        self._file, self._size = file, (width, height)
        return writer

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        if image is None and self.blank is not None:
            self._write(frame, None, tracks)
            return
        if image is None:
            if not self._said_gap:
                log.warning(
                    "%s: frame %d has no image: shown on the image before it (black before "
                    "the first), with its own tracks",
                    self.path,
                    frame,
                )
                self._said_gap = True
            if self._image is None:
                self._early.append((frame, tracks))  # bounded: the image folder's gap limit
                return
            image = self._image
        elif self._image is None and self._early:
            early, self._early = self._early, []
            for number, rows in early:
                self._write(number, np.zeros_like(image), rows)
        self._image = image
        self._write(frame, image, tracks)

    def _write(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        """Draw and hand over one frame; `image` None: black (`blank`) at the video's size."""
        width, height = (image.shape[1], image.shape[0]) if image is not None else self.blank
        if self._writer is None:
            self._writer = self._open(width, height)
        elif self._size != (width, height):
            raise InputError(self.path, f"frame {frame} is {width}x{height}, not {self._size}")
        assert self._scaled is not None  # set by _open: for the type checker
        if image is None:
            image = np.zeros((self._scaled[1], self._scaled[0], 3), np.uint8)
        elif self._scaled != (width, height):
            image = cv2.resize(image, self._scaled, interpolation=cv2.INTER_AREA)
        if self._scaled != (width, height):
            tracks = np.array(tracks, dtype=np.float64)  # a copy: the caller's stay full size
            tracks[:, [0, 2]] *= self._scaled[0] / width
            tracks[:, [1, 3]] *= self._scaled[1] / height
        drawn = self.draw(frame, image, tracks)
        if not self.threaded:
            self._writer.write(drawn)
            return
        if self._behind is None:
            self._behind = Behind(name="croptrack-video-writer")
        self._behind.submit(self._writer.write, drawn)

    def draw(self, frame: int, image: np.ndarray, tracks: np.ndarray) -> np.ndarray:
        """A copy of `image` with this frame's tracks, their trails and the running count."""
        out = image.copy()
        scale = max(1, round(min(out.shape[:2]) / 400))
        for x1, y1, x2, y2, tid, *_ in tracks:
            track_id = int(tid)
            self._last_seen[track_id] = frame
            self._trails.setdefault(track_id, deque(maxlen=self.trail)).append(
                (int((x1 + x2) / 2), int((y1 + y2) / 2))
            )
        for track_id in [t for t, f in self._last_seen.items() if frame - f > self.trail]:
            del self._trails[track_id], self._last_seen[track_id]
        for track_id, points in self._trails.items():
            if len(points) > 1:
                pts = np.array(points, dtype=np.int32).reshape(-1, 1, 2)
                cv2.polylines(out, [pts], False, id_colour(track_id), scale, cv2.LINE_AA)
        for x1, y1, x2, y2, tid, *_ in tracks:
            colour = id_colour(int(tid))
            p1, p2 = (int(x1), int(y1)), (int(x2), int(y2))
            cv2.rectangle(out, p1, p2, colour, scale)
            _label(out, str(int(tid)), p1, colour, scale)
        self._counter.update(tracks)
        text = header_text(frame, len(tracks), self._counter.counts(), self.class_names)
        _label(out, text, (0, 0), None, scale)
        return out

    def close(self, interrupted: bool = False) -> None:  # noqa: ARG002 (Sink protocol)
        if self._writer is None:
            if self._early:
                log.warning("%s: no frame had an image: no video written", self.path)
            return
        behind, self._behind = self._behind, None
        writer, self._writer = self._writer, None
        file, self._file = self._file, None
        stopped = False  # Ctrl-C while the writer drained: the video is kept, then it is raised
        try:
            if behind is not None:
                try:
                    behind.finish()  # every frame handed over is written; raises its error
                except KeyboardInterrupt:
                    stopped = True
        except Exception as exc:
            with contextlib.suppress(Exception):  # the error to raise is the first one
                self._end(writer, file)  # the frames before it stay a playable video
            if isinstance(exc, ValueError) or type(exc).__module__ == "av.error":  # FFmpeg's
                raise InputError(self.path, f"cannot write the video ({exc})") from None
            raise
        self._end(writer, file)
        if stopped:
            raise KeyboardInterrupt

    @staticmethod
    def _end(writer: Mpeg4Writer, file: AtomicFile | None) -> None:
        """Finish the video file; where the encoder cannot (it never opened: nothing written),
        remove its temporary file."""
        try:
            writer.release()
        except Exception:
            if file is not None:
                file.discard()
            raise
        if file is not None:
            file.commit()


def header_text(
    frame: int, tracks: int, counts: dict[int, int], names: dict[int, str] | None = None
) -> str:
    """The video's top line: frame, tracks in view, objects counted and, where it says more
    than the total (class names known, or several classes), the count of each class."""
    text = f"frame {frame}  tracks {tracks}  count {sum(counts.values())}"
    if counts and (names or len(counts) > 1):
        label = (names or {}).get
        parts = (f"{label(c) or f'class {c}'}: {n}" for c, n in counts.items())
        text += f"  ({', '.join(parts)})"
    return text


def _label(
    image: np.ndarray,
    text: str,
    corner: tuple[int, int],
    colour: tuple[int, int, int] | None,
    scale: int,
) -> None:
    """Text on a filled box whose top-left is `corner` (white on black when colour is None)."""
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale
    (w, h), base = cv2.getTextSize(text, font, size, scale)
    x, y = max(corner[0], 0), max(corner[1] - h - base - 2, 0)
    background = colour if colour is not None else (0, 0, 0)
    cv2.rectangle(image, (x, y), (x + w + 4, y + h + base + 4), background, cv2.FILLED)
    ink = (0, 0, 0) if colour is not None else (255, 255, 255)
    cv2.putText(image, text, (x + 2, y + h + 2), font, size, ink, scale, cv2.LINE_AA)
