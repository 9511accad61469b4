"""Key frames of a run's annotated video as small JPEG thumbnails (OpenCV reads the video):
where the tracker struggled is best seen, not read."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from croptrack.report.data import busiest

THUMB_WIDTH = 240
JPEG_QUALITY = 70  # a 240 px frame is 6-12 KB: six of them keep the page small
KEY_FRAMES = 6


def key_frames(new_ids: np.ndarray, n: int = KEY_FRAMES) -> list[int]:
    """Frames (1-based) to show: the first and the last, and those with the most new ids after
    the first (where identities broke or objects entered), in order."""
    if not len(new_ids):
        return []
    return sorted({1, len(new_ids), *busiest(new_ids, n - 2)})[:n]


def thumbnails(video: Path, frames: Sequence[int], width: int = THUMB_WIDTH) -> dict[int, bytes]:
    """{frame: JPEG bytes} of the video's frames `frames` (1-based: the run's first frame is the
    video's first), `width` px wide; frames the video cannot give are left out."""
    cap = cv2.VideoCapture(str(video))
    shots: dict[int, bytes] = {}
    try:
        for frame in frames:
            if not cap.isOpened() or not cap.set(cv2.CAP_PROP_POS_FRAMES, frame - 1):
                continue
            ok, image = cap.read()
            if not ok:
                continue
            height = max(1, round(image.shape[0] * width / image.shape[1]))
            small = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
            ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if ok:
                shots[frame] = jpeg.tobytes()
    finally:
        cap.release()
    return shots
