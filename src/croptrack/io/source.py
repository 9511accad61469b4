"""A source, resolved once: what `croptrack track` (and each source of a batch) reads.

`open_source` looks at the path (or webcam index, or stream URL) one time and answers every
question the run will ask of it: real frames or blank ones (and their size), the detections and
their file, the frame rate and where it came from, the outputs' name, the seqinfo.ini that
describes it. The answer is one frozen `Source` that is handed down: the frame loop, the
tracker's configuration, the embedder and the output sinks read it, and none of them looks at
the source again (seqinfo.ini is read once).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from croptrack.errors import ConfigError, InputError
from croptrack.io.frames import (
    STREAM_TIMEOUT,
    BlankFrames,
    FrameSource,
    StreamFrames,
    VideoFrames,
    camera_or_stream,
    open_frames,
)
from croptrack.io.mot import (
    SeqInfo,
    blank_frame_size,
    check_frames,
    frames_without_images,
    read_det,
    read_seqinfo,
)

__all__ = ["DEFAULT_FPS", "Source", "find_sequences", "has_images", "open_source"]

log = logging.getLogger(__name__)

DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class Source:
    """What a run reads: frames (real or blank), detections if a file gave them, frame rate.

    `fps_from` and `size_from` say where the frame rate and blank frames' size came from (for
    the user); `seqinfo` is the seqinfo.ini describing the source (its own, or the one of the
    sequence whose image folder it is), read from `seqinfo_path`.
    """

    name: str
    frames: FrameSource
    det: np.ndarray | None
    det_path: Path | None
    fps: float
    images: bool
    fps_from: str = "the default"  # where the frame rate came from, for the user
    size_from: str | None = None  # where blank frames' size came from (--no-images)
    seqinfo: SeqInfo | None = None
    seqinfo_path: Path | None = None

    @property
    def n_frames(self) -> int:
        """Frames to feed: the frame source's count, or det.txt's last frame if that is later."""
        last_det = int(self.det[:, 0].max()) if self.det is not None and len(self.det) else 0
        return max(self.frames.n_frames or 0, last_det)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the frames."""
        return self.frames.width, self.frames.height


def has_images(seq_dir: str | Path, info: SeqInfo | None = None) -> bool:
    """Whether a sequence folder has images (its seqinfo.ini's imDir, else img1/)."""
    seq_dir = Path(seq_dir)
    if info is None and (seq_dir / "seqinfo.ini").is_file():
        info = read_seqinfo(seq_dir / "seqinfo.ini")
    im_dir = seq_dir / (info.im_dir if info is not None else "img1")
    return im_dir.is_dir() and any(im_dir.iterdir())


