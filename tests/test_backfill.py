"""Backfill: runs that write files show a confirmed track from its first match; scripted
scenes checked by hand, and the hold-back window checked against the offline rule."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.backfill import Backfill
from croptrack.pipeline import results_rows, track_stream


def cfg(**changes):
    """Motion only, no camera motion: one mechanism at a time."""
    base = {"camera_motion": "none", "appearance_metric": "none"}
    return TrackerConfig(**{**base, **changes})


def box(x, y=100.0, w=50.0, h=50.0):
    return [x, y, x + w, y + h]


def dets(*boxes, score=0.9):
    return np.array([[*b, score, 0.0] for b in boxes], float).reshape(-1, 6)


def row(track_id, x=0.0):
    """One (1, 8) output row of `track_id`."""
    return np.array([[x, 0.0, x + 1, 1.0, track_id, 0.9, 0.0, 0]], float)


NONE = np.empty((0, 8))


def run(tracker, scene, hold_back=True):
    """{frame: sorted ids} of a scene of per-frame detections through the frame loop."""
    stream = track_stream(tracker, enumerate(scene, start=1), hold_back=hold_back)
    return {r.frame: sorted(r.tracks[:, 4].astype(int).tolist()) for r in stream}


# ---------------------------------------------------------------- the hold-back itself
def test_a_tentative_row_is_kept_when_a_later_held_frame_confirms_its_id():
    fill = Backfill(window=2)
    out = list(fill.push(1, "a", NONE, np.concatenate([row(5), row(7)])))
    out += list(fill.push(2, "b", row(5), NONE))  # 5 confirmed a frame later; 7 never
    assert out == []  # frame 1 waits for two more frames
    out += list(fill.push(3, "c", row(5), NONE))
    frame, item, tracks = out[0]
    assert (frame, item, tracks[:, 4].tolist()) == (1, "a", [5.0])
    rest = list(fill.flush())
    assert [(f, i, t[:, 4].tolist()) for f, i, t in rest] == [(2, "b", [5.0]), (3, "c", [5.0])]


def test_backfilled_rows_join_the_frame_in_id_order():
    fill = Backfill(window=1)
    list(fill.push(1, None, np.concatenate([row(2), row(9)]), row(4)))
    ((_, _, tracks),) = fill.push(2, None, np.concatenate([row(2), row(4), row(9)]), NONE)
    assert tracks[:, 4].tolist() == [2.0, 4.0, 9.0]


def test_a_row_confirmed_only_after_the_window_is_dropped():
    fill = Backfill(window=1)
    list(fill.push(1, None, NONE, row(3)))
    ((_, _, first),) = fill.push(2, None, NONE, row(3))  # still unconfirmed a frame later
    ((_, _, second),) = fill.push(3, None, row(3), NONE)
    assert len(first) == 0 and second[:, 4].tolist() == [3.0]


def test_window_zero_passes_frames_through_and_a_negative_one_is_refused():
    fill = Backfill(window=0)
    ((frame, _, tracks),) = fill.push(4, None, row(1), row(2))
    assert frame == 4 and tracks[:, 4].tolist() == [1.0]
    with pytest.raises(ValueError, match="window must be >= 0"):
        Backfill(window=-1)


@pytest.mark.parametrize(
    ("changes", "window"),
    [
        # (min_hits - 1) further matches, each at most (wait + 1) frames after the last:
        ({"min_hits": 2, "unconfirmed_buffer": 2}, 3),  # 30 fps: waits 2 frames
        ({"min_hits": 3, "unconfirmed_buffer": 2}, 6),
        ({"min_hits": 3, "unconfirmed_buffer": 2, "frame_rate": 10.0}, 4),  # waits 1 frame
        ({"min_hits": 3, "unconfirmed_buffer": 0}, 2),  # removed at a miss: every next frame
        ({"min_hits": 1}, 0),  # shown at birth: nothing to hold back
    ],
)
def test_confirm_window_by_hand(changes, window):
    assert TrackerConfig(**changes).confirm_window == window


def test_the_tracker_holds_back_only_with_backfill_or_gaps_on():
    assert CropTrack(cfg(min_hits=2, unconfirmed_buffer=2)).backfill_window == 3
    off = {"gaps.max_frames": 0, "smoothing.lag": 0}
    assert CropTrack(cfg(backfill=False, **off)).backfill_window == 0
    assert CropTrack(cfg(backfill=False, **{"gaps.max_frames": 0})).backfill_window == 3  # lag
    assert CropTrack(cfg(backfill=False, **{"smoothing.lag": 0})).backfill_window == 3  # gaps
    assert not TrackerConfig.preset("croptrack").backfill  # the paper: ByteTrack's rule


# ---------------------------------------------------------------- through the frame loop
def scene_with_a_birth_and_a_flicker():
    """Box 1 from frame 1; box 2 born in frame 3 and kept; a false box in frame 4 only."""
    one, two = box(100), box(300)
    return [
        dets(one),
        dets(one),
        dets(one, two),
        dets(one, two, box(500)),
        dets(one, two),
        dets(one, two),
    ]


def test_a_track_born_after_the_first_frame_is_written_from_its_birth():
    tracker = CropTrack(cfg(min_hits=2, unconfirmed_buffer=2))
    held = run(tracker, scene_with_a_birth_and_a_flicker())
    live = run(tracker, scene_with_a_birth_and_a_flicker(), hold_back=False)
    # update() as it is, while births die short seldom: every track from its birth, the false
    # box's one-frame track (id 3) too.
    assert live == {1: [1], 2: [1], 3: [1, 2], 4: [1, 2, 3], 5: [1, 2], 6: [1, 2]}
    # Written with backfill: from frame 3; the false box's track (id 3) is never confirmed.
    assert held == {1: [1], 2: [1], 3: [1, 2], 4: [1, 2], 5: [1, 2], 6: [1, 2]}


def test_the_window_covers_the_slowest_confirmation():
    # min_hits 3, a new track waits 2 frames at 30 fps: born in frame 2, found again after two
    # missed frames (5), and again (8): confirmed 6 frames after its birth, the whole window.
    one, two = box(100), box(300)
    scene = [dets(one, two) if f in (2, 5, 8, 9) else dets(one) for f in range(1, 10)]
    config = cfg(min_hits=3, unconfirmed_buffer=2)
    assert config.confirm_window == 6
    held = run(CropTrack(config), scene)
    assert held == {1: [1], 2: [1, 2], 3: [1], 4: [1], 5: [1, 2], 6: [1], 7: [1], 8: [1, 2],
                    9: [1, 2]}  # fmt: skip
    live = run(CropTrack(config), scene, hold_back=False)
    # a live loop (update() alone) shows it from its birth (lifecycle.live_min_hits): frame 2,
    # and again when matched (5, 8, 9), as held; ByteTrack's rule (2) from its 2nd match
    assert [f for f, got in live.items() if 2 in got] == [2, 5, 8, 9]
    byte = run(CropTrack(config.replace(**{"lifecycle.live_min_hits": 2})), scene, hold_back=False)
    assert [f for f, got in byte.items() if 2 in got] == [5, 8, 9]
    strict = run(
        CropTrack(config.replace(**{"lifecycle.live_min_hits": 3})), scene, hold_back=False
    )
    assert [f for f, got in strict.items() if 2 in got] == [8, 9]  # from its 3rd match


def test_an_error_in_the_loop_still_gives_the_frames_held_back():
    scene = scene_with_a_birth_and_a_flicker()

    def detections():
        yield from enumerate(scene[:4], start=1)
        raise RuntimeError("detector failed")

    stream = track_stream(CropTrack(cfg(min_hits=2, unconfirmed_buffer=2)), detections())
    got = []
    with pytest.raises(RuntimeError, match="detector failed"):
        for r in stream:
            got.append((r.frame, sorted(r.tracks[:, 4].astype(int).tolist())))
    assert got == [(1, [1]), (2, [1]), (3, [1, 2]), (4, [1, 2])]  # all four frames


def noisy_scene(rng, frames=80):
    """Ten boxes drifting in, one every six frames, each missed one frame in four, plus false
    boxes: tracks confirmed after misses, tracks that never are, tracks that die waiting."""
    start = rng.uniform(0, 900, size=(10, 2))
    out = []
    for f in range(frames):
        centres = start + f * np.array([3.0, 1.0])
        keep = (rng.random(10) > 0.25) & (np.arange(10) * 6 <= f)
        boxes = [box(x, y) for x, y in centres[keep]]
        boxes += [box(*rng.uniform(0, 900, 2)) for _ in range(rng.integers(0, 3))]
        scores = rng.uniform(0.5, 1.0, len(boxes))
        d = dets(*boxes) if boxes else np.empty((0, 6))
        d[:, 4] = scores
        out.append(d)
    return out


@pytest.mark.parametrize(
    "changes",
    [
        {"min_hits": 2, "unconfirmed_buffer": 2},
        {"min_hits": 3, "unconfirmed_buffer": 2},
        {"min_hits": 3, "unconfirmed_buffer": 6, "frame_rate": 10.0},
        {"min_hits": 4, "unconfirmed_buffer": 0},
    ],
)
def test_backfill_writes_every_row_of_every_track_ever_confirmed(changes):
    # The window is long enough: the stream's rows are exactly update()'s rows plus the
    # unconfirmed rows of the ids that update() confirmed at some later frame.
    scene = noisy_scene(np.random.default_rng(3))
    off = {"gaps.max_frames": 0, "smoothing.lag": 0}  # their rows and boxes: test_gaps, _smoothing
    tracker = CropTrack(cfg(**changes, **off))
    tracker.hold_back(True)  # update() by hand, confirming as the held stream below does
    confirmed, tentative = [], []
    for f, d in enumerate(scene, start=1):
        confirmed.append(np.column_stack([np.full(len(out := tracker.update(d)), f), out]))
        tentative.append(np.column_stack([np.full(len(tracker.tentative), f), tracker.tentative]))
    confirmed, tentative = np.concatenate(confirmed), np.concatenate(tentative)
    ever = np.isin(tentative[:, 5], confirmed[:, 5])
    assert ever.sum() >= 10 and (~ever).sum() >= 50  # both kinds happen in this scene
    expected = np.concatenate([confirmed, tentative[ever]])
    expected = expected[np.lexsort((expected[:, 5], expected[:, 0]))]
    got = results_rows(track_stream(tracker, enumerate(scene, start=1)))
    np.testing.assert_array_equal(got[:, :2], expected[:, [0, 5]])  # frame, id
    np.testing.assert_allclose(got[:, 2:4], expected[:, 1:3], atol=0.01)  # box corner
