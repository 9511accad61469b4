"""The counting stage on hand-built tracklets: merges one object's tracklets, keeps neighbours
apart, drops tracks whose evidence says false."""

from __future__ import annotations

import numpy as np
import pytest

from croptrack.counting import CountingConfig, count_objects, link_tracklets
from croptrack.counting.tracklets import camera_path
from croptrack.errors import ConfigError
from croptrack.io.mot import find_duplicate_ids

PAN = 10.0  # px per frame: the camera pans, the scene moves right in the image


def _track(tid: int, frames: range, x0: float, side: float = 40.0, score: float = 0.9) -> list:
    """Rows of an object static in the scene at image x0 in frame 1 (centre y 300)."""
    return [
        [t, tid, x0 + PAN * (t - 1) - side / 2, 300 - side / 2, side, side, score, -1, -1, -1]
        for t in frames
    ]


def _scene(*tracks: list) -> np.ndarray:
    """Three neighbours seen throughout (they give the camera path and the layout), plus tracks."""
    rows = [
        r for k, x in enumerate((100.0, 300.0, 500.0)) for r in _track(10 + k, range(1, 101), x)
    ]
    return np.array(rows + [r for t in tracks for r in t], dtype=np.float64)


def test_camera_path_is_the_median_step_of_the_tracks() -> None:
    path = camera_path(_scene())
    assert path[60] - path[20] == pytest.approx([400.0, 0.0])  # 40 frames of 10 px


def test_one_fruit_hidden_40_frames_under_a_panning_camera_is_one_object() -> None:
    # fruit at x 200 (between two neighbours): frames 1-30, hidden 31-70, found again as id 2
    rows = _scene(_track(1, range(1, 31), 200.0), _track(2, range(71, 101), 200.0))
    assert link_tracklets(rows, frame_rate=30) == {2.0: 1.0}
    out = count_objects(rows, frame_rate=30)
    assert sorted(np.unique(out[:, 1])) == [1, 10, 11, 12]
    assert len(out) == len(rows)  # every row kept, id 2's rows now id 1
    assert (out[out[:, 0] > 70][:, 1] != 2).all()


def test_a_neighbour_at_the_same_compensated_position_with_another_size_stays_apart() -> None:
    rows = _scene(_track(1, range(1, 31), 200.0), _track(2, range(71, 101), 200.0, side=80.0))
    assert link_tracklets(rows, frame_rate=30) == {}
    assert len(np.unique(count_objects(rows, frame_rate=30)[:, 1])) == 5


def test_a_gap_longer_than_max_gap_is_not_bridged() -> None:
    rows = _scene(_track(1, range(1, 31), 200.0), _track(2, range(71, 101), 200.0))
    # last seen in frame 30, seen again in frame 71: 41 frames on
    assert link_tracklets(rows, frame_rate=10, config=CountingConfig(max_gap=4.1)) == {2.0: 1.0}
    assert link_tracklets(rows, frame_rate=10, config=CountingConfig(max_gap=4.0)) == {}


def test_two_measured_tracklets_that_pass_each_gate_but_not_all_at_once_stay_apart() -> None:
    # id 1: side 40, frames 1-30; id 2 starts 21 frames later (21 / 60 of max_gap), 1.4 times its
    # size (log 1.4 / log 1.5 = 0.830 of the size gate) and dx px right of it, against a
    # position gate of sqrt(40 * 56) * (0.6 + 0.015 * 21) = 43.31 px
    def rows(dx: float, last: int) -> np.ndarray:
        return _scene(_track(1, range(1, 31), 200.0), _track(2, range(51, last), 200.0 + dx, 56.0))

    # dx 35: 0.808^2 + 0.830^2 + 0.35 = 1.692, under measured_cost 1.7: one object
    assert link_tracklets(rows(35.0, 81), frame_rate=30) == {2.0: 1.0}
    # dx 38: 0.877^2 + 0.830^2 + 0.35 = 1.809, within each gate (0.877, 0.830) but over 1.7
    assert link_tracklets(rows(38.0, 81), frame_rate=30) == {}
    assert link_tracklets(
        rows(38.0, 81), frame_rate=30, config=CountingConfig(measured_cost=1.81)
    ) == {2.0: 1.0}
    # the bound is for tracklets measured on 3 rows or more: id 2 seen in 2 frames is linked
    assert link_tracklets(rows(38.0, 53), frame_rate=30) == {2.0: 1.0}
    assert link_tracklets(rows(38.0, 54), frame_rate=30) == {}
    # 3, the most a link within the gates costs: no bound
    assert link_tracklets(
        rows(38.0, 81), frame_rate=30, config=CountingConfig(measured_cost=3)
    ) == {2.0: 1.0}


def test_a_fruit_found_again_off_its_layout_is_another_fruit() -> None:
    # id 2 starts 60 px (1.5 box sides) right of where fruit 1 would be: outside the gate
    rows = _scene(_track(1, range(1, 31), 200.0), _track(2, range(71, 101), 260.0))
    assert link_tracklets(rows, frame_rate=30) == {}


def test_evidence_not_length_alone_decides_what_counts() -> None:
    rows = _scene(
        _track(1, range(40, 43), 200.0, score=0.9),  # 3 frames, strong and steady: counts
        _track(2, range(40, 42), 400.0, score=0.3),  # 2 weak frames: false
        _track(3, range(1, 21), 600.0, score=0.2),  # 20 frames of score 0.2: false
    )
    ids = np.unique(count_objects(rows, frame_rate=30)[:, 1])
    assert ids.tolist() == [1, 10, 11, 12]
    jumpy = _track(4, range(40, 43), 200.0, score=0.9)
    jumpy[1][2] += 80.0  # 2 box sides off the steady path in the middle frame
    # its velocity against the camera changes by 160 px = 4 box sides a frame: not a fruit
    assert np.unique(count_objects(_scene(jumpy), frame_rate=30)[:, 1]).tolist() == [10, 11, 12]


def test_rows_drawn_across_a_miss_weigh_nothing_and_follow_their_tracks_object() -> None:
    # fruit 1 hidden 31-70 and found again as id 2 (one object); id 3, two weak frames (false).
    # Each has rows drawn across a miss: 1 at frames 10-11, 2 at 80, 3 at 41.
    one, two = _track(1, range(1, 31), 200.0), _track(2, range(71, 101), 200.0)
    three = _track(3, range(40, 43), 400.0, score=0.3)
    rows = _scene(one, two, three)
    drawn = np.isin(rows[:, 1], [1, 2, 3]) & np.isin(rows[:, 0], [10, 11, 80, 41])
    out = count_objects(rows, frame_rate=30, drawn=drawn)
    assert sorted(np.unique(out[:, 1])) == [1, 10, 11, 12]
    assert len(out) == len(rows) - 3  # id 3's three rows gone, its drawn one too
    assert out[(out[:, 0] == 80) & (out[:, 1] == 1)].shape == (1, 10)  # 2's drawn row, now 1's
    # drawn rows are not evidence: 20 drawn frames do not make a 2-frame track of middling
    # scores (0.45: under strong_score 0.55, over min_score 0.3) long
    longer = _track(3, range(40, 62), 400.0, score=0.45)
    rows = _scene(longer)
    drawn = (rows[:, 1] == 3) & (rows[:, 0] > 41)
    assert np.unique(count_objects(rows, frame_rate=30, drawn=drawn)[:, 1]).tolist() == [10, 11, 12]
    assert np.unique(count_objects(rows, frame_rate=30)[:, 1]).tolist() == [3, 10, 11, 12]


