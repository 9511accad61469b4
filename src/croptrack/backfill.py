"""Backfill: a run that writes files shows a confirmed track from its first frame.

ByteTrack writes a track only from its `min_hits`-th match, so that a false box's short-lived
track is never written; but so every real track loses its first frames too, a large share of
a short track at 5-10 fps. A run that writes files (or a video) can wait: each frame's rows
are held back for the longest a new track can take to be confirmed
(`TrackerConfig.confirm_window`), and the rows a still-unconfirmed track had
(`CropTrack.tentative`) are written with that frame once the track is confirmed, or dropped
when it never is. The result equals keeping every track that was ever confirmed, birth frame
included; a live loop that cannot wait calls `CropTrack.update`, which shows a track from its
`min_hits`-th match.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")


class Backfill(Generic[T]):
    """Holds `window` frames back; `push` gives the frames that are final, `flush` the rest.

    A frame is pushed as (frame, item, tracks, tentative): `item` travels with it untouched
    (the image), `tracks` are the tracker's (M, 8) output (confirmed ids, column 4) and
    `tentative` the rows of tracks matched that frame but not confirmed yet. A tentative row
    is kept when its id is among the confirmed ids of the `window` frames after it: a track is
    confirmed within `window` frames of any of its unconfirmed matches, or never.
    """

    def __init__(self, window: int) -> None:
        if window < 0:
            raise ValueError(f"window must be >= 0, got {window}")
        self.window = window
        self._held: deque[tuple[int, T, np.ndarray, np.ndarray]] = deque()

    def push(
        self, frame: int, item: T, tracks: np.ndarray, tentative: np.ndarray
    ) -> Iterator[tuple[int, T, np.ndarray]]:
        """Hold this frame; give (frame, item, tracks) for each frame now `window` frames old."""
        self._held.append((frame, item, tracks, tentative))
        while len(self._held) > self.window:
            yield self._release()

    def flush(self) -> Iterator[tuple[int, T, np.ndarray]]:
        """The frames still held, at the end of the stream (their unconfirmed rows dropped
        unless a later held frame confirms them)."""
        while self._held:
            yield self._release()

    def _release(self) -> tuple[int, T, np.ndarray]:
        frame, item, tracks, tentative = self._held.popleft()
        if len(tentative) and self._held:
            later = np.concatenate([held[2][:, 4] for held in self._held])
            kept = tentative[np.isin(tentative[:, 4], later)]
            if len(kept):
                tracks = np.concatenate([tracks, kept])
                tracks = tracks[np.argsort(tracks[:, 4], kind="stable")]
        return frame, item, tracks
