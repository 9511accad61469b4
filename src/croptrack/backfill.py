"""Backfill: a run that writes files shows a confirmed track from its first frame.

ByteTrack writes a track only from its `min_hits`-th match, so that a false box's short-lived
track is never written; but so every real track loses its first frames too, a large share of
a short track at 5-10 fps. A run that writes files (or a video) can wait: each frame's rows
are held back for the longest a new track can take to be confirmed
(`TrackerConfig.confirm_window`), and the rows a still-unconfirmed track had
(`CropTrack.tentative`: any `croptrack.loop.HoldsBack` tracker's) are written with that frame
once the track is confirmed, or dropped when it never is. The result equals keeping every
track that was ever confirmed, birth frame included; a live loop that cannot wait calls
`CropTrack.update`, which shows a track from its `min_hits`-th match.

The window grows with the frame rate (and `min_hits`): its images are held within a budget in
bytes (`HeldImages`), its tracks always whole. While frames are held, a track seen again after
a miss of a few frames can be drawn across it too (`croptrack.gaps.GapFill`), and each box
smoothed with the frames held after it (`croptrack.smoothing.Smoother`).
"""

from __future__ import annotations

import dataclasses
import logging
from collections import deque
from collections.abc import Iterator
from typing import Generic, TypeVar

import cv2
import numpy as np

from croptrack.crossings import HeldHistory, Relabel, relabeled
from croptrack.gaps import GapFill
from croptrack.notices import Notices
from croptrack.smoothing import NO_STATES, FilterStates, Smoother

T = TypeVar("T")

log = logging.getLogger(__name__)


class Backfill(Generic[T]):
    """Holds `window` frames back; `push` gives the frames that are final, `flush` the rest.

    A frame is pushed as (frame, item, tracks, tentative): `item` travels with it untouched
    (the image), `tracks` are the tracker's (M, 8) output (confirmed ids, column 4) and
    `tentative` the rows of tracks matched that frame but not confirmed yet. A tentative row
    is kept when its id is among the confirmed ids of the `window` frames after it: a track is
    confirmed within `window` frames of any of its unconfirmed matches, or never. With `fill`
    (at most `window` frames long), the rows it gives for earlier frames are their tentative
    rows: kept as theirs are. With `smoother` (a lag of at most `window`), a frame's rows are
    given the boxes it smooths from the `states` pushed with it and with the frames after it.
    With `repairs` (croptrack.crossings: two tracks that crossed with their ids swapped, a
    track found again on another object), the ids they rename are renamed from the oldest held
    frame on, before it is released: in the held frames' rows and states, in the fill's memory
    and in every repair (each tells the tracker itself).
    """

    def __init__(
        self,
        window: int,
        fill: GapFill | None = None,
        smoother: Smoother | None = None,
        repairs: tuple[HeldHistory, ...] = (),
    ) -> None:
        if window < 0:
            raise ValueError(f"window must be >= 0, got {window}")
        lengths = {
            "gap fill": fill.max_frames if fill else 0,
            "lag": smoother.lag if smoother else 0,
        }
        for part, frames in lengths.items():
            if frames > window:
                raise ValueError(f"a {part} of {frames} frames needs a window that long")
        self.window, self.fill, self.smoother = window, fill, smoother
        self.repairs = repairs
        self._held: deque[tuple[int, T, np.ndarray, np.ndarray, FilterStates]] = deque()

    def push(
        self,
        frame: int,
        item: T,
        tracks: np.ndarray,
        tentative: np.ndarray,
        states: FilterStates = NO_STATES,
    ) -> Iterator[tuple[int, T, np.ndarray]]:
        """Hold this frame; give (frame, item, tracks) for each frame now `window` frames old.
        `states`: the Kalman states of the tracks matched this frame (for the smoother)."""
        if self.fill is not None:
            rows = np.concatenate([tracks, tentative]) if len(tentative) else tracks
            if len(rows):
                self._add(self.fill.fills(frame, rows))
        self._held.append((frame, item, tracks, tentative, states))
        for repair in self.repairs:
            repair.hold(frame, tracks)
        while len(self._held) > self.window:
            yield self._release()

    def _add(self, filled: list[tuple[int, np.ndarray]]) -> None:
        """Add rows to the tentative rows of the held frames they belong to."""
        if not filled:
            return
        where = {held[0]: k for k, held in enumerate(self._held)}
        for frame, rows in filled:
            k = where.get(frame)
            if k is not None:  # always, with the window at least the fill's length
                f, item, tracks, tentative, states = self._held[k]
                self._held[k] = (f, item, tracks, np.concatenate([tentative, rows]), states)

    def flush(self) -> Iterator[tuple[int, T, np.ndarray]]:
        """The frames still held, at the end of the stream (their unconfirmed rows dropped
        unless a later held frame confirms them)."""
        while self._held:
            yield self._release()

    def _release(self) -> tuple[int, T, np.ndarray]:
        for repair in self.repairs:
            for mapping in repair.judge():
                self._relabel(mapping)
        frame, item, tracks, tentative, states = self._held.popleft()
        if len(tentative) and self._held:
            later = np.concatenate([held[2][:, 4] for held in self._held])
            kept = tentative[np.isin(tentative[:, 4], later)]
            if len(kept):
                tracks = np.concatenate([tracks, kept])
                tracks = tracks[np.argsort(tracks[:, 4], kind="stable")]
        for repair in self.repairs:
            repair.release(frame, tracks)
        if self.smoother is not None and len(tracks) and len(states.ids):
            tracks = tracks.copy()
            tracks[:, :4] = self.smoother.boxes(tracks, states, [h[4] for h in self._held])
        return frame, item, tracks

    def _relabel(self, mapping: Relabel) -> None:
        """Ids renamed in every held frame (rows and filter states), the fill and the repairs."""
        for k, (frame, item, tracks, tentative, states) in enumerate(self._held):
            states = dataclasses.replace(states, ids=relabeled(states.ids, mapping))
            tracks, tentative = (
                _relabeled_rows(tracks, mapping),
                _relabeled_rows(tentative, mapping),
            )
            self._held[k] = (frame, item, tracks, tentative, states)
        if self.fill is not None:
            self.fill.relabel(mapping)
        for repair in self.repairs:
            repair.relabel(mapping)