def test_empty_rows_and_bad_thresholds() -> None:
    assert count_objects(np.empty((0, 10)), frame_rate=30).shape == (0, 10)
    with pytest.raises(
        ConfigError, match="counting.size_ratio must be a number > 1 and <= 100, got 1"
    ):
        CountingConfig(size_ratio=1)
    with pytest.raises(ConfigError, match="counting.min_score must be a number >= 0 and <= 1"):
        CountingConfig(min_score=1.5)
    with pytest.raises(ConfigError, match="counting.min_frames must be whole, got 2.5"):
        CountingConfig(min_frames=2.5)
    with pytest.raises(
        ConfigError, match="counting.relink_after must be a number >= 0 and <= 100000, got -1"
    ):
        CountingConfig(relink_after=-1)
    with pytest.raises(ConfigError, match="counting.relink_after must be whole, got 1.5"):
        CountingConfig(relink_after=1.5)
    with pytest.raises(
        ConfigError, match="counting.look_veto must be a number > 0 and <= 1000, got 0"
    ):
        CountingConfig(look_veto=0)
    with pytest.raises(ConfigError, match="counting.look_weight must be a number >= 0"):
        CountingConfig(look_weight=-1.0)
    with pytest.raises(
        ConfigError, match="counting.measured_cost must be a number > 0 and <= 3, got 3.5"
    ):
        CountingConfig(measured_cost=3.5)
    with pytest.raises(
        ConfigError, match="counting.unmeasured_gate must be a number >= 0 and <= 1, got 1.5"
    ):
        CountingConfig(unmeasured_gate=1.5)
    # a number far past a field's bound (or not finite) is refused, not overflowed later
    with pytest.raises(ConfigError, match="counting.relink_after must be a number >= 0 and <= "):
        CountingConfig(relink_after=10**30)
    with pytest.raises(ConfigError, match="counting.min_frames .* got <int too long to show>"):
        CountingConfig(min_frames=10**5000)
    with pytest.raises(ConfigError, match="counting.max_gap must be a number > 0 and <= 3600"):
        CountingConfig(max_gap=float("inf"))
    with pytest.raises(ConfigError, match="counting.alone must be a number .* got nan"):
        CountingConfig(alone=float("nan"))
    with pytest.raises(ConfigError, match="frame_rate must be > 0"):
        count_objects(np.empty((0, 10)), frame_rate=0)


def _moving(tid: int, frames: range, x0: float, speed: float, y: float) -> list:
    """A 40 px box whose centre is at (x0, y) in frame 1 and moves `speed` px a frame."""
    return [[t, tid, x0 + speed * (t - 1) - 20, y - 20, 40, 40, 0.9, -1, -1, -1] for t in frames]


def test_parallax_the_layout_of_near_neighbours_tells_the_fruit_from_a_far_one() -> None:
    # a near row moves 12 px a frame, a far row 8: the median step (the camera) is 8 to 10
    near = [_moving(20 + k, range(1, 101), x, 12.0, 300.0) for k, x in enumerate((0.0, 400.0))]
    far = [_moving(30 + k, range(1, 101), x, 8.0, 100.0) for k, x in enumerate((100.0, 300.0))]
    far.append(_moving(32, range(1, 101), 500.0, 8.0, 100.0))
    fruit = _moving(1, range(1, 31), 200.0, 12.0, 300.0)  # near, hidden in frames 31-70
    again = _moving(2, range(71, 101), 200.0, 12.0, 300.0)
    # another fruit of its size starts where the camera's path alone puts the hidden one after
    # 41 frames (548 + 41 * 8 = 876 px), 4 box sides behind where it is (1040 px)
    decoy = _moving(3, range(71, 101), 36.0, 12.0, 300.0)
    rows = np.array([r for t in (*near, *far, fruit, again, decoy) for r in t], dtype=np.float64)
    assert camera_path(rows)[71, 0] - camera_path(rows)[30, 0] == pytest.approx(41 * 8)
    # the near neighbours kept their offsets to the fruit, not to the decoy
    assert link_tracklets(rows, frame_rate=30) == {2.0: 1.0}


def test_detections_the_tracker_never_confirmed_count_on_their_evidence() -> None:
    rows = _scene()
    dets = np.array(
        _track(-1, range(50, 53), 200.0, score=0.9)  # 3 strong frames in a steady place: counts
        + _track(-1, range(60, 61), 400.0, score=0.95)  # one frame alone: no evidence
        + _track(-1, range(70, 73), 600.0, score=0.4)  # 3 weak frames: false
        + _track(-1, range(1, 4), 300.0, score=0.9)  # on neighbour 11: its own detections
    )
    out = count_objects(rows, frame_rate=30, detections=dets)
    assert np.unique(out[:, 1]).tolist() == [10, 11, 12, 13]
    assert out[out[:, 1] == 13][:, 0].tolist() == [50, 51, 52]
    assert len(out) == len(rows) + 3


def test_false_boxes_seconds_apart_chain_up_but_add_no_length() -> None:
    # a weak one-frame track on a leaf (frame 10), then one weak detection of it every 30
    # frames: the stage links them (max_gap 2 s), five rows in all, but the tracker held one,
    # so the length rule (5 frames) does not apply and a mean score of 0.45 is not strong
    rows = _scene(_track(3, range(10, 11), 200.0, score=0.45))
    rows = np.vstack([rows, np.array(_track(10, range(101, 131), 100.0))])  # the path goes on
    leaf = [r for t in (40, 70, 100, 130) for r in _track(-1, range(t, t + 1), 200.0, score=0.45)]
    out = count_objects(rows, frame_rate=30, detections=np.array(leaf))
    assert np.unique(out[:, 1]).tolist() == [10, 11, 12]


def test_detections_bridge_a_gap_no_longer_than_an_object_may_hide() -> None:
    # fruit 1 tracked in frames 1-20, id 2 at its place from frame 140: lone detections there
    # every 30 frames link each step within max_gap (2 s, 60 frames), but the tracker saw the
    # object nowhere for 119 frames: another object. With one detection between frames 20
    # and 75 (54 frames unseen by the tracker) the two are one, that detection its box there
    # (a clean detector's: no lone box).
    rows = _scene(_track(1, range(1, 21), 200.0))
    rows = np.vstack([rows, np.array(_track(10, range(101, 171), 100.0))])  # the path goes on
    far = np.vstack([rows, np.array(_track(2, range(140, 171), 200.0))])
    steps = [r for t in (50, 80, 110) for r in _track(-1, range(t, t + 1), 200.0)]
    out = count_objects(far, frame_rate=30, detections=np.array(steps))
    assert np.unique(out[np.isin(out[:, 0], range(140, 171)), 1]).tolist() == [2, 10]
    near = np.vstack([rows, np.array(_track(2, range(75, 101), 200.0))])
    step = np.array(_track(-1, range(48, 49), 200.0))
    out = count_objects(near, frame_rate=30, detections=step)
    assert 2 not in out[:, 1] and (out[:, 1] == 1).sum() == 20 + 1 + 26
    assert out[(out[:, 1] == 1) & (out[:, 0] == 48), 2:6].tolist() == step[:, 2:6].tolist()


def test_a_detection_that_joins_a_track_links_it_and_with_a_clean_detector_is_its_box() -> None:
    # fruit 1 frames 1-30 and, as id 2, frames 46-100; detections only in frames 36-40 (the
    # tracker coasted) bridge the gap. One object. The detector is clean (no lone box): the
    # detections are the fruit's boxes in frames 36-40, written as detected
    rows = _scene(_track(1, range(1, 31), 200.0), _track(2, range(46, 101), 200.0))
    dets = np.array(_track(-1, range(36, 41), 200.0))
    out = count_objects(rows, frame_rate=30, detections=dets)
    fruit = out[out[:, 1] == 1]
    assert np.unique(out[:, 1]).tolist() == [1, 10, 11, 12]
    assert len(fruit) == 30 + 5 + 55 and not np.isin(fruit[:, 0], range(31, 36)).any()
    np.testing.assert_allclose(fruit[np.isin(fruit[:, 0], range(36, 41)), 2:7], dets[:, 2:7])
    # 3 lone boxes far from everything and from each other (the camera's pan taken out), each
    # in one frame (3 > 0.3 a tracked object, too few to judge by their scores): a noisy
    # detector, whose joined detections are mostly false boxes beside an object; the track's
    # own rows are its boxes, no others
    lone = [[f, -1, x, 900, 40, 40, 0.2, -1, -1, -1] for f, x in ((60, 100), (70, 700), (80, 1300))]
    out = count_objects(rows, frame_rate=30, detections=np.vstack([dets, lone]))
    fruit = out[out[:, 1] == 1]
    assert np.unique(out[:, 1]).tolist() == [1, 10, 11, 12]
    assert len(fruit) == 30 + 55 and not np.isin(fruit[:, 0], range(31, 46)).any()