def find_sequences(root: str | Path) -> list[Path]:
    """The sequence folders of a dataset with ground truth, in name order: the sub-folders of
    `root` holding gt/gt.txt and det/det.txt (what the experiments and `croptrack tune` run)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "dataset folder not found")
    seqs = sorted(
        p
        for p in root.iterdir()
        if (p / "gt" / "gt.txt").is_file() and (p / "det" / "det.txt").is_file()
    )
    if not seqs:
        raise InputError(root, "no sequences found (expected <seq>/gt/gt.txt and det/det.txt)")
    return seqs


def open_source(
    source: str | Path,
    *,
    dets: str | Path | None = None,
    need_dets: bool = True,
    images: bool = True,
    width: int | None = None,
    height: int | None = None,
    fps: float | None = None,
    timeout: float = STREAM_TIMEOUT,
) -> Source:
    """Open a video file, an image folder or a MOTChallenge sequence folder with its detections.

    Detections come from `dets`, else from a sequence folder's det/det.txt (`need_dets=False`
    when a detector supplies them instead). `images=False` runs on blank frames of
    `width` x `height` (default: seqinfo.ini's size, else the smallest common video size that
    holds every box, see `blank_frame_size`) for detections without images, for seqLength
    frames (else det.txt's last frame; see `frames_without_images` for the bound). The frame
    rate is `fps`, else the source's, else seqinfo.ini's (also the one above an img1/ folder),
    else 30. A webcam index ("0") or a stream URL (rtsp://, http(s)://) is read live
    (`camera_or_stream`), each frame within `timeout` seconds. A det.txt without rows is a
    warning (nothing to track), not an error.
    """
    target = camera_or_stream(source)
    if target is not None:
        return _live_source(
            target, dets=dets, need_dets=need_dets, images=images, fps=fps, timeout=timeout
        )
    source = Path(source)
    if not source.exists():
        raise InputError(source, "no such video file, image folder or sequence folder")
    info: SeqInfo | None = None
    if source.is_dir() and (source / "seqinfo.ini").is_file():
        info = read_seqinfo(source / "seqinfo.ini")
    det_path, det = _detections(source, dets, info, need_dets=need_dets)
    size_from: str | None = None  # blank frames' size: where it came from
    if images:
        if source.is_dir() and (source / "det").is_dir() and not has_images(source, info):
            raise InputError(source, "sequence has no images; use --no-images (motion only)")
        frames: FrameSource = open_frames(source, seqinfo=info)
    else:
        if det is None:
            raise InputError(source, "--no-images needs detections from a det.txt")
        frames, size_from = _blank_frames(source, det, det_path, info, width, height, fps)
    if info is not None:
        ini: Path | None = source / "seqinfo.ini"
        described: SeqInfo | None = info
        name = info.name
    else:  # an image folder (imDir, img1/) of a sequence: that sequence's seqinfo.ini
        ini, described = _seqinfo_above(source)
        name = source.parent.name if source.name == "img1" else source.stem
    rate, rate_from = _frame_rate(fps, frames, described, ini)
    return Source(name, frames, det, det_path, rate, images, rate_from, size_from, described, ini)


def _detections(
    source: Path, dets: str | Path | None, info: SeqInfo | None, *, need_dets: bool
) -> tuple[Path | None, np.ndarray | None]:
    """(path, rows) of the source's detections: `dets`, else a sequence folder's det/det.txt,
    else (None, None) where a detector supplies them (`need_dets=False`)."""
    det_path = Path(dets) if dets is not None else None
    if det_path is None and source.is_dir() and (source / "det" / "det.txt").is_file():
        det_path = source / "det" / "det.txt"
    if det_path is None and need_dets:
        raise InputError(source, "no detections: give --dets det.txt or --detector")
    det = _read_det(det_path) if det_path is not None else None
    if det is not None and info is not None:
        check_frames(det_path, det[:, 0], info.seq_length, source / "seqinfo.ini")
    return det_path, det


def _read_det(path: Path) -> np.ndarray:
    """det.txt's rows; a file without any is said (the run then tracks nothing)."""
    det = read_det(path)
    if len(det) == 0:
        log.warning("%s: no detections: nothing to track", path)
    return det


def _blank_frames(
    source: Path,
    det: np.ndarray,
    det_path: Path | None,
    info: SeqInfo | None,
    width: int | None,
    height: int | None,
    fps: float | None,
) -> tuple[BlankFrames, str]:
    """Blank frames for detections without images, and where their size came from."""
    if width is not None and height is not None:
        size, size_from = (width, height), "--width, --height"
    else:
        size = blank_frame_size(det, det_path, info)
        size_from = (
            str(source / "seqinfo.ini")
            if info is not None
            else "the smallest video size of the boxes"
        )
    if (width is None) != (height is None):
        size_from += ", --width" if width is not None else ", --height"
    n_frames = frames_without_images(det, det_path, info, source / "seqinfo.ini")
    return BlankFrames(width or size[0], height or size[1], n_frames, fps), size_from


def _seqinfo_above(folder: Path) -> tuple[Path | None, SeqInfo | None]:
    """(path, contents) of the seqinfo.ini of the sequence whose image folder (imDir, img1/)
    `folder` is, else (None, None)."""
    ini = folder.parent / "seqinfo.ini"
    if not folder.is_dir() or not ini.is_file():
        return None, None
    info = read_seqinfo(ini)
    im_dir = ini.parent / info.im_dir
    return (ini, info) if im_dir.resolve() == folder.resolve() else (None, None)


# `Source.fps_from` of a source without a frame rate: said as a warning by `track_to_folder`
# once the outputs are checked, so that a refusal stays the one line of output.
NO_FRAME_RATE = "the default: the source has none"


def _frame_rate(
    fps: float | None,
    frames: FrameSource,
    info: SeqInfo | None,
    ini: Path | None,
) -> tuple[float, str]:
    """The run's frame rate and where it came from (said by `croptrack track`): --fps, else the
    video container's or the stream's, else seqinfo.ini `info` (read from `ini`), else
    DEFAULT_FPS."""
    if fps is not None:
        return float(fps), "--fps"
    if isinstance(frames, VideoFrames | StreamFrames) and frames.fps:
        kind = "the video container" if isinstance(frames, VideoFrames) else "the stream"
        return float(frames.fps), kind
    if info is not None:
        return float(info.frame_rate), str(ini)
    return DEFAULT_FPS, NO_FRAME_RATE


def _live_source(
    target: int | str,
    *,
    dets: str | Path | None,
    need_dets: bool,
    images: bool,
    fps: float | None,
    timeout: float,
) -> Source:
    """A webcam or network stream, read as it comes; detections usually from a detector."""
    label = f"camera {target}" if isinstance(target, int) else target
    if not images:
        raise ConfigError(f"{label}: --no-images is for detections without images")
    det_path = Path(dets) if dets is not None else None
    if det_path is None and need_dets:
        raise ConfigError(f"{label}: a camera or stream needs --detector")
    det = _read_det(det_path) if det_path is not None else None
    frames = StreamFrames(target, fps=fps, timeout=timeout)
    rate, rate_from = _frame_rate(fps, frames, None, None)
    return Source(frames.name, frames, det, det_path, rate, True, rate_from)
