"""The frame loop's tracker interface: `FrameTracker`, and the optional `HoldsBack` and
`EmbedsAhead` parts it asks for with isinstance (no tracker class, no getattr)."""

from __future__ import annotations

import numpy as np

from croptrack import CropTrack, TrackerConfig
from croptrack.experiments.trackers import TimedTracker
from croptrack.loop import NO_TRACKS, EmbedsAhead, FrameTracker, HoldsBack, track_stream

BOX = np.array([[10.0, 10.0, 30.0, 40.0, 0.9, 0.0]])


def _row(track_id: int) -> np.ndarray:
    return np.array([[10.0, 10.0, 30.0, 40.0, track_id, 0.9, 0.0, 0.0]])


class Adapter:
    """Another package's tracker behind the two methods only: id 1 on every frame with a box."""

    def __init__(self) -> None:
        self.resets = 0

    def update(
        self, dets: np.ndarray, features: np.ndarray | None = None, frame: np.ndarray | None = None
    ) -> np.ndarray:
        return _row(1) if len(dets) else NO_TRACKS

    def reset(self) -> None:
        self.resets += 1


class Confirming(Adapter):
    """A tracker that confirms id 1 at its second match: the first is a tentative row."""

    window = 2

    def __init__(self) -> None:
        super().__init__()
        self.matches = 0
        self.tentative = NO_TRACKS
        self.told: list[bool] = []  # what each loop told it

    def hold_back(self, on: bool) -> int:
        self.told.append(on)
        return self.window if on else 0

    def update(
        self, dets: np.ndarray, features: np.ndarray | None = None, frame: np.ndarray | None = None
    ) -> np.ndarray:
        self.matches += bool(len(dets))
        confirmed = self.matches >= 2
        self.tentative = _row(1) if len(dets) and not confirmed else NO_TRACKS
        return _row(1) if len(dets) and confirmed else NO_TRACKS

    def reset(self) -> None:
        super().reset()
        self.matches, self.tentative = 0, NO_TRACKS


class Embedding(Adapter):
    """A tracker that says which embedder its update would run: the loop runs it ahead."""

    def __init__(self) -> None:
        super().__init__()
        self.frame_embedder = Widths()
        self.features: list[np.ndarray | None] = []

    def update(
        self, dets: np.ndarray, features: np.ndarray | None = None, frame: np.ndarray | None = None
    ) -> np.ndarray:
        self.features.append(features)
        return super().update(dets, features, frame)


class Widths:
    def embed(self, frame: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return boxes[:, 2:3] - boxes[:, 0:1]


def _dets(n: int) -> list[tuple[int, np.ndarray]]:
    return [(f, BOX) for f in range(1, n + 1)]


def _frames(n: int) -> list[tuple[int, np.ndarray]]:
    return [(f, np.zeros((48, 64, 3), np.uint8)) for f in range(1, n + 1)]


def test_the_protocols_say_what_each_tracker_is() -> None:
    assert isinstance(CropTrack(), HoldsBack) and isinstance(CropTrack(), EmbedsAhead)
    assert isinstance(Confirming(), HoldsBack) and not isinstance(Confirming(), EmbedsAhead)
    assert not isinstance(Adapter(), HoldsBack) and not isinstance(Adapter(), EmbedsAhead)
    tracker: FrameTracker = Adapter()  # the two methods are the whole FrameTracker
    assert tracker.update(BOX).shape == (1, 8)


def test_a_tracker_that_holds_back_gets_its_first_match_backfilled() -> None:
    tracker = Confirming()
    results = list(track_stream(tracker, _dets(4)))
    assert [r.frame for r in results] == [1, 2, 3, 4] and tracker.resets == 1
    assert all(r.tracks[:, 4].tolist() == [1] for r in results)  # frame 1's row kept
    live = list(track_stream(tracker, _dets(4), hold_back=False))
    assert [len(r.tracks) for r in live] == [0, 1, 1, 1]  # as update returns them
    assert tracker.told == [True, False]  # each loop said whether it holds results back


def test_held_results_come_late_and_the_rest_at_the_end() -> None:
    tracker = Confirming()
    stream = track_stream(tracker, _dets(5))
    first = next(stream)
    assert tracker.matches == 3  # frame 1 comes once frame 3 is tracked: 2 frames held back
    assert first.frame == 1 and first.tracks[:, 4].tolist() == [1]
    assert [r.frame for r in stream] == [2, 3, 4, 5]


def test_a_window_of_zero_holds_nothing_back() -> None:
    tracker = Confirming()
    tracker.window = 0  # CropTrack with backfill off
    assert [len(r.tracks) for r in track_stream(tracker, _dets(3))] == [0, 1, 1]


def test_a_tracker_that_does_not_hold_back_gets_results_at_once() -> None:
    tracker = Adapter()
    stream = track_stream(tracker, _dets(3), _frames(3))
    first = next(stream)
    assert first.frame == 1 and first.tracks[:, 4].tolist() == [1] and first.image is not None
    assert [r.frame for r in stream] == [2, 3] and tracker.resets == 1


def test_an_adapter_without_the_attributes_runs_with_read_ahead() -> None:
    results = list(track_stream(Adapter(), _dets(3), _frames(3), read_ahead=True))
    assert [len(r.tracks) for r in results] == [1, 1, 1]


def test_the_read_ahead_thread_runs_the_embedder_a_tracker_names() -> None:
    tracker = Embedding()
    list(track_stream(tracker, _dets(2), _frames(2), read_ahead=True))
    assert [f.tolist() for f in tracker.features] == [[[20.0]], [[20.0]]]
    tracker.features.clear()
    list(track_stream(tracker, _dets(2), _frames(2)))  # without read-ahead: its own update's
    assert tracker.features == [None, None]


def test_croptrack_names_its_embedder_only_with_appearance_on() -> None:
    assert CropTrack(TrackerConfig(), embedder=Widths()).frame_embedder is not None
    off = TrackerConfig.preset("bytetrack")
    assert off.appearance_metric == "none"
    assert CropTrack(off, embedder=Widths()).frame_embedder is None


def test_a_timed_tracker_holds_back_as_the_tracker_it_wraps() -> None:
    assert TimedTracker(Adapter()).hold_back(True) == 0
    assert len(TimedTracker(Adapter()).tentative) == 0
    confirming = Confirming()
    assert TimedTracker(confirming).hold_back(True) == 2 and confirming.told == [True]
    held = list(track_stream(TimedTracker(Confirming()), _dets(3)))
    assert all(r.tracks[:, 4].tolist() == [1] for r in held)