def test_a_run_that_begins_beside_a_tracks_last_box_continues_that_track() -> None:
    # fruit 1 is tracked in frames 1-40. Its own detections in frames 40-42 lie 15 px right of
    # and below the track's boxes (IoU 0.24: not the track's; 0.53 box sides from its last
    # box), a run of 3 that shares frame 40 with the track, so it cannot follow it. Its first
    # box left aside, the rest continues the track: one object, one row a frame
    rows = _scene(_track(1, range(1, 41), 200.0))
    run = np.array(_track(-1, range(40, 43), 200.0))
    run[:, 2:4] += 15.0
    out = count_objects(rows, frame_rate=30, detections=run)
    fruit = out[out[:, 1] == 1]
    assert np.unique(out[:, 1]).tolist() == [1, 10, 11, 12]
    assert fruit[:, 0].tolist() == list(range(1, 43))
    np.testing.assert_allclose(fruit[fruit[:, 0] >= 41, 2:7], run[1:, 2:7])
    # the same run moving 30 px a frame through the scene: from frame 41 on it is 1.9 gates
    # from where the track's end puts it, another object, and it keeps its first box
    run[:, 2] += 30.0 * np.arange(3)
    out = count_objects(rows, frame_rate=30, detections=run)
    assert np.unique(out[:, 1]).tolist() == [1, 10, 11, 12, 13]
    assert out[out[:, 1] == 13][:, 0].tolist() == [40, 41, 42]
    assert out[out[:, 1] == 1][:, 0].tolist() == list(range(1, 41))


def test_two_detections_of_an_untracked_near_fruit_are_one_object_despite_parallax() -> None:
    # a near fruit moves 16 px a frame more than the camera's 10 (side 20: 0.8 box sides),
    # seen in frames 50 and 51 only, score 0.9: one object of two rows
    dets = np.array(
        [
            [50, -1, 640.0, 290.0, 20, 20, 0.9, -1, -1, -1],
            [51, -1, 666.0, 290.0, 20, 20, 0.9, -1, -1, -1],
        ]
    )
    out = count_objects(_scene(), frame_rate=10, detections=dets)
    new = out[out[:, 1] == 13]
    assert np.unique(out[:, 1]).tolist() == [10, 11, 12, 13] and new[:, 0].tolist() == [50, 51]


def test_the_stage_reads_a_frames_strongest_detections_up_to_max_per_frame():
    # two untracked objects seen in frames 50-52, scores 0.9 and 0.8: both count; read one
    # detection a frame (the tracker's own bound, lowered) and only the 0.9 one does
    dets = np.array(
        _track(-1, range(50, 53), 200.0, score=0.9) + _track(-1, range(50, 53), 400.0, score=0.8)
    )
    assert len(np.unique(count_objects(_scene(), frame_rate=30, detections=dets)[:, 1])) == 5
    one = CountingConfig(max_per_frame=1)
    out = count_objects(_scene(), frame_rate=30, detections=dets, config=one)
    assert (
        np.unique(out[:, 1]).tolist() == [10, 11, 12, 13] and (out[out[:, 1] == 13, 6] == 0.9).all()
    )
    with pytest.raises(ConfigError, match="max_per_frame"):
        CountingConfig(max_per_frame=0)


def test_an_object_that_comes_into_view_in_the_last_frame_counts_from_its_one_detection():
    # the scene's tracks end at frame 100. An untracked strong detection there had no second
    # frame to show itself in: it counts (last_frame 100, or the files' last frame by
    # default). The same detection a frame earlier, a weak one, or a video that goes on to
    # frame 120 (the object had frames to be seen again): it does not.
    def new_ids(dets: list, **kw: int) -> list:
        out = count_objects(_scene(), frame_rate=30, detections=np.array(dets), **kw)
        return sorted(set(np.unique(out[:, 1]).tolist()) - {10, 11, 12})

    assert new_ids(_track(-1, range(100, 101), 200.0, score=0.9)) == [13]
    assert new_ids(_track(-1, range(100, 101), 200.0, score=0.9), last_frame=100) == [13]
    assert new_ids(_track(-1, range(99, 100), 200.0, score=0.9)) == []
    assert new_ids(_track(-1, range(100, 101), 200.0, score=0.6)) == []  # below new_score 0.7
    assert new_ids(_track(-1, range(100, 101), 200.0, score=0.9), last_frame=120) == []
    # last_frame never falls before the files' rows: a short one is the files' last frame
    assert new_ids(_track(-1, range(100, 101), 200.0, score=0.9), last_frame=50) == [13]


def test_with_a_clean_detector_a_one_frame_detection_alone_in_its_place_counts():
    # six tracked objects 200 px (5 box sides) apart at y 300 (the scene's three and three
    # more). A strong detection in frame 50 alone at y 700 (10 box sides below them) is an
    # object seen once; one at y 420 (3 sides below neighbour 11) could be a tracked object's
    # edge. One such detection for six tracked objects: a clean detector (0.3 or fewer each)
    more = [_track(k, range(1, 101), x) for k, x in ((1, 700.0), (2, 900.0), (3, 1100.0))]

    def new_ids(dets: list, **kw: object) -> list:
        out = count_objects(_scene(*more), frame_rate=30, detections=np.array(dets), **kw)
        return sorted(set(np.unique(out[:, 1]).tolist()) - {1, 2, 3, 10, 11, 12})

    def once(x0: float, y: float, frame: int = 50, score: float = 0.9) -> list:
        row = _track(-1, range(frame, frame + 1), x0, score=score)[0]
        row[3] = y - 20
        return [row]

    assert new_ids(once(200.0, 700.0)) == [13]
    assert new_ids(once(300.0, 420.0)) == []  # near neighbour 11 (x0 300)
    assert new_ids(once(200.0, 700.0, score=0.6)) == []  # below new_score
    assert new_ids(once(200.0, 700.0), config=CountingConfig(alone=12.0)) == []
    # a noisy detector: more one-frame detections than 0.3 per tracked object (here 2 for 6),
    # so one alone is no evidence of an object
    noisy = once(200.0, 700.0) + once(900.0, 1500.0, frame=20)
    assert new_ids(noisy) == []
    assert len(new_ids(noisy, config=CountingConfig(clean_singles=1.0))) == 2
    with pytest.raises(ConfigError, match="clean_singles"):
        CountingConfig(clean_singles=-1.0)


def test_a_one_frame_detection_is_judged_against_the_tracked_rows_near_it_in_time():
    # object 4 is tracked in frames 1-30 at y 700 (box side 40). A strong detection 3 box
    # sides beside its place (too far to continue it) 1 s after it was last seen is alone:
    # no tracked row within 0.2 s (6 frames) is within 6 box sides. 0.1 s after, it could be
    # object 4's own stray box; with `alone_within` 2 s, so could the first
    gone = _track(4, range(1, 31), 200.0)
    for row in gone:
        row[3] += 400.0
    scene = _scene(*[_track(k, range(1, 101), x) for k, x in ((1, 700.0), (2, 900.0))], gone)

    def new_ids(frame: int, **kw: object) -> list:
        det = _track(-1, range(frame, frame + 1), 320.0)
        det[0][3] += 400.0
        out = count_objects(scene, frame_rate=30, detections=np.array(det), **kw)
        return sorted(set(np.unique(out[:, 1]).tolist()) - {1, 2, 4, 10, 11, 12})

    assert new_ids(60) == [13]
    assert new_ids(33) == []
    assert new_ids(60, config=CountingConfig(alone_within=2.0)) == []
    with pytest.raises(ConfigError, match="counting.alone_within must be a number > 0"):
        CountingConfig(alone_within=0.0)


