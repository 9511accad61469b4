"""Crossing repair: two tracks that crossed with their ids swapped get them back in a run that
holds frames back; scripted walkers checked by hand."""

from types import SimpleNamespace

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig, kalman
from croptrack.backfill import Backfill
from croptrack.crossings import (
    CrossingCheck,
    CrossingRepair,
    RefindSplit,
    _boxes,
    _departs,
    _size,
    _swap_ratio,
    _track,
)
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
    """{frame: renamings} the repair makes, fed as a backfill of `window` frames feeds it."""
    out = {}
    for f in frames:
        repair.hold(f, rows(f, swapped_from))
        if f > window:
            first = f - window
            if renamed := repair.judge():
                out[first] = renamed
                for mapping in renamed:  # as the backfill tells every repair
                    repair.relabel(mapping)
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
    assert judged(repair, 4, range(1, 25), swapped_from=11) == {11: [{1: 2, 2: 1}]}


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
    repair = CrossingRepair(5, 0.45, 0.3, exchange=lambda i, j: told.append((i, j)))
    backfill = Backfill(4, repairs=(repair,))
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

    def id_repairs(self):
        return (CrossingRepair(5, 0.45, 0.3, exchange=self.exchange_ids),)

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


def test_the_paper_has_no_repair_and_the_default_both():
    for name in ("croptrack", "bytetrack"):
        assert TrackerConfig.preset(name).crossings is None
        assert TrackerConfig.preset(name).refinds is None
    c, r = TrackerConfig().crossings, TrackerConfig().refinds
    assert (c.threshold, c.overlap, c.before) == (0.45, 0.3, 12)
    assert (r.size, r.scale, r.after) == (0.5, 0.15, 30)
    off = TrackerConfig().replace(**{"crossings.threshold": 0, "refinds.size": 0})
    assert off.crossings is None and off.refinds is None
    assert CropTrack(off).id_repairs() == ()
    crossing, refind = CropTrack(TrackerConfig(frame_rate=10)).id_repairs()
    assert crossing.before == 4 and refind.after == 10  # 12 and 30 frames at 30 fps
    assert refind.forget == 200  # 10 track buffers (60 frames at 30 fps)
    assert CropTrack(TrackerConfig(frame_rate=5)).id_repairs()[0].before == 3  # at least 3


def test_gap_fill_draws_an_exchanged_id_from_its_new_track():
    """After the exchange, id 1's last row is the one id 2 had: a gap of one frame is drawn
    from there (x 200 -> 220: 210), not from id 1's old box (x 0)."""
    fill = GapFill(max_frames=3, min_rate=0.0)
    first = np.array([[0, 0, 10, 10, 1, 0.9, 0, 0], [200, 0, 210, 10, 2, 0.9, 0, 1]], float)
    fill.fills(1, first)
    fill.relabel({1: 2, 2: 1})
    (frame, filled), *_ = fill.fills(3, np.array([[220, 0, 230, 10, 1, 0.9, 0, 0]], float))
    assert frame == 2 and filled[0, :4].tolist() == [210, 0, 220, 10] and filled[0, 4] == 1


def refind_scene(w, h, lost_until=45):
    """{frame: rows}: id 1, 40 x 100, frames 1-10; lost until `lost_until`; then id 1 again,
    w x h, for 8 frames."""
    out = {}
    for f in range(1, lost_until + 9):
        if f <= 10:
            out[f] = np.array([[100.0, 100, 140, 200, 1, 0.9, 0, 0]])
        elif f > lost_until:
            out[f] = np.array([[300.0, 100, 300 + w, 100 + h, 1, 0.9, 0, 0]])
        else:
            out[f] = NONE
    return out


def splits(w, h, lost_until=45):
    """{frame: renamings} of a RefindSplit at 30 fps's defaults over `refind_scene`."""
    scene, given = refind_scene(w, h, lost_until), iter(range(99, 200))
    repair = RefindSplit(after=30, size=0.5, scale=0.15, forget=61, new_id=lambda i: next(given))
    out = {}
    for f, r in scene.items():
        repair.hold(f, r)
        if f > 4:
            if renamed := repair.judge():
                out[f - 4] = renamed
            repair.release(f - 4, scene[f - 4])
    return out


def test_a_track_found_again_at_another_scale_is_another_object():
    """Lost 35 frames, found again 60 x 140: log(60 / 40) + log(140 / 100) = 0.405 + 0.336 =
    0.742 >= 0.5, the smaller 0.336 >= 0.15, both larger: a new id from frame 46."""
    assert splits(60, 140) == {46: [{1: 99}]}


def test_a_track_found_again_cut_on_one_side_or_soon_keeps_its_id():
    assert splits(40, 60) == {}  # only the height changed (a leaf over it): 0 < 0.15
    assert splits(60, 140, lost_until=35) == {}  # lost 25 frames, under 30
    assert splits(42, 104) == {}  # its own size
    assert splits(30, 140) == {}  # one side smaller, one larger


def test_split_id_gives_the_live_track_a_new_id():
    tracker = CropTrack(TrackerConfig(camera_motion="none", appearance_metric="none"))
    dets = np.array([[0, 0, 40, 40, 0.9, 0], [200, 0, 240, 40, 0.9, 0]], float)
    for _ in range(3):
        tracker.update(dets)
    assert tracker.split_id(1) == 3
    out = tracker.update(dets)
    assert sorted(out[:, 4].tolist()) == [2, 3]
    tracker.update(np.array([[400, 0, 440, 40, 0.9, 0]], float))
    assert 4 in tracker.tracks.ids  # the next new track's id follows the split's


