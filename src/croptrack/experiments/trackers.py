"""What `sequences` and the adapters share, so that neither imports the other: the sequence a
tracker is built for, and the timing wrapper every tracker runs in (the protocol itself is
`croptrack.loop.FrameTracker`, the frame loop's)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from croptrack.crossings import HeldHistory
from croptrack.gaps import GapFill
from croptrack.loop import NO_TRACKS, FrameTracker, HoldsBack, RefinesHeld
from croptrack.smoothing import NO_STATES, FilterStates, Smoother

LIVE = "@live"  # `default@live`: a preset as a live loop runs it (no results held back)


@dataclass(frozen=True)
class SequenceContext:
    """What a tracker factory may need to know about the sequence it will run on."""

    name: str
    frame_rate: float
    width: int
    height: int
    features: bool = False  # whether appearance features come with the detections
    frames: bool = False  # whether BGR frames come with every update (CMC on where there is one)


class TimedTracker:
    """A tracker that adds up the time spent in its `update` calls.

    This is what ms/frame measures: the tracker's own work per frame (for external trackers
    including the conversion to and from their packages' types), not reading or decoding
    frames, slicing cached features or writing results, which the loop around it does.
    """

    def __init__(self, tracker: FrameTracker) -> None:
        self.tracker = tracker
        self.seconds = 0.0
        self._holds = isinstance(tracker, HoldsBack)  # asked once: the check reads properties
        self._refines = isinstance(tracker, RefinesHeld)

    def update(
        self, dets: np.ndarray, features: np.ndarray | None = None, frame: np.ndarray | None = None
    ) -> np.ndarray:
        started = time.perf_counter()
        try:
            return self.tracker.update(dets, features=features, frame=frame)
        finally:
            self.seconds += time.perf_counter() - started

    def reset(self) -> None:
        self.tracker.reset()

    def hold_back(self, on: bool) -> int:  # the wrapped tracker's (HoldsBack), 0: none
        return self.tracker.hold_back(on) if self._holds else 0  # type: ignore[attr-defined]

    @property
    def tentative(self) -> np.ndarray:
        return self.tracker.tentative if self._holds else NO_TRACKS  # type: ignore[attr-defined]

    # the wrapped tracker's parts (RefinesHeld), None: none
    def gap_fill(self) -> GapFill | None:
        return self.tracker.gap_fill() if self._refines else None

    def smoother(self) -> Smoother | None:
        return self.tracker.smoother() if self._refines else None

    def id_repairs(self) -> tuple[HeldHistory, ...]:
        return self.tracker.id_repairs() if self._refines else ()

    @property
    def filter_states(self) -> FilterStates:
        return self.tracker.filter_states if self._refines else NO_STATES  # type: ignore[attr-defined]