def test_with_a_noisy_detector_a_track_that_scores_as_its_false_boxes_is_not_counted():
    # 12 objects tracked 100 frames at score 0.9, and 40 lone detections at score 0.4 (more
    # than 0.3 per object: a noisy detector, whose false boxes score 0.4). An 8-frame track
    # at 0.4 passes the length rule but scores as the false boxes: not counted; one at 0.85
    # counts, and so does the 0.4 one where the video gives too few lone boxes to learn from
    objects = [_track(k, range(1, 101), 100.0 + 150 * k) for k in range(20, 29)]
    leaf = _track(1, range(30, 38), 130.0, score=0.4)
    fruit = _track(2, range(60, 68), 700.0, score=0.85)
    rows = _scene(*objects, leaf, fruit)
    rows[rows[:, 1] == 1, 3] = 600.0  # the leaf and the fruit below the row of objects
    rows[rows[:, 1] == 2, 3] = 600.0
    lone = [_track(-1, range(f, f + 1), 40.0 * (f % 20), score=0.4)[0] for f in range(1, 81, 2)]
    for row in lone:
        row[3] = 900.0 + 3 * row[0]  # each alone, away from every track and each other
    ids = set(np.unique(count_objects(rows, frame_rate=30, detections=np.array(lone))[:, 1]))
    assert 2 in ids and 1 not in ids and {10, 11, 12, 20, 28} <= ids
    few = np.array(lone[:9])  # 9: below the 10 needed to learn how false boxes score
    assert {1, 2} <= set(np.unique(count_objects(rows, frame_rate=30, detections=few)[:, 1]))


def test_with_a_noisy_detector_a_lone_box_counts_where_its_score_says_object_plainly():
    # 12 objects tracked 100 frames at score 0.9 and 40 lone detections at 0.4, each alone: a
    # noisy detector whose false boxes score 0.4. One more lone box, alone at y 1500 in frame
    # 50: at 0.9 its score is likelier an object's by 3.23 nats (bin 18: 1200 of 1200 object
    # rows against 1 of 41 lone ones, each histogram smoothed) and it counts; at 0.4 it is one
    # of the false boxes; at 0.9 beside a tracked object it could be that object's; and with
    # `lone_evidence` above what its score says it does not count
    rows = _scene(*[_track(k, range(1, 101), 100.0 + 150 * k) for k in range(20, 29)])
    lone = [_track(-1, range(f, f + 1), 40.0 * (f % 20), score=0.4)[0] for f in range(1, 81, 2)]
    for row in lone:
        row[3] = 900.0 + 3 * row[0]

    def new_ids(x0: float, y: float, score: float, **kw: object) -> list:
        seen = _track(-1, range(50, 51), x0, score=score)
        seen[0][3] = y - 20
        dets = np.array(lone + seen)
        out = count_objects(rows, frame_rate=30, detections=dets, **kw)
        return sorted(set(np.unique(out[:, 1]).tolist()) - {10, 11, 12, *range(20, 29)})

    assert len(new_ids(1800.0, 1500.0, 0.9)) == 1
    assert new_ids(1800.0, 1500.0, 0.4) == []
    assert new_ids(300.0, 360.0, 0.9) == []  # 1.5 box sides below neighbour 11
    assert len(new_ids(1800.0, 1500.0, 0.9, config=CountingConfig(lone_evidence=3.2))) == 1
    assert new_ids(1800.0, 1500.0, 0.9, config=CountingConfig(lone_evidence=3.3)) == []


def test_with_a_noisy_detector_a_track_shorter_than_the_trackers_confirmation_is_a_lone_box():
    # your own loop shows a track from its first match: a noisy detector's 40 false boxes (at
    # 0.6, below every object's 0.9) come as 40 one-row tracks of the tracker. Judged on the
    # tracks it confirmed (3 matches, `confirmed`), the detector is noisy and they are its lone
    # boxes, which score as false: 12 objects. Taken as the tracker's objects (`confirmed` 1),
    # each is a short track with a strong score: 52. Where they score 0.9, as the objects do,
    # the detector is clean and each, alone in its place, is an object glimpsed: 52 either way.
    def counted(score: float, **kw: int) -> int:
        rows = _scene(*[_track(k, range(1, 101), 100.0 + 150 * k) for k in range(20, 29)])
        false = [_track(100 + f, range(f, f + 1), 40.0 * (f % 20), score=score)[0]
                 for f in range(1, 81, 2)]  # fmt: skip
        for row in false:
            row[3] = 900.0 + 3 * row[0]  # each alone, away from every track and each other
        rows = np.vstack([rows, false])
        out = count_objects(rows, frame_rate=30, config=CountingConfig(**kw))
        return len(np.unique(out[:, 1]))

    assert counted(0.6) == 12
    assert counted(0.6, confirmed=1) == 52
    assert counted(0.9) == 52
    assert counted(0.9, confirmed=1) == 52


