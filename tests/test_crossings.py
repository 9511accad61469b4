"""Crossing repair: two tracks that crossed with their ids swapped get them back in a run that
holds frames back; scripted walkers checked by hand."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.backfill import Backfill
from croptrack.crossings import CrossingRepair, _departs, _size, _swap_ratio, _track
from croptrack.gaps import GapFill
from croptrack.loop import track_stream
from croptrack.smoothing import NO_STATES

NONE = np.empty((0, 8))


def walker_a(f):
    """Walks right 10 px a frame, 40 x 100: centre (120 + 10 (f - 1), 150)."""
    x = 100.0 + 10 * (f - 1)
    return [x, 100.0, x + 40, 200.0]


def walker_b(f):
    """Walks left 10 px a frame, 30 x 80: centre (305 - 10 (f - 1), 150); the two centres
    meet between frames 10 and 11."""
    x = 290.0 - 10 * (f - 1)
    return [x, 110.0, x + 30, 190.0]


def rows(f, swapped_from=None):
    """Frame f's rows of both walkers: A is id 1 and B id 2, exchanged from `swapped_from` on
    (what a frame-by-frame association leaves after a crossing it got wrong)."""
    a, b = (2, 1) if swapped_from is not None and f >= swapped_from else (1, 2)
    return np.array([[*walker_a(f), a, 0.9, 0, 0], [*walker_b(f), b, 0.9, 0, 1]], float)


def judged(repair, window, frames, swapped_from=None):
    """{frame: pairs} the repair exchanges, fed as a backfill of `window` frames feeds it."""
    out = {}
    for f in frames:
        repair.hold(f, rows(f, swapped_from))
        if f > window:
            first = f - window
            if pairs := repair.swaps():
                out[first] = pairs
            # as the backfill writes it: swapped until the repair gave the ids back
            repair.release(first, rows(first, None if out else swapped_from))
    return out


def stack(frames, swapped_from=None):
    """(frame, id, cx, cy, w, h) of the walkers' rows over `frames`."""
    r = np.concatenate([rows(f, swapped_from) for f in frames])
    f = np.repeat(np.array(list(frames), float), 2)
    return np.c_[f, r[:, 4], (r[:, 0] + r[:, 2]) / 2, (r[:, 1] + r[:, 3]) / 2, r[:, 2:4] - r[:, :2]]


def test_departure_of_the_other_walker_after_the_crossing_by_hand():
    """A's line through frames 6-10 read against B's rows of frames 11-15: centre x off by
    |20 k - 185| px (k = f - 1: 15, 35, 55, 75, 95; mean 55, over B's height 80: 0.6875), y
    by 0, height by 20 / 80 = 0.25, so the mean over the three is 0.3125; sizes differ by
    log(40 / 30) + log(100 / 80) = 0.5108. Read against A's own rows: 0."""
    before = stack(range(6, 11))
    after = stack(range(11, 16))
    line, size = _track(before[before[:, 1] == 1])
    b_after = after[after[:, 1] == 2]
    a_after = after[after[:, 1] == 1]
    assert _departs(line, size, b_after, _size(b_after)) == pytest.approx(0.3125 + 0.5108, abs=1e-4)
    assert _departs(line, size, a_after, _size(a_after)) == pytest.approx(0.0, abs=1e-9)


def test_swapped_ids_read_far_better_exchanged():
    """Ids exchanged from frame 11: reading them as their own costs 0.8233 for A's line and
    0.7608 for B's (x off by the same 15-95 px, over A's height 100: 0.55; height 0.2; mean
    0.25; plus 0.5108), as each other's nothing: the ratio is 0. Not exchanged, the kept
    reading costs nothing: no ratio, nothing to give back."""
    before, after = stack(range(6, 11), 11), stack(range(11, 16), 11)
    line, size = _track(before[before[:, 1] == 2])  # B's, before the swap
    a_after = after[after[:, 1] == 2]  # A's rows under B's id
    b_after = after[after[:, 1] == 1]
    assert _departs(line, size, a_after, _size(a_after)) == pytest.approx(0.25 + 0.5108, abs=1e-4)
    assert _departs(line, size, b_after, _size(b_after)) == pytest.approx(0.0, abs=1e-9)
    assert _swap_ratio(before, after, 1, 2) == pytest.approx(0.0, abs=1e-9)
    assert _swap_ratio(stack(range(6, 11)), stack(range(11, 16)), 1, 2) is None


def test_a_swap_is_given_back_at_the_frame_it_happened():
    """Held 4 frames: judged when frame 11 is the oldest held (frames 11-15 after it), where
    the swap is clearest (at frame 10 the kept reading still has frame 10 right); once."""
    repair = CrossingRepair(before=5, threshold=0.45, overlap=0.3)
    assert judged(repair, 4, range(1, 25), swapped_from=11) == {11: [(1, 2)]}


def test_walkers_that_keep_their_ids_are_left_alone():
    repair = CrossingRepair(before=5, threshold=0.45, overlap=0.3)
    assert judged(repair, 4, range(1, 25)) == {}