def _relabeled_rows(rows: np.ndarray, mapping: Relabel) -> np.ndarray:
    if not len(rows) or not np.isin(rows[:, 4], list(mapping)).any():
        return rows
    rows = rows.copy()
    rows[:, 4] = relabeled(rows[:, 4], mapping)
    return rows


IMAGE_BYTES = 512 * 2**20  # decoded images a backfill may hold; beyond, they are held as JPEG
JPEG_QUALITY = 95  # held images beyond IMAGE_BYTES: about a tenth of the bytes, and the video is
# lossy anyway


class HeldImages:
    """The images of the frames a backfill holds, within `max_bytes` whatever its window.

    `max_bytes` defaults to IMAGE_BYTES. `hold` takes a frame's image as the backfill gets it
    and `release` gives it back when the backfill lets the frame go (in order). Past
    `max_bytes` of images a new one is held as a JPEG, and past `max_bytes` of those too, not
    at all (the frame then reaches the sinks without an image, as a gap: the video shows the
    image before it); each said once. The tracks are held whole either way, so the results
    are those of an unbounded backfill.
    """

    def __init__(self, window: int, max_bytes: int | None = None) -> None:
        self.window = window
        self.max_bytes = max_bytes if max_bytes is not None else IMAGE_BYTES
        self.bytes = 0
        self._notices = Notices(log, "%s")

    def hold(self, frame: int, image: np.ndarray | None) -> np.ndarray | bytes | None:
        """What to keep of `image` until its frame is released: itself, a JPEG, or None."""
        if image is None:
            return None
        if self.bytes + image.nbytes <= self.max_bytes:
            self.bytes += image.nbytes
            return image
        self._say("held as JPEG from", frame)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok and self.bytes + jpeg.nbytes <= self.max_bytes:
            self.bytes += jpeg.nbytes
            return jpeg.tobytes()
        self._say("left out of the video (it shows the image before) from", frame)
        return None

    def release(self, held: np.ndarray | bytes | None) -> np.ndarray | None:
        """The image `hold` kept, decoded again where it was held as a JPEG."""
        if held is None:
            return None
        self.bytes -= len(held) if isinstance(held, bytes) else held.nbytes
        if isinstance(held, bytes):
            return cv2.imdecode(np.frombuffer(held, np.uint8), cv2.IMREAD_COLOR)
        return held

    def _say(self, what: str, frame: int) -> None:
        self._notices.warning(
            what,
            f"backfill: holding {self.window} frames (confirm_window) passes "
            f"{self.max_bytes // 2**20} MB of images: images {what} frame {frame}; the results "
            "are not changed",
        )