def test_few_lone_boxes_that_score_low_still_make_the_detector_noisy() -> None:
    # 40 objects tracked 100 frames at score 0.9 and 10 lone detections: 0.25 per tracked
    # object, few enough for a clean detector (clean_singles 0.3). Scoring 0.4, all of them
    # below the objects' 5 % quantile (0.9), they are false boxes (low_singles 0.25), so the
    # detector is noisy: an 8-frame track at 0.4 scores as they do and does not count, and no
    # lone box counts as an object seen once. Scoring 0.9, as the objects do, they are
    # objects glimpsed once: the detector is clean, the 8-frame track counts by its length and
    # each lone box, alone in its place, is an object.
    objects = [_track(k, range(1, 101), 100.0 + 150 * (k % 10)) for k in range(20, 60)]
    rows = _scene(*objects, _track(1, range(30, 38), 130.0, score=0.4))
    for k in range(20, 60):
        rows[rows[:, 1] == k, 3] = 400.0 + 100 * ((k - 20) // 10)  # four rows of ten
    rows[rows[:, 1] == 1, 3] = 900.0  # the 8-frame track below them

    def lone(score: float) -> np.ndarray:
        out = np.array([_track(-1, range(f, f + 1), 0.0, score=score)[0] for f in range(5, 95, 9)])
        out[:, 2] = 40.0 * np.arange(len(out))  # each alone, away from every track and the others
        out[:, 3] = 1500.0
        return out

    assert len(lone(0.4)) == 10
    low = set(np.unique(count_objects(rows, frame_rate=30, detections=lone(0.4))[:, 1]))
    assert 1 not in low and {10, 11, 12, 20, 59} <= low and len(low) == 43
    high = set(np.unique(count_objects(rows, frame_rate=30, detections=lone(0.9))[:, 1]))
    assert 1 in high and len(high) == 44 + 10
    # a validated field; at 1.0 no share of low-scoring lone boxes makes a detector noisy
    relaxed = CountingConfig(low_singles=1.0)
    assert 1 in set(count_objects(rows, frame_rate=30, detections=lone(0.4), config=relaxed)[:, 1])
    with pytest.raises(ConfigError, match="low_singles"):
        CountingConfig(low_singles=1.5)


def test_fewer_lone_boxes_than_it_takes_to_learn_from_make_it_noisy_where_too_many_score_low():
    # 40 objects tracked 100 frames at 0.9 and 9 lone detections, each alone: too few to learn
    # their scores from, and few per tracked object (clean by their number). Those at 0.9 score
    # as the objects do, those at 0.4 below the objects' 5 % quantile. With 3 of the 9 low (a
    # clean detector, at most a quarter low, scores so 40 % of the time) it is clean and each
    # lone box at 0.9 is an object glimpsed: 43 + 6; with 4 low (17 %) too. With 5 low (4.9 %,
    # under 5 %) it is noisy, and a lone box at 0.9 is no object: 43; with 7 (0.13 %) too.
    objects = [_track(k, range(1, 101), 100.0 + 150 * (k % 10)) for k in range(20, 60)]
    rows = _scene(*objects)
    for k in range(20, 60):
        rows[rows[:, 1] == k, 3] = 400.0 + 100 * ((k - 20) // 10)  # four rows of ten

    def objects_counted(low: int) -> int:
        lone = np.array([_track(-1, range(f, f + 1), 0.0)[0] for f in range(5, 86, 10)])
        lone[:, 2] = 160.0 * np.arange(len(lone))  # alone, 1.5 box sides apart in the scene
        lone[:, 3] = 1500.0
        lone[:low, 6] = 0.4
        assert len(lone) == 9
        return len(np.unique(count_objects(rows, frame_rate=30, detections=lone)[:, 1]))

    assert objects_counted(3) == 43 + 6
    assert objects_counted(4) == 43 + 5
    assert objects_counted(5) == 43
    assert objects_counted(7) == 43


def test_a_track_with_two_scores_where_only_false_boxes_score_is_one_of_them() -> None:
    # 12 objects tracked 100 frames, scores spread over 0.6-0.95, and 12 lone detections at
    # 0.25-0.525 (a noisy detector's false boxes: 12 for 12 objects). A 6-frame track with
    # four scores at 0.75 and two at 0.3: where no object scores, only false boxes. Its two
    # low scores weigh more than its four high ones, which the dozen false boxes cannot say
    # are not theirs (Jeffreys' prior): not counted. With all six at 0.75 it counts.
    objects = [_track(k, range(1, 101), 100.0 + 150 * k) for k in range(20, 29)]
    rows = _scene(*objects, _track(1, range(30, 36), 130.0))
    rows[:, 6] = 0.6 + 0.35 * (np.arange(len(rows)) % 8) / 7  # 0.6 to 0.95
    track = rows[:, 1] == 1
    rows[track, 3] = 600.0
    lone = np.array([_track(-1, range(f, f + 1), 40.0 * f, score=0.25 + 0.025 * (f % 12))[0]
                     for f in range(3, 99, 8)])  # fmt: skip
    lone[:, 3] = 900.0
    assert len(lone) == 12

    def counted(scores: list) -> bool:
        rows[track, 6] = scores
        return 1 in set(count_objects(rows, frame_rate=30, detections=lone)[:, 1])

    assert not counted([0.3, 0.75, 0.75, 0.3, 0.75, 0.75])
    assert counted([0.75] * 6)


def test_many_lone_boxes_that_score_as_the_objects_do_leave_the_detector_clean() -> None:
    # 40 objects and 20 lone detections, 0.5 per tracked object (more than clean_singles 0.3):
    # objects in view for one frame (a dense herd under a fast drone). Scoring 0.9, as the
    # objects do, they are not false boxes: the detector is clean, an 8-frame track at 0.4
    # counts by its length and each lone box, alone in its place, is an object. Scoring 0.4
    # (below the objects' 5 % quantile), they are false: the track scores as they do and does
    # not count, nor does any of them.
    objects = [_track(k, range(1, 101), 100.0 + 150 * (k % 10)) for k in range(20, 60)]
    rows = _scene(*objects, _track(1, range(30, 38), 130.0, score=0.4))
    for k in range(20, 60):
        rows[rows[:, 1] == k, 3] = 400.0 + 100 * ((k - 20) // 10)
    rows[rows[:, 1] == 1, 3] = 900.0

    def lone(score: float) -> np.ndarray:
        out = np.array([_track(-1, range(f, f + 1), 0.0, score=score)[0] for f in range(3, 100, 5)])
        out[:, 2] = 100.0 * np.arange(len(out))  # 50 px apart in the scene: not one object
        out[:, 3] = 1500.0
        return out

    assert len(lone(0.9)) == 20
    high = set(np.unique(count_objects(rows, frame_rate=30, detections=lone(0.9))[:, 1]))
    assert 1 in high and len(high) == 44 + 20
    low = set(np.unique(count_objects(rows, frame_rate=30, detections=lone(0.4))[:, 1]))
    assert 1 not in low and len(low) == 43


def _swapped() -> np.ndarray:
    """Fruit F1 (x 200) and F2 (x 400) hidden by a leaf; the tracker's id 1 (F1 in frames
    1-30) took F2 when it found a fruit again in frame 41, F2's own id 2 (frames 1-35) ended,
    and F1 came back under a new id 3. Hand-checked: 1 -> its frames 41-100 is 200 px (5 box
    sides) off where F1 would be, 2 -> them and 1 -> 3 are exact."""
    f1_first, f2_first = _track(1, range(1, 31), 200.0), _track(2, range(1, 36), 400.0)
    taken = _track(1, range(41, 101), 400.0)  # id 1 on F2
    f1_again = _track(3, range(41, 101), 200.0)
    return _scene(f1_first, f2_first, taken, f1_again)


def test_a_fruit_the_tracker_swapped_after_a_leaf_hid_two_is_given_back() -> None:
    rows = _swapped()
    out = count_objects(rows, frame_rate=30)
    assert sorted(np.unique(out[:, 1])) == [1, 2, 10, 11, 12]  # two fruit, each once
    late = out[out[:, 0] == 60]
    x = late[:, 2] + late[:, 4] / 2 - PAN * 59  # each id's place in the scene at frame 60
    assert dict(zip(late[:, 1].tolist(), x.tolist(), strict=True))[1] == pytest.approx(200.0)
    assert dict(zip(late[:, 1].tolist(), x.tolist(), strict=True))[2] == pytest.approx(400.0)
    # with the tracker's links standing (relink_after 0): F2 counted twice (ids 1 and 2)
    before = count_objects(rows, frame_rate=30, config=CountingConfig(relink_after=0))
    assert sorted(np.unique(before[:, 1])) == [1, 2, 3, 10, 11, 12]
    assert (before[(before[:, 0] == 60) & (before[:, 1] == 1), 2] > 300).all()  # 1 on F2
    # a loss shorter than relink_after frames is not weighed: the swap stands
    kept = count_objects(rows, frame_rate=30, config=CountingConfig(relink_after=11))
    assert (kept[(kept[:, 0] == 60) & (kept[:, 1] == 1), 2] > 300).all()


def test_the_trackers_link_across_a_loss_stands_when_nothing_fits_better() -> None:
    # id 1 lost for 10 frames and found 1.5 box sides off (outside every gate): still one id
    rows = _scene(_track(1, range(1, 31), 200.0), _track(1, range(41, 101), 260.0))
    out = count_objects(rows, frame_rate=30)
    assert sorted(np.unique(out[:, 1])) == [1, 10, 11, 12]
    assert len(out) == len(rows)


def test_a_part_the_relinking_draws_past_is_its_tracks_again() -> None:
    from croptrack.counting.linking import rejoin
    from croptrack.counting.tracklets import tracklets

    # id 1's parts: frames 1-30, 40 (one row), 50-100 (ids 1, 20, 21 after the cuts); the
    # relinking drew 1 -> 21 over the one-row part 20, and id 2 (frames 35-45) lies elsewhere
    rows = np.array(
        [*_track(1, range(1, 31), 200.0), *_track(20, [40], 200.0)]
        + [*_track(21, range(50, 101), 200.0), *_track(2, range(35, 46), 400.0)],
        dtype=np.float64,
    )
    t = tracklets(rows, camera_path(rows))
    index = {float(i): k for k, i in enumerate(t.ids)}
    la, lb = np.array([index[1.0]]), np.array([index[21.0]])
    ka, kb = np.array([index[1.0], index[20.0]]), np.array([index[20.0], index[21.0]])
    assert rejoin(t, la, lb, ka, kb) == {20.0: 1.0, 21.0: 1.0}
    # where the chain it would rejoin holds another object in its frames, it stays alone
    la, lb = np.array([index[1.0], index[2.0]]), np.array([index[2.0], index[21.0]])
    assert rejoin(t, la, lb, ka, kb) == {2.0: 1.0, 21.0: 1.0}


def test_with_frames_a_noisy_detectors_false_track_is_told_by_how_it_looks():
    # As above: 12 objects at score 0.9 and 40 lone detections at 0.4 (a noisy detector). Two
    # 8-frame tracks at 0.85, which their scores say are objects: a fruit that looks as the
    # objects do (look A) and a leaf that looks as the lone boxes do (look B). Without looks
    # both count; with them the leaf does not (its 8 rows' likeness 0, where the lone boxes
    # lie, against the objects' 1), the fruit does.
    objects = [_track(k, range(1, 101), 100.0 + 150 * k) for k in range(20, 29)]
    leaf = _track(1, range(30, 38), 130.0, score=0.85)
    fruit = _track(2, range(60, 68), 700.0, score=0.85)
    rows = _scene(*objects, leaf, fruit)
    rows[np.isin(rows[:, 1], [1, 2]), 3] = 600.0  # below the row of objects
    lone = np.array(
        [_track(-1, range(f, f + 1), 40.0 * (f % 20), score=0.4)[0] for f in range(1, 81, 2)]
    )
    lone[:, 3] = 900.0 + 3 * lone[:, 0]  # each alone, away from every track and each other
    detections = np.vstack([rows, lone])  # every track box is a detection too
    looks = np.zeros((len(detections), 4))
    looks[:, 0] = 1.0  # look A ...
    b = np.r_[rows[:, 1] == 1, np.ones(len(lone), bool)]  # ... but the leaf and the lone boxes: B
    looks[b] = [0.0, 1.0, 0.0, 0.0]
    plain = set(np.unique(count_objects(rows, frame_rate=30, detections=detections)[:, 1]))
    assert {1, 2} <= plain
    seen = count_objects(rows, frame_rate=30, detections=detections, looks=looks)
    assert 1 not in seen[:, 1] and 2 in seen[:, 1] and {10, 11, 12, 20, 28} <= set(seen[:, 1])
    # no frame seen (NaN looks): as without them
    blank = np.full_like(looks, np.nan)
    assert (
        set(count_objects(rows, frame_rate=30, detections=detections, looks=blank)[:, 1]) == plain
    )
    with pytest.raises(ValueError, match="looks: \\(3, 4\\) for"):
        count_objects(rows, frame_rate=30, detections=detections, looks=looks[:3])


def test_detection_looks_are_colour_histograms_of_their_boxes():
    from croptrack.counting.looks import LOOK_DIM, looks_of

    # a red box at x 0-10 and a green one at x 20-30
    det = np.array(
        [[1, -1, 0, 0, 10, 10, 0.9, -1, -1, -1], [1, -1, 20, 0, 10, 10, 0.9, -1, -1, -1]],
        dtype=np.float64,
    )
    image = np.zeros((10, 30, 3), np.uint8)
    image[:, :10] = (0, 0, 255)  # BGR red
    image[:, 20:] = (0, 255, 0)  # green
    v = looks_of(image, det[:, 2:6]).astype(np.float64)
    assert v.shape == (2, LOOK_DIM) == (2, 36) and v.dtype == np.float64
    red, green = v[0] / np.linalg.norm(v[0]), v[1] / np.linalg.norm(v[1])
    # each: one hue x saturation bin and one value bin, 1/sqrt(2) each after normalising;
    # red and green share the value bin only (both bright): cosine 1/2
    assert red @ green == pytest.approx(0.5, abs=1e-3)
    assert red @ red == pytest.approx(1.0)


def test_a_coasted_end_under_the_next_tracklets_start_gives_way_to_it():
    # track 1 matched in frames 1-28 and coasted (drawn) in 29-30, track 2 matched from frame
    # 30 where 1 was: one object (a gap of 2 frames), whose frame 30 is track 2's matched box
    one = _track(1, range(1, 31), 200.0)
    two = _track(2, range(30, 61), 200.0, score=0.8)
    rows = _scene(one, two)
    drawn = (rows[:, 1] == 1) & (rows[:, 0] >= 29)
    out = count_objects(rows, frame_rate=30, drawn=drawn)
    assert find_duplicate_ids(out[:, 0], out[:, 1]) is None
    mine = out[(out[:, 0] == 30) & ~np.isin(out[:, 1], [10, 11, 12])]
    assert len(mine) == 1 and mine[0, 6] == pytest.approx(0.8)  # track 2's own row
    assert len(np.unique(out[:, 1])) == 4  # the three neighbours and the object
    # a track whose part after a loss is all drawn: no relinking to do, nothing lost
    lost = _scene(_track(1, range(1, 31), 200.0), _track(1, range(40, 43), 200.0))
    out = count_objects(lost, frame_rate=30, drawn=(lost[:, 1] == 1) & (lost[:, 0] >= 40))
    assert sorted(np.unique(out[:, 1])) == [1, 10, 11, 12] and len(out) == len(lost)


def _looks(ids: np.ndarray, colour: dict[float, int], seed: int = 0) -> np.ndarray:
    """One look per row: a one-hot colour (36 histogram bins) per object, a little noise."""
    looks = np.random.default_rng(seed).uniform(0.0, 0.05, (len(ids), 36))
    looks[np.arange(len(ids)), [colour[i] for i in ids.tolist()]] += 1.0
    return looks


def test_with_frames_the_looks_decide_which_of_two_starts_continues_a_hidden_fruit():
    # fruit 1 (colour 0) at x 200 in frames 1-30, hidden 31-70; at frame 71 two tracks start
    # where it is expected: 2 exactly there but coloured 1, 3 a fifth of a box side off (8 px)
    # and coloured 0. Ten neighbours, each its own colour, seen throughout: the video's
    # samples of one object's looks and of neighbours'.
    neighbours = [r for k in range(10) for r in _track(10 + k, range(1, 101), 100.0 + 200 * k)]
    one = _track(1, range(1, 31), 200.0)
    rows = np.array(
        neighbours + one + _track(2, range(71, 101), 200.0) + _track(3, range(71, 101), 208.0),
        dtype=np.float64,
    )
    colour = {1.0: 0, 2.0: 1, 3.0: 0} | {10.0 + k: 2 + k for k in range(10)}
    looks = _looks(rows[:, 1], colour)
    plain = count_objects(rows, frame_rate=30, detections=rows)
    assert set(np.unique(plain[plain[:, 0] >= 71, 1])) >= {1, 3}  # 2 continues 1, by position
    seen = count_objects(rows, frame_rate=30, detections=rows, looks=looks)
    later = seen[seen[:, 0] >= 71]
    ones = later[later[:, 1] == 1]
    assert len(ones) == 30 and np.allclose(ones[:, 2], 208.0 + PAN * (ones[:, 0] - 1) - 20)
    assert 2 in later[:, 1] and 3 not in seen[:, 1]  # 3 is fruit 1; 2 another object
    assert len(np.unique(seen[:, 1])) == len(np.unique(plain[:, 1])) == 12  # as many objects
    # the looks weigh nothing where the stage is told so
    off = count_objects(
        rows, frame_rate=30, detections=rows, looks=looks, config=CountingConfig(look_weight=0)
    )
    assert np.array_equal(off, plain)


def test_with_frames_a_start_that_looks_unlike_a_hidden_fruit_stays_apart_where_the_video_is_sure():
    # fruit 1 (colour 0) at x 200, frames 1-30; at frame 71, track 2 starts just where it is
    # expected, with its size, but coloured 1. 200 other objects, each seen 10 frames in its
    # own place (a grid 4 box sides apart, away from the fruit) and coloured 2-35, teach the
    # video's looks: one object's halves alike, neighbours not.
    others = []
    for k in range(200):
        first = 1 + (7 * k) % 90
        for r in _track(100 + k, range(first, first + 10), 100.0 + 160 * (k % 20)):
            r[3] += 160 * (1 + k // 20)  # rows of the grid below the fruit's
            others.append(r)
    rows = np.array(
        others
        + _scene().tolist()
        + _track(1, range(1, 31), 200.0)
        + _track(2, range(71, 101), 200.0),
        dtype=np.float64,
    )
    colour = {1.0: 0, 2.0: 1, 10.0: 2, 11.0: 3, 12.0: 4} | {
        100.0 + k: 2 + k % 34 for k in range(200)
    }
    looks = _looks(rows[:, 1], colour)
    assert 2 not in count_objects(rows, frame_rate=30, detections=rows)[:, 1]  # by position: 1
    seen = count_objects(rows, frame_rate=30, detections=rows, looks=looks)
    assert {1, 2} <= set(seen[:, 1])  # two objects
    # with a weaker veto than the evidence the link stands (its cost only rises)
    lax = CountingConfig(look_veto=10.0)
    assert (
        2 not in count_objects(rows, frame_rate=30, detections=rows, looks=looks, config=lax)[:, 1]
    )


def test_counting_thresholds_from_set_items() -> None:
    from croptrack.counting.config import counting_config

    config = counting_config(["counting.max_gap=3", " counting.look_veto = 2.5 "])
    assert (config.max_gap, config.look_veto, config.size_ratio) == (3, 2.5, 1.5)
    assert counting_config([]) == CountingConfig()
    with pytest.raises(ConfigError, match="counting.max_gap is set twice"):
        counting_config(["counting.max_gap=3", "counting.max_gap=4"])
    with pytest.raises(ConfigError, match="unknown counting parameter 'max_gap'"):
        counting_config(["max_gap=3"])  # a tracker key, or a typo: never a counting one
    with pytest.raises(ConfigError, match="not a YAML value"):
        counting_config(["counting.alone=!!python/object/apply:os.system [ls]"])


def test_a_lone_box_is_alone_beyond_its_reach_in_space_or_time() -> None:
    from croptrack.counting.evidence import _alone

    # a lone 40 px box at (0, 0) in frame 100; one tracked row 240 px away (6 box sides,
    # `alone`'s reach, included) in frame 100 + dt: within the 60-frame window it is not alone
    def alone(dx: float, dt: int) -> bool:
        rows = np.zeros((2, 10))
        rows[:, 4:6] = 40
        rows[:, 0] = [100, 100 + dt]
        rows[1, 2] = dx
        place = rows[:, 2:4] + 20
        own, once = np.array([False, True]), np.array([True, False])
        return bool(_alone(rows, np.array([0, 1]), own, once, place, 6.0, 60)[0])

    assert not alone(240.0, 60) and not alone(240.0, -60) and not alone(0.0, 0)
    assert alone(240.1, 0) and alone(0.0, 61) and alone(0.0, -61)


def _as_detections(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """det.txt rows (frame, -1, x, y, w, h, score, -1, -1, -1) of track rows, by frame, and the
    id of the track each came from."""
    dets = rows[np.argsort(rows[:, 0], kind="stable")].copy()
    ids = dets[:, 1].copy()
    dets[:, 1] = -1
    return dets, ids


def test_a_detection_the_tracker_matched_is_its_tracks_whatever_the_written_box() -> None:
    """A fruit leaving the view: its last 5 boxes shrink to a quarter of the area (clipped at
    the edge) while the written (smoothed) box keeps its size, an IoU of 0.25 under the 0.3 by
    which a box counts as its track's; the tracker's det_index says the boxes were its."""
    rows = _scene(_track(1, range(1, 101), 200.0))
    dets, ids = _as_detections(rows)
    shrinking = (ids == 1) & (dets[:, 0] > 95)
    dets[shrinking, 4:6] = 20.0  # the top left quarter of the written box
    # each row's detection among its frame's: the neighbours 10-12 first, then the fruit
    det_index = np.where(rows[:, 1] == 1, 3, rows[:, 1] - 10)
    assert shrinking.sum() == 5
    apart = count_objects(rows, frame_rate=30, detections=dets)
    assert len(np.unique(apart[:, 1])) == 5  # the 5 shrunk boxes: an object of their own
    joined = count_objects(rows, frame_rate=30, detections=dets, det_index=det_index)
    assert sorted(np.unique(joined[:, 1])) == [1, 10, 11, 12]
    assert len(joined) == len(rows)


def test_a_det_index_that_names_no_detection_of_its_frame_is_an_error() -> None:
    rows = _scene()
    dets, _ = _as_detections(rows)
    with pytest.raises(ValueError, match="names detection 3 of frame 1, which has 3"):
        count_objects(rows, frame_rate=30, detections=dets, det_index=np.full(len(rows), 3))
    with pytest.raises(ValueError, match="det_index"):
        count_objects(rows, frame_rate=30, detections=dets, det_index=np.zeros(3))


def _walkway(swap: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(rows, detections) in a still frame 1000 px wide: three people of 40 x 80 px standing (ids
    10-12) and one walking right 20 px a frame (13), tracked in frames 1-60; detections are
    their boxes. `swap`: x and y exchanged (people crossing a frame 1000 px high top to bottom)."""
    rows = [
        [t, 10 + k, x, 200, 40, 80, 0.9, -1, -1, -1]
        for k, x in enumerate((300, 500, 700))
        for t in range(1, 61)
    ]
    rows += [[t, 13, 100 + 20 * (t - 1), 400, 40, 80, 0.9, -1, -1, -1] for t in range(1, 41)]
    rows = np.array(rows, dtype=np.float64)
    rows = rows[:, _SWAP] if swap else rows
    return rows, rows.copy()


_SWAP = [0, 1, 3, 2, 5, 4, 6, 7, 8, 9]  # MOT columns with x and y exchanged


def _leaving(rows: np.ndarray, dets: np.ndarray, height: float, swap: bool) -> np.ndarray:
    """The counted rows besides the tracked four's when one object that no track held is
    detected in frames 30 and 31 as it leaves at the right edge: 40 x 80 px with its right side
    at 990, then 10 x `height` px against the edge (the frame cuts it)."""
    leaving = np.array(
        [
            [30, -1, 950, 100, 40, 80, 0.9, -1, -1, -1],
            [31, -1, 990, 100, 10, height, 0.9, -1, -1, -1],
        ]
    )
    dets = np.vstack([dets, leaving[:, _SWAP] if swap else leaving])
    out = count_objects(rows, frame_rate=30, detections=dets, last_frame=60)
    return out[~np.isin(out[:, 1], [10, 11, 12, 13])]


def test_a_box_the_frame_cuts_is_measured_whole_along_the_way_objects_cross() -> None:
    from croptrack.counting.tracklets import FrameEdges

    rows, dets = _walkway()
    edges = FrameEdges.learn(rows, np.vstack([dets, [31, -1, 990, 100, 10, 80, 0.9, -1, -1, -1]]))
    assert edges.reach.tolist() == [1000, 480] and edges.aspect == 0.5 and edges.axis == 0
    boxes = np.array(
        [
            [990, 100, 10, 80],  # cut at the right (within 1 % of 1000): 40 wide
            [0, 100, 12, 80],  # cut at the left: 40 wide, its right side kept at 12
            [300, 100, 10, 80],  # nowhere near an edge: as it is
            [990, 0, 10, 30],  # cut at the right and the top: nothing to go by
            [300, 476, 40, 4],  # cut at the bottom, across the way objects cross
            [990, 100, 60, 80],  # wider than the aspect gives: never narrowed
        ]
    )
    assert edges.whole(boxes).tolist() == [
        [990, 100, 40, 80],
        [-28, 100, 40, 80],
        [300, 100, 10, 80],
        [990, 0, 10, 30],
        [300, 476, 40, 4],
        [990, 100, 60, 80],
    ]
    assert FrameEdges.learn(*_walkway(swap=True)).axis == 1  # people crossing top to bottom


@pytest.mark.parametrize("swap", [False, True])
def test_an_object_leaving_the_frame_is_one_object_though_the_edge_cuts_its_box(
    swap: bool,
) -> None:
    rows, dets = _walkway(swap)
    # whole, its second box is 40 x 80, 40 px on (the first's centre at 970, the second's at
    # 1010): one object seen twice. As cut, 10 x 80 is half the first's side (sqrt(800) against
    # sqrt(3200)), past the 1.5x size gate: two lone boxes of a noisy detector (2 of them to 4
    # tracks), neither counted
    out = _leaving(rows, dets, 80.0, swap)
    assert len(np.unique(out[:, 1])) == 1
    assert out[:, 4:6].tolist() == ([[80, 40], [80, 10]] if swap else [[40, 80], [10, 80]])
    # the same cut box 40 px high is another object: whole it is 20 x 40, still half the side
    assert len(_leaving(rows, dets, 40.0, swap)) == 0


def test_from_one_frame_to_the_next_the_camera_path_alone_may_join_a_walker() -> None:
    # five people standing (ids 10-14) give a still camera; a walker crosses at 30 px a frame,
    # its track broken between frames 20 and 21 (ids 1, 2). Its offsets to the standing ones
    # change by 30 px in that frame, 1.22 of the position gate (40 * (0.6 + 0.015) = 24.6 px):
    # the neighbours' layout refuses the link, the camera's path (with the walker's own motion)
    # puts the start where it is (0 px off), and from one frame to the next either may pass it
    standing = [
        _moving(10 + k, range(1, 41), x, 0.0, 600.0) for k, x in enumerate(range(100, 1100, 200))
    ]
    rows = np.array(
        [r for t in standing for r in t]
        + _moving(1, range(1, 21), 100.0, 30.0, 300.0)
        + _moving(2, range(21, 41), 100.0, 30.0, 300.0),
        dtype=np.float64,
    )
    assert link_tracklets(rows, frame_rate=30) == {2.0: 1.0}
    # 30 px below the walker's line both put the start off (the path 1.22 gates, the layout 1.72,
    # sqrt(30^2 + 30^2) px): another person
    rows[rows[:, 1] == 2, 3] += 30.0
    assert link_tracklets(rows, frame_rate=30) == {}


def test_a_track_seen_again_after_a_second_at_another_scale_is_another_object() -> None:
    """Hidden frames 31-70 (40 frames, over a second at 30 fps): id 2 where id 1 was, 1.3 times
    its side both ways (log 1.3 = 0.262 each: 0.525 >= `rescaled` 0.5, the smaller 0.262 >=
    0.15), within the size gate (1.3 < 1.5): another object, the tracker's re-find test."""

    def wide(tid: int, frames: range, w: float, h: float) -> list:
        return [
            [t, tid, 200 + PAN * (t - 1) - w / 2, 300 - h / 2, w, h, 0.9, -1, -1, -1]
            for t in frames
        ]

    scaled = _scene(_track(1, range(1, 31), 200.0), wide(2, range(71, 101), 52.0, 52.0))
    assert link_tracklets(scaled, frame_rate=30) == {}
    assert link_tracklets(scaled, frame_rate=30, config=CountingConfig(rescaled=0)) == {2.0: 1.0}
    # one side only (a leaf or the frame's edge cut the box before): the same object
    one_side = _scene(_track(1, range(1, 31), 200.0), wide(2, range(71, 101), 40.0, 60.0))
    assert link_tracklets(one_side, frame_rate=30) == {2.0: 1.0}
    # hidden under a second (frames 31-50, 20 frames): the same object
    soon = _scene(_track(1, range(1, 31), 200.0), wide(2, range(51, 101), 52.0, 52.0))
    assert link_tracklets(soon, frame_rate=30) == {2.0: 1.0}


def test_out_of_an_end_of_one_row_the_camera_path_passes_what_the_layout_refuses() -> None:
    # a still camera (five people standing, ids 10-14, set the median step: 0) and three
    # walkers (ids 20-22) crossing at 10 px a frame, nearest to a fruit seen once (frame 30,
    # id 1) and from frame 34 on (id 2) where it was. A one-row end has no motion by which to
    # choose the neighbours at its depth: the layout takes the nearest, the walkers, whose
    # offsets change by 40 px, 1.52 of the position gate (40 * (0.6 + 0.015 * 4) = 26.4 px);
    # the camera's path puts the start where it is (0 gates off): under `unmeasured_gate` 0.7
    standing = [
        _moving(10 + k, range(1, 61), x, 0.0, 900.0) for k, x in enumerate(range(100, 1100, 200))
    ]
    walkers = [_moving(20 + k, range(1, 61), x, 10.0, 380.0) for k, x in enumerate((0, 80, 160))]
    fruit = _moving(1, range(30, 31), 500.0, 0.0, 300.0) + _moving(
        2, range(34, 61), 500.0, 0.0, 300.0
    )
    rows = np.array([r for t in (*standing, *walkers, fruit) for r in t], dtype=np.float64)
    assert link_tracklets(rows, frame_rate=30) == {2.0: 1.0}
    assert link_tracklets(rows, frame_rate=30, config=CountingConfig(unmeasured_gate=0)) == {}
    # 0.8 gates (21.1 px, against the walkers' way: their offsets change by 61.1 px, 2.31
    # gates) off where the path puts it: the layout alone judges, and refuses
    rows[rows[:, 1] == 2, 2] -= 21.1
    assert link_tracklets(rows, frame_rate=30) == {}
    assert link_tracklets(rows, frame_rate=30, config=CountingConfig(unmeasured_gate=0.85)) == {
        2.0: 1.0
    }


def test_with_a_clean_detector_a_glimpse_the_frames_edge_cuts_is_alone_within_2_box_sides():
    # a still camera: five people standing at y 300 (x 100-900, 40 px boxes) and one at the
    # bottom (the frame reaches 920 x 580), each detected in frames 1-60. In frame 30 a 15 px
    # sliver at the left edge, 92.5 px from the first person (3.78 of its 24.5 px sides):
    # within `alone`'s 6 box sides, beyond `edge_alone`'s 2: an object glimpsed as it came in
    people = [
        _moving(10 + k, range(1, 61), x, 0.0, 300.0) for k, x in enumerate(range(100, 1000, 200))
    ]
    people.append(_moving(15, range(1, 61), 880.0, 0.0, 560.0))
    rows = np.array([r for t in people for r in t], dtype=np.float64)
    dets, _ = _as_detections(rows)

    def new_ids(x: float, **kw: object) -> list:
        glimpse = [30, -1, x, 280.0, 15.0, 40.0, 0.9, -1, -1, -1]
        out = count_objects(rows, frame_rate=30, detections=np.vstack([dets, glimpse]), **kw)
        return sorted(set(np.unique(out[:, 1]).tolist()) - set(range(10, 16)))

    assert new_ids(0.0) == [16]
    assert new_ids(0.0, config=CountingConfig(edge_alone=4.0)) == []  # within 4 sides
    # the same box 92.5 px right of that person, inside the frame: `alone` judges it (6 sides)
    assert new_ids(185.0) == []


def test_a_noisy_detectors_joined_detection_is_written_where_it_scores_as_its_objects_do():
    # ten more objects tracked 100 frames at score 0.9 below the scene (13 sure tracks) and 12
    # lone boxes at 0.3 far from everything, each in one frame: every lone box scores below
    # the objects' 5 % quantile, a noisy detector whose false boxes score 0.3. Fruit 1 (frames
    # 1-30) and, as id 2, frames 46-100; detections in frames 36-40 bridge the gap
    sure = []
    for k in range(10):
        rows_k = _track(20 + k, range(1, 101), 100.0 + 150.0 * k)
        for r in rows_k:
            r[3] = 700.0
        sure.append(rows_k)
    rows = _scene(_track(1, range(1, 31), 200.0), _track(2, range(46, 101), 200.0), *sure)
    lone = [[5 + 8 * k, -1, 3000.0 + 200.0 * k, 1500, 40, 40, 0.3, -1, -1, -1] for k in range(12)]

    def fruit(score: float) -> np.ndarray:
        dets = np.array(_track(-1, range(36, 41), 200.0, score=score))
        out = count_objects(rows, frame_rate=30, detections=np.vstack([dets, lone]))
        return out[out[:, 1] == 1]

    # at 0.9 they score as the objects do: the fruit's boxes in frames 36-40
    assert len(fruit(0.9)) == 30 + 5 + 55
    # at 0.35 as the false boxes do: they link the two, and the track's own rows are its boxes
    assert len(fruit(0.35)) == 30 + 55