def test_no_judgement_without_three_rows_each_side():
    """A swap at frame 3: two rows before it, too few for a line; left as it is."""
    repair = CrossingRepair(before=5, threshold=0.45, overlap=0.0)
    assert judged(repair, 4, range(1, 12), swapped_from=3) == {}
    with pytest.raises(ValueError, match="before must be >= 3"):
        CrossingRepair(before=2, threshold=0.45, overlap=0.3)


def test_backfill_gives_the_ids_back_in_every_held_frame_and_tells_the_tracker():
    told = []
    repair = CrossingRepair(5, 0.45, 0.3, relabel=lambda i, j: told.append((i, j)))
    backfill = Backfill(4, crossings=repair)
    out = {}
    for f in range(1, 20):
        for frame, _, tracks in backfill.push(f, None, rows(f, swapped_from=11), NONE):
            out[frame] = tracks
    for frame, _, tracks in backfill.flush():
        out[frame] = tracks
    assert told == [(1, 2)]
    # the tracker was not told to go on exchanged here (no tracker): from frame 16 its rows
    # come swapped again; frames 11-15, held when the repair judged, are A's as id 1
    for f in range(1, 16):
        a = out[f][out[f][:, 4] == 1][0]
        assert a[:4].tolist() == walker_a(f), f


class ScriptedTracker:
    """Writes the walkers as `rows` does, exchanged from frame 11 (its crossing gone wrong),
    and exchanged back from when the loop's repair tells it (`exchange_ids`)."""

    def __init__(self):
        self.frame, self.exchanged = 0, False

    def update(self, dets, features=None, frame=None):  # noqa: ARG002
        self.frame += 1
        out = rows(self.frame, swapped_from=11)
        if self.exchanged:
            out[:, 4] = 3 - out[:, 4]
        return out

    def reset(self):
        self.frame, self.exchanged = 0, False

    def hold_back(self, on):
        return 4 if on else 0

    @property
    def tentative(self):
        return NONE

    def gap_fill(self):
        return None

    def smoother(self):
        return None

    def crossing_repair(self):
        return CrossingRepair(5, 0.45, 0.3, relabel=self.exchange_ids)

    def exchange_ids(self, i, j):
        assert (i, j) == (1, 2)
        self.exchanged = not self.exchanged

    @property
    def filter_states(self):
        return NO_STATES


def test_the_frame_loop_repairs_a_crossing_through_the_tracker():
    """track_stream with a tracker that holds back: every frame of A is id 1, of B id 2."""
    scene = [(f, np.empty((0, 6))) for f in range(1, 30)]
    for r in track_stream(ScriptedTracker(), scene):
        by_id = {int(t[4]): t[:4].tolist() for t in r.tracks}
        assert by_id == {1: walker_a(r.frame), 2: walker_b(r.frame)}, r.frame


def test_exchange_ids_swaps_two_live_tracks():
    tracker = CropTrack(TrackerConfig(camera_motion="none", appearance_metric="none"))
    dets = np.array([[0, 0, 40, 40, 0.9, 0], [200, 0, 240, 40, 0.9, 0]], float)
    for _ in range(3):
        out = tracker.update(dets)
    assert out[:, 4].tolist() == [1, 2]
    tracker.exchange_ids(1, 2)
    out = tracker.update(dets)
    assert out[out[:, 7].argsort(), 4].tolist() == [2, 1]


def test_the_paper_has_no_repair_and_the_default_one():
    assert TrackerConfig.preset("croptrack").crossings is None
    assert TrackerConfig.preset("bytetrack").crossings is None
    c = TrackerConfig().crossings
    assert (c.threshold, c.overlap, c.before) == (0.45, 0.3, 12)
    assert TrackerConfig().replace(**{"crossings.threshold": 0}).crossings is None
    assert (
        CropTrack(TrackerConfig().replace(**{"crossings.threshold": 0})).crossing_repair() is None
    )
    at_10 = CropTrack(TrackerConfig(frame_rate=10)).crossing_repair()
    assert at_10.before == 4  # 12 frames at 30 fps
    assert CropTrack(TrackerConfig(frame_rate=5)).crossing_repair().before == 3  # at least 3


def test_gap_fill_draws_an_exchanged_id_from_its_new_track():
    """After the exchange, id 1's last row is the one id 2 had: a gap of one frame is drawn
    from there (x 200 -> 220: 210), not from id 1's old box (x 0)."""
    fill = GapFill(max_frames=3, min_rate=0.0)
    first = np.array([[0, 0, 10, 10, 1, 0.9, 0, 0], [200, 0, 210, 10, 2, 0.9, 0, 1]], float)
    fill.fills(1, first)
    fill.exchange(1, 2)
    (frame, filled), *_ = fill.fills(3, np.array([[220, 0, 230, 10, 1, 0.9, 0, 0]], float))
    assert frame == 2 and filled[0, :4].tolist() == [210, 0, 220, 10] and filled[0, 4] == 1