def test_backfill_writes_the_found_again_track_under_its_new_id():
    scene = refind_scene(60, 140)
    repair = RefindSplit(after=30, size=0.5, scale=0.15, forget=61, new_id=lambda i: 99)
    backfill = Backfill(4, repairs=(repair,))
    out = {}
    for f, r in scene.items():
        out.update({frame: t for frame, _, t in backfill.push(f, None, r, NONE)})
    out.update({frame: t for frame, _, t in backfill.flush()})
    assert {f: t[:, 4].tolist() for f, t in out.items() if len(t)} == {
        **{f: [1] for f in range(1, 11)},
        **{f: [99] for f in range(46, 54)},  # from frame 46 on (no tracker: each frame it
        # still writes as id 1 is judged found again, and given the new id too)
    }


def live_ids(w, h, lost_until=45, held=False, refinds=True):
    """Ids `update` gives a 40 x 100 box (frames 1-10, centre 120, 150) found again, w x h on the
    same centre, after `lost_until` (8 frames), at 30 fps."""
    config = TrackerConfig(camera_motion="none", appearance_metric="none")
    tracker = CropTrack(config if refinds else config.replace(refinds=None))
    tracker.hold_back(held)
    out = []
    for f in range(1, lost_until + 9):
        if f <= 10:
            dets = np.array([[100.0, 100, 140, 200, 0.9, 0]])
        elif f > lost_until:
            dets = np.array([[120 - w / 2, 150 - h / 2, 120 + w / 2, 150 + h / 2, 0.9, 0]])
        else:
            dets = np.empty((0, 6))
        ids = tracker.update(dets)[:, 4].tolist()
        if f > lost_until:
            out += ids
    return out


def test_your_own_loop_gives_a_track_found_again_at_another_scale_a_new_id():
    """Judged at the match, on one box each side: 40 x 100 before, 50 x 125 after (log 0.223
    each side: 0.446 < 0.5) keeps its id, 52 x 130 (0.262 each: 0.525) is another object from
    its first frame; cut on one side (40 x 70), or found again within a second (25 frames
    lost), it is not."""
    assert live_ids(52, 130, refinds=False) == [1] * 8  # the lost track takes it
    assert live_ids(52, 130) == [2] * 8
    assert live_ids(50, 125) == [1] * 8
    assert live_ids(40, 70) == [1] * 8
    assert live_ids(52, 130, lost_until=35) == [1] * 8
    # a loop that holds results back judges it in the held frames (RefindSplit), not in update
    assert live_ids(52, 130, held=True) == [1] * 8
    # told to hold back with nothing to hold (no backfill, gaps or smoothing): judged in update
    bare = TrackerConfig(camera_motion="none", appearance_metric="none").replace(
        **{"lifecycle.backfill": False}, gaps=None, smoothing=None
    )
    bare_tracker = CropTrack(bare)
    assert bare_tracker.hold_back(True) == 0 and bare_tracker.refind_check is not None
    assert CropTrack(TrackerConfig.preset("croptrack")).refind_check is None


def live_exchange(dets, activated=(True, True)):
    """What your own loop's crossing check makes of the walkers' boxes `dets` at frame 10, the
    association having matched row 0 to id 1 (A) and row 1 to id 2 (B), after frames 1-9."""
    check = CrossingCheck(before=12, threshold=0.45, overlap=0.3)
    for f in range(1, 10):
        check.remember(f, rows(f))
    predicted = np.array([walker_a(10), walker_b(10)])  # each one's filter, on its own line
    tracks = SimpleNamespace(
        ids=np.array([1, 2]),
        activated=np.array(activated),
        mean=np.c_[kalman.xyxy_to_xyah(predicted), np.zeros((2, 4))],
    )
    return check.exchanged(tracks, np.array([0, 1]), np.array([0, 1]), np.asarray(dets), 10)


def test_your_own_loop_gives_two_crossing_tracks_their_own_boxes():
    """At frame 10 the predictions overlap (IoU 2400 / 4000 = 0.6). Matched the other way round
    (A to B's 30 x 80 box at 215, 150; B to A's 40 x 100 at 210, 150), the kept reading costs
    A (5 + 0 + 20) / 3 / 80 + log(40 / 30) + log(100 / 80) = 0.6150 and B 0.5942, the
    exchanged one 0: the two take each other's boxes."""
    box_a, box_b = [*walker_a(10), 0.9, 0], [*walker_b(10), 0.9, 0]
    before = np.concatenate([_boxes(f, rows(f)) for f in range(1, 10)])
    seen = _boxes(10, rows(10))  # A's box, then B's
    line_a, size_a = _track(before[before[:, 1] == 1])
    line_b, size_b = _track(before[before[:, 1] == 2])
    assert _departs(line_a, size_a, seen[1:], _size(seen[1:])) == pytest.approx(0.6150, abs=1e-4)
    assert _departs(line_b, size_b, seen[:1], _size(seen[:1])) == pytest.approx(0.5942, abs=1e-4)
    assert _departs(line_a, size_a, seen[:1], _size(seen[:1])) == pytest.approx(0.0, abs=1e-9)
    assert live_exchange([box_b, box_a]).tolist() == [1, 0]
    # matched as they go (3 px off A's line): the exchange costs more than the match
    shifted = [box_a[0] + 3, box_a[1], box_a[2] + 3, *box_a[3:]]
    assert live_exchange([shifted, box_b]).tolist() == [0, 1]
    assert live_exchange([box_b, box_a], activated=(True, False)).tolist() == [0, 1]
    tracker = CropTrack(TrackerConfig())
    assert tracker.crossing_check is not None and tracker.crossing_check.before == 12
    assert tracker.hold_back(True) > 0 and tracker.crossing_check is None  # held: repaired later
    assert CropTrack(TrackerConfig.preset("croptrack")).crossing_check is None
