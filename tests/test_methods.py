"""The mechanisms that run AgriSORT, PineSORT, NTrack and FastTracker as CropTrack presets:
scripted scenes of a few boxes, numbers checked by hand."""

import logging
import sys
import types

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig, kalman
from croptrack.association import coverage, diou_distance, iou_distance
from croptrack.cmc import get_camera_motion
from croptrack.errors import ConfigError
from croptrack.experiments.sequences import check_trackers, make_tracker
from croptrack.experiments.trackers import SequenceContext
from croptrack.tracks import TrackState

TRACKED, LOST = int(TrackState.TRACKED), int(TrackState.LOST)
METHODS = ("agrisort", "pinesort", "ntrack", "fasttracker")


def cfg(**changes):
    """A motion-only tracker without camera-motion compensation, with ByteTrack's track life
    (unconfirmed tracks removed on a miss), one IoU gate (no loose pass) and fixed process
    noise: one mechanism at a time."""
    base = {
        "camera_motion": "none",
        "appearance_metric": "none",
        "backfill": False,  # min_hits in every loop (live_min_hits: tests/test_tracker.py)
        "unconfirmed_buffer": 0,
        "loose_thresh": 0.0,
        "noise_adaptation": 0.0,
    }
    return TrackerConfig(**{**base, **changes})


def box(x, y=100.0, w=50.0, h=50.0):
    return [x, y, x + w, y + h]


def dets(*boxes, score=0.9):
    """(N, 6) detections, all of `score` (a number or one per box), class 0."""
    scores = np.broadcast_to(np.asarray(score, float), (len(boxes),))
    rows = [[*b, s, 0.0] for b, s in zip(boxes, scores, strict=True)]
    return np.array(rows, float).reshape(-1, 6)


def ids(out):
    return sorted(out[:, 4].astype(int).tolist())


def row_of(tracker, track_id):
    return int(np.flatnonzero(tracker.tracks.ids == track_id)[0])


# ---------------------------------------------------------------- 1. association helpers
def test_diou_distance_by_hand():
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[5.0, 0.0, 15.0, 10.0], [0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0]])
    # b0: intersection 5 x 10 = 50, union 100 + 100 - 50 = 150: 1 - IoU = 2/3; centres (5, 5)
    # and (10, 5): distance^2 25; enclosing box 15 x 10: diagonal^2 225 + 100 = 325.
    # b1: the same box: 0. b2: no overlap (1 - IoU = 1), centres 20 apart (400), enclosing
    # 30 x 10 (900 + 100 = 1000): 1.4.
    np.testing.assert_allclose(diou_distance(a, b), [[2 / 3 + 25 / 325, 0.0, 1.4]])
    # Boxes apart are ranked by how far apart, where IoU says 1 for both.
    far = np.array([[40.0, 0.0, 50.0, 10.0]])  # centres 40 apart, enclosing 50 x 10: 1 + 1600/2600
    np.testing.assert_allclose(diou_distance(a, far), [[1 + 1600 / 2600]])
    np.testing.assert_allclose(iou_distance(a, np.concatenate([b[2:], far])), [[1.0, 1.0]])
    assert diou_distance(a, np.empty((0, 4))).shape == (1, 0)
    assert diou_distance(np.empty((0, 4)), b).shape == (0, 3)


def test_coverage_by_hand():
    a = np.array([[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 20.0, 20.0]])
    b = np.array([[5.0, 0.0, 15.0, 10.0], [0.0, 0.0, 20.0, 20.0], [30.0, 30.0, 40.0, 40.0]])
    # a0 (area 100): b0 covers 5 x 10 = 50 of it (0.5), b1 all of it, b2 none.
    # a1 (area 400): b0 (10 x 10, inside it) covers 100 of it (0.25), b1 all, b2 none.
    # Not symmetric: a0 covers a quarter of a1 and a1 all of a0.
    np.testing.assert_allclose(coverage(a, b), [[0.5, 1.0, 0.0], [0.25, 1.0, 0.0]])
    np.testing.assert_allclose(coverage(a[1:], a[:1]), [[0.25]])
    assert coverage(a, np.empty((0, 4))).shape == (2, 0)
    assert coverage(np.empty((0, 4)), b).shape == (0, 3)


# ---------------------------------------------------------------- 2. min_hits
@pytest.mark.parametrize(
    ("min_hits", "first_shown"),
    [(1, 2), (2, 3), (3, 4)],  # frame in which the track born in frame 2 is first output
)
def test_min_hits_counts_matches_birth_included(min_hits, first_shown):
    tracker = CropTrack(cfg(min_hits=min_hits))
    for frame in range(1, 7):
        scene = [box(100)] if frame == 1 else [box(100), box(300)]
        out = tracker.update(dets(*scene))
        # The track born in frame 1 is output at once (ByteTrack's rule), whatever min_hits.
        assert ids(out) == ([1, 2] if frame >= first_shown else [1])


def test_min_hits_default_is_three_and_the_papers_two():
    # Three with backfill (tests/test_backfill.py): a track is written whole once it has three
    # matches; the paper's presets keep ByteTrack's two, without backfill.
    assert TrackerConfig().min_hits == 3
    assert TrackerConfig.preset("croptrack").min_hits == 2


# ---------------------------------------------------------------- 3. unconfirmed_buffer
def unconfirmed_gap_scene():
    """Box 2 is born in frame 2, missed in frame 3, back from frame 4."""
    both = dets(box(100), box(300))
    return [dets(box(100)), both, dets(box(100)), both, both, both]


def test_unconfirmed_track_missing_once_is_removed_without_a_buffer():
    tracker = CropTrack(cfg(min_hits=3))
    outs = [ids(tracker.update(d)) for d in unconfirmed_gap_scene()]
    # Its return in frame 4 is a new track (id 3), confirmed on its third match (frame 6).
    assert outs == [[1], [1], [1], [1], [1], [1, 3]]


def test_unconfirmed_buffer_keeps_the_id_and_counts_matches():
    tracker = CropTrack(cfg(min_hits=3, unconfirmed_buffer=3))
    scene = unconfirmed_gap_scene()
    outs = [ids(tracker.update(d)) for d in scene[:3]]
    assert tracker.tracks.ids.tolist() == [1, 2]
    assert tracker.tracks.state.tolist() == [TRACKED, LOST]  # waits as lost, not shown
    assert not tracker.tracks.activated[1]
    outs += [ids(tracker.update(d)) for d in scene[3:]]
    # Matches: birth (frame 2), frame 4, frame 5: confirmed and shown in frame 5, id kept.
    assert outs == [[1], [1], [1], [1], [1, 2], [1, 2]]


def test_unconfirmed_buffer_expires_before_the_track_buffer():
    # An unconfirmed track waits unconfirmed_buffer frames (at 30 fps), then is removed, while
    # the track buffer (30 frames) would keep a confirmed one.
    tracker = CropTrack(cfg(min_hits=3, unconfirmed_buffer=3))
    scene = unconfirmed_gap_scene()[:3] + [dets(box(100))] * 3
    for d in scene[:5]:
        tracker.update(d)
    assert tracker.tracks.ids.tolist() == [1, 2]  # last matched in frame 2: waited 3 frames
    tracker.update(scene[5])
    assert tracker.tracks.ids.tolist() == [1]  # waited 4 > 3: removed


# ---------------------------------------------------------------- 4. miss_grace
def grace_run(**changes):
    """Two confirmed static boxes; the one at x = 300 disappears from frame 4.
    Returns (output ids, state of track 2) per frame."""
    tracker = CropTrack(cfg(**changes))
    log = []
    for frame in range(1, 8):
        scene = [box(100), box(300)] if frame <= 3 else [box(100)]
        out = tracker.update(dets(*scene))
        state = tracker.tracks.state[tracker.tracks.ids == 2]
        log.append((ids(out), int(state[0]) if len(state) else None, out))
    return log


def test_miss_grace_keeps_an_unmatched_track_tracked():
    log = grace_run(miss_grace=2, output_box="detection")
    states = [s for _, s, _ in log]
    # Frames 4 and 5 (misses 1, 2) tracked, frame 6 (miss 3) lost.
    assert states == [TRACKED, TRACKED, TRACKED, TRACKED, TRACKED, LOST, LOST]
    # Coasting unmatched, it has no detection box: not in the detection-box output.
    assert [i for i, _, _ in log] == [[1, 2]] * 3 + [[1]] * 4


def test_miss_grace_without_it_a_track_is_lost_at_once():
    states = [s for _, s, _ in grace_run()]
    assert states == [TRACKED] * 3 + [LOST] * 4


def test_miss_grace_scales_with_frame_rate():
    # 2 frames at 30 fps at 10 fps: round(2 * 10 / 30) = round(0.67) = 1 frame.
    assert TrackerConfig(miss_grace=2, frame_rate=10.0).frames(2) == 1
    states = [s for _, s, _ in grace_run(miss_grace=2, frame_rate=10.0)]
    assert states == [TRACKED] * 4 + [LOST] * 3


def test_miss_grace_coasting_track_is_output_with_its_kalman_box():
    log = grace_run(miss_grace=2, output_box="kalman")
    assert [i for i, _, _ in log] == [[1, 2]] * 5 + [[1]] * 2
    # The box stood still: its Kalman box is the detection's (velocity 0).
    coasting = log[4][2]
    np.testing.assert_allclose(coasting[coasting[:, 4] == 2, :4], [box(300)], atol=1e-6)
    assert coasting[coasting[:, 4] == 2, 7] == -1  # no detection row updated it


# ---------------------------------------------------------------- 5. motion_model
@pytest.mark.parametrize("model", ["velocity", "position"])
def test_position_model_does_not_move_the_prediction(model):
    tracker = CropTrack(cfg(motion_model=model))
    for frame in range(1, 9):  # +10 px a frame
        tracker.update(dets(box(100 + 10 * (frame - 1))))
    updated_x = tracker.tracks.mean[0, 0]
    velocity_x = tracker.tracks.mean[0, 4]
    tracker.update(dets())  # missed: the prediction is all there is
    predicted_x = tracker.tracks.mean[0, 0]
    if model == "position":
        assert predicted_x == updated_x
        assert tracker.tracks.mean[0, 4] == 0.0
        # It lags the box: the Kalman update alone pulls it along.
        assert updated_x < 100 + 70 + 25
    else:
        assert velocity_x > 5.0  # learnt most of the 10 px a frame
        assert predicted_x == pytest.approx(updated_x + velocity_x)


# ---------------------------------------------------------------- 6. leftover stage
def leftover_run(second, leftover_thresh, **changes):
    """A static confirmed track at x = 100 (50 x 50), then `second` detections alone."""
    tracker = CropTrack(cfg(first_iou_thresh=0.7, leftover_thresh=leftover_thresh, **changes))
    for _ in range(3):
        tracker.update(dets(box(100)))
    out = tracker.update(second)
    return tracker, out


@pytest.mark.parametrize(("thresh", "same_id"), [(0.9, True), (0.0, False)])
def test_leftover_stage_matches_by_diou(thresh, same_id):
    # Shifted 30 px: intersection 20 x 50 = 1000, union 4000: IoU 0.25, distance 0.75, over
    # the first association's 0.7. DIoU: centres 30 apart (900), enclosing 80 x 50
    # (6400 + 2500 = 8900): 0.75 + 900 / 8900 = 0.851 < 0.9.
    shifted = dets(box(130))
    track = np.array([box(100)])
    assert diou_distance(track, shifted[:, :4])[0, 0] == pytest.approx(0.75 + 900 / 8900)
    tracker, _ = leftover_run(shifted, thresh)
    if same_id:
        assert tracker.tracks.ids.tolist() == [1]
        assert tracker.tracks.last_frame.tolist() == [4]
    else:  # the track is lost and the detection starts track 2
        assert tracker.tracks.ids.tolist() == [1, 2]
        assert tracker.tracks.state.tolist() == [LOST, TRACKED]


def test_leftover_stage_cannot_match_boxes_that_do_not_overlap():
    # Disjoint boxes have 1 - IoU = 1, so their DIoU distance is over 1 and no threshold
    # in (0, 1] matches them: 1 px apart, centres 51 apart, enclosing 101 x 50.
    apart = dets(box(151))
    d = diou_distance(np.array([box(100)]), apart[:, :4])[0, 0]
    assert d == pytest.approx(1 + 51**2 / (101**2 + 50**2))
    tracker, _ = leftover_run(apart, 0.9)
    assert tracker.tracks.ids.tolist() == [1, 2]


@pytest.mark.parametrize(("thresh", "same_id"), [(0.9, True), (0.0, False)])
def test_leftover_stage_matches_low_detections_the_third_step_left(thresh, same_id):
    # A low detection (0.4: between 0.1 and tau 0.45) shifted 30 px: IoU distance 0.75 fails the
    # third association (0.7), DIoU distance 0.851 passes the leftover stage.
    tracker, out = leftover_run(dets(box(130), score=0.4), thresh, third_thresh=0.7)
    assert tracker.tracks.ids.tolist() == [1]  # a low detection never starts a track here
    assert tracker.tracks.last_frame.tolist() == ([4] if same_id else [3])
    assert ids(out) == ([1] if same_id else [])


@pytest.mark.parametrize(("thresh", "born"), [(0.9, True), (0.0, False)])
def test_leftover_stage_lets_low_detections_start_tracks(thresh, born):
    # PineSORT's split: high > 0.4, low in (0.3, 0.4], births from 0.3. A low 0.35 far from
    # the track starts one only with the stage on.
    changes = {"track_high_thresh": 0.4, "track_low_thresh": 0.3, "new_track_thresh": 0.3}
    far_low = dets(box(100), box(400), score=[0.9, 0.35])
    tracker, _ = leftover_run(far_low, thresh, **changes)
    assert tracker.tracks.ids.tolist() == ([1, 2] if born else [1])
    if born:
        assert tracker.tracks.box[1].tolist() == box(400)


# ---------------------------------------------------------------- 7. birth_overlap
def birth_run(second_box, **changes):
    """Track 1 at x = 100 (static, matched again in frame 2); `second_box` also in frame 2.
    Returns the ids of the tracks after frame 2."""
    tracker = CropTrack(cfg(**changes))
    tracker.update(dets(box(100)))
    tracker.update(dets(box(100), second_box))
    return tracker.tracks.ids.tolist()


# Inside track 1's box [100, 100, 150, 150] (area 2500), top-aligned:
IOU_08 = [100.0, 100.0, 150.0, 140.0]  # area 2000: IoU 0.8
IOU_05 = [100.0, 100.0, 150.0, 125.0]  # area 1250: IoU 0.5
IOU_015 = [100.0, 100.0, 150.0, 107.5]  # area 375: IoU 0.15


@pytest.mark.parametrize(
    ("second", "birth_overlap", "born"),
    [(IOU_08, 0.7, False), (IOU_05, 0.7, True), (IOU_08, 1.0, True)],
)
def test_birth_overlap_iou(second, birth_overlap, born):
    assert birth_run(second, birth_overlap=birth_overlap) == ([1, 2] if born else [1])


def test_birth_overlap_diou():
    track = np.array([box(100)])
    # IOU_08: centres (125, 120) and (125, 125): 25 over the enclosing 50 x 50's 5000:
    # DIoU 0.8 - 0.005 = 0.795. IOU_015: centres 21.25 apart: 451.5625 / 5000 = 0.0903:
    # DIoU 0.15 - 0.0903 = 0.0597.
    np.testing.assert_allclose(
        1 - diou_distance(np.array([IOU_08, IOU_015]), track), [[0.795], [0.15 - 0.0903125]]
    )
    # 0.797: IoU 0.8 blocks the birth, DIoU 0.795 does not.
    assert birth_run(IOU_08, birth_overlap=0.797) == [1]
    assert birth_run(IOU_08, birth_overlap=0.797, birth_overlap_metric="diou") == [1, 2]
    # PineSORT's 0.1: IoU 0.15 blocks, DIoU 0.06 does not; DIoU 0.795 blocks.
    assert birth_run(IOU_015, birth_overlap=0.1) == [1]
    assert birth_run(IOU_015, birth_overlap=0.1, birth_overlap_metric="diou") == [1, 2]
    assert birth_run(IOU_08, birth_overlap=0.1, birth_overlap_metric="diou") == [1]


# ---------------------------------------------------------------- 8. occlusion
OCCLUSION = {
    "occlusion_cover": 0.7,
    "occlusion_frames": 10,
    "occlusion_window": 40,
    "occlusion_rollback": 5,
    "occlusion_damping": 0.89,
    "occlusion_enlarge": 1.1,
}
LEAF = [150.0, 80.0, 300.0, 170.0]  # a big static occluder (track 2)


def occlusion_start(occluder=LEAF, **changes):
    """Track 1 moves right 10 px a frame for 8 frames next to a static track 2; returns the
    tracker after frame 8 and the scene of frame 9 (A's detection gone, B's there)."""
    tracker = CropTrack(cfg(**{**OCCLUSION, **changes}))
    for frame in range(1, 9):
        out = tracker.update(dets(box(100 + 10 * (frame - 1)), occluder))
        assert ids(out) == [1, 2]
    return tracker, dets(occluder)


def test_occluded_track_rolls_back_damps_and_grows_once():
    tracker, hidden = occlusion_start()
    t = tracker.tracks
    a = row_of(tracker, 1)
    assert t.velocities.shape == (2, 5, 4) and t.length[a] == 7
    mean8 = t.mean[a].copy()
    rollback = t.velocities[a, 0].copy()  # the velocity after the update 5 updates ago
    np.testing.assert_allclose(t.velocities[a, -1], mean8[4:])  # the newest is the current
    assert not np.allclose(rollback, mean8[4:])  # the track was still speeding up then

    tracker.update(hidden)  # frame 9
    t = tracker.tracks
    predicted = mean8[:4] + mean8[4:]  # constant velocity, before the occlusion is seen
    box9 = kalman.xyah_to_xyxy(predicted[None])
    assert coverage(box9, np.array([LEAF]))[0, 0] > 0.7
    assert t.occluded_at[a] == 9 and t.last_occluded[a] == 9
    assert t.state[a] == TRACKED
    np.testing.assert_allclose(t.mean[a, :3], predicted[:3])
    np.testing.assert_allclose(t.mean[a, 3], predicted[3] * 1.1)
    np.testing.assert_allclose(t.mean[a, 4:], rollback * 0.89)
    assert t.occluded_at[row_of(tracker, 2)] == 0  # the occluder is matched

    mean9 = t.mean[a].copy()
    tracker.update(hidden)  # frame 10: still occluded, enlarged and damped only once
    np.testing.assert_allclose(tracker.tracks.mean[a, 3], mean9[3] + mean9[7])
    np.testing.assert_allclose(tracker.tracks.mean[a, 4:], mean9[4:])


def test_occluded_track_stays_tracked_then_lost_then_kept_in_the_window():
    tracker, hidden = occlusion_start(track_buffer=3)
    states = {}
    for frame in range(9, 52):
        tracker.update(hidden)
        there = tracker.tracks.ids == 1
        states[frame] = int(tracker.tracks.state[there][0]) if there.any() else None
    # Tracked while frame - 9 < occlusion_frames (10): the 10 frames 9-18.
    assert all(states[f] == TRACKED for f in range(9, 19))
    # Lost from frame 19; past the 3-frame track buffer (frame 12) but within 40 frames of
    # the occlusion (frame 9 + 40 = 49) it is kept.
    assert all(states[f] == LOST for f in range(19, 50))
    assert states[50] is None and states[51] is None


def test_uncovered_track_is_not_occluded():
    # The occluder covers ~half of the track's predicted box: lost at once, removed after
    # the 3-frame buffer (last matched in frame 8: removed in frame 12).
    half = [205.0, 100.0, 255.0, 150.0]
    tracker, hidden = occlusion_start(occluder=half, track_buffer=3)
    t = tracker.tracks
    a = row_of(tracker, 1)
    predicted = kalman.xyah_to_xyxy((t.mean[a, :4] + t.mean[a, 4:])[None])
    assert 0.3 < coverage(predicted, np.array([half]))[0, 0] < 0.7
    mean8 = t.mean[a].copy()
    tracker.update(hidden)
    t = tracker.tracks
    assert t.occluded_at[a] == 0 and t.state[a] == LOST
    np.testing.assert_allclose(t.mean[a, 4:7], mean8[4:7])  # no roll-back, no damping
    for _ in range(10, 12):
        tracker.update(hidden)
    assert 1 in tracker.tracks.ids
    tracker.update(hidden)  # frame 12: 12 - 8 > 3
    assert 1 not in tracker.tracks.ids


def test_without_occlusion_a_covered_track_is_lost_and_removed():
    tracker, hidden = occlusion_start(occlusion_cover=1.0, track_buffer=3)
    assert tracker.tracks.velocities.shape == (2, 0, 4)  # no history kept
    tracker.update(hidden)
    assert tracker.tracks.state[row_of(tracker, 1)] == LOST
    for _ in range(10, 13):
        tracker.update(hidden)
    assert 1 not in tracker.tracks.ids


# ---------------------------------------------------------------- 9. track_flow
class StubFlow:
    """Dense flow stand-in: each track's shift is `next` (or zero); records the boxes."""

    def __init__(self):
        self.next = None
        self.boxes = []

    def reset(self):
        pass

    def shifts(self, frame, boxes):
        self.boxes.append(np.array(boxes))
        if self.next is None:
            return np.zeros((len(boxes), 2))
        return np.asarray(self.next, float)


@pytest.fixture
def flow_tracker(monkeypatch):
    """A track_flow tracker whose flow is a StubFlow (DenseFlow is not built)."""
    fake = types.ModuleType("croptrack.cmc.flow")
    fake.DenseFlow = StubFlow
    monkeypatch.setitem(sys.modules, "croptrack.cmc.flow", fake)
    tracker = CropTrack(
        TrackerConfig(track_flow=True, camera_motion="none", appearance_metric="none")
    )
    tracker.motion.flow = StubFlow()
    return tracker


def test_track_flow_moves_centres_by_the_flow(flow_tracker):
    tracker = flow_tracker
    image = np.zeros((480, 640, 3), np.uint8)
    for frame in range(1, 6):  # both move 10 px a frame: the flow (0) is all that moves them
        tracker.update(dets(box(100 + 10 * frame), box(300 + 10 * frame)), frame=image)
    before = tracker.tracks.mean.copy()
    assert (before[:, 4] > 1.0).all()  # the updates left each some velocity of its own
    tracker.motion.flow.next = [[3.0, -2.0], [-5.0, 7.0]]
    tracker.update(dets(), frame=image)
    after = tracker.tracks.mean
    # The flow got the boxes as they were before the prediction.
    np.testing.assert_allclose(tracker.motion.flow.boxes[-1], kalman.xyah_to_xyxy(before))
    np.testing.assert_allclose(after[:, :2], before[:, :2] + tracker.motion.flow.next)
    np.testing.assert_allclose(after[:, 4:6], 0.0)  # no velocity of their own added
    np.testing.assert_allclose(after[:, 2:4], before[:, 2:4] + before[:, 6:8])


def test_track_flow_without_frames_falls_back_to_velocity(flow_tracker, caplog):
    tracker = flow_tracker
    caplog.set_level(logging.INFO, logger="croptrack.tracker")
    for frame in range(1, 9):
        tracker.update(dets(box(100 + 10 * frame)))
    before = tracker.tracks.mean.copy()
    assert before[0, 4] > 5.0  # it learnt the box's velocity
    tracker.update(dets())
    np.testing.assert_allclose(tracker.tracks.mean[:, :2], before[:, :2] + before[:, 4:6])
    assert tracker.motion.flow.boxes == []  # never asked
    said = [r for r in caplog.records if "needs frames" in r.getMessage()]
    assert len(said) == 1 and said[0].name == "croptrack.tracker"


def test_track_flow_needs_motion_camera_none():
    with pytest.raises(ConfigError, match="motion.camera"):
        TrackerConfig(track_flow=True)
    with pytest.raises(ConfigError, match="motion.camera"):
        TrackerConfig(track_flow=True, camera_motion="detections")


# ---------------------------------------------------------------- 10. frame estimators
@pytest.mark.parametrize("name", ["orb", "sparse-flow", "agrisort-flow"])
def test_frame_estimators_without_frames_say_so_once(name, caplog):
    caplog.set_level(logging.INFO)
    camera = get_camera_motion(name)
    boxes = dets(box(100), box(300))
    tracks = boxes[:, :4].copy()
    assert camera.estimate(None, boxes, tracks) is None
    assert camera.estimate(None, boxes, tracks) is None
    said = [r for r in caplog.records if "needs frames and got none" in r.getMessage()]
    assert len(said) == 1


# ---------------------------------------------------------------- 11-12. the four presets
@pytest.mark.parametrize(
    ("name", "expected"),
    [
        (
            "agrisort",
            {
                "min_hits": 4,
                "motion_model": "position",
                "output_box": "kalman",
                "camera_motion": "agrisort-flow",
                "track_buffer": 10,
                "first_iou_thresh": 0.7,
                "unconfirmed_buffer": 10,
            },
        ),
        (
            "pinesort",
            {
                "leftover_thresh": 0.9,
                "birth_overlap": 0.1,
                "birth_overlap_metric": "diou",
                "camera_motion": "orb",
                "track_high_thresh": 0.4,
                "track_low_thresh": 0.3,
                "track_buffer": 5,
            },
        ),
        (
            "ntrack",
            {
                "motion_model": "flow",
                "camera_motion": "none",
                "lost_motion": "neighbours",
                "new_track_thresh": 0.7,
                "track_buffer": 60,
                "fuse_score_first": True,
                "output_box": "kalman",
            },
        ),
        (
            "fasttracker",
            {
                "occlusion_cover": 0.7,
                "occlusion_damping": 0.89,
                "occlusion_enlarge": 1.1,
                "occlusion_window": 40,
                "miss_grace": 2,
                "birth_overlap": 0.7,
                "first_iou_thresh": 0.85,
                "fuse_score_first": False,
            },
        ),
    ],
)
def test_method_presets_load_with_their_values(name, expected):
    config = TrackerConfig.preset(name)
    assert {k: getattr(config, k) for k in expected} == expected
    assert config.appearance_metric == "none"  # all four are motion only


def moving_scene(n_frames=30, seed=0):
    """Five 60 x 60 boxes moving 3 px a frame right (and 1 down), 1 px noise, all seen."""
    rng = np.random.default_rng(seed)
    start = np.array([[50, 50], [200, 60], [350, 40], [100, 250], [300, 260]], float)
    for f in range(n_frames):
        xy = start + [3.0 * f, 1.0 * f] + rng.normal(0, 1.0, size=start.shape)
        boxes = np.column_stack([xy, xy + 60.0])
        yield dets(*boxes, score=rng.uniform(0.8, 0.95, size=5))


@pytest.mark.parametrize("name", METHODS)
def test_method_presets_keep_ids_on_a_moving_scene(name):
    tracker = CropTrack(TrackerConfig.preset(name))
    given: dict[int, set[int]] = {}
    shown_from = {}
    for f, d in enumerate(moving_scene(), start=1):
        out = tracker.update(d, frame=None)  # frames=None: motion only
        assert out.shape[1] == 8 and np.isfinite(out).all()
        for row in out:
            given.setdefault(int(row[7]), set()).add(int(row[4]))
            shown_from.setdefault(int(row[7]), f)
    assert sorted(given) == [0, 1, 2, 3, 4]
    assert all(len(v) == 1 for v in given.values())
    assert len(set().union(*given.values())) == 5
    assert set(shown_from.values()) == {1}  # born in frame 1: shown at once


def test_method_presets_are_accepted_by_the_runner():
    assert check_trackers(METHODS) == list(METHODS)
    ctx = SequenceContext("seq", 10.0, 640, 480)
    for name in METHODS:
        tracker = make_tracker(name, ctx)
        assert isinstance(tracker, CropTrack)
        assert tracker.config == TrackerConfig.preset(name).replace(frame_rate=10.0)


# ---------------------------------------------------------------- 13. defaults unchanged
@pytest.mark.parametrize("config", [TrackerConfig(), TrackerConfig.preset("croptrack")])
def test_defaults_leave_the_new_mechanisms_off(config):
    default = config == TrackerConfig()
    # the default shows an id from its third match, then from its birth (backfill)
    assert (config.min_hits, config.backfill) == ((3, True) if default else (2, False))
    assert config.leftover_thresh == 0.0
    assert config.occlusion_cover == 1.0
    assert config.birth_overlap == 1.0
    assert config.miss_grace == 0
    # the default's one departure among them (README): new tracks wait 2 frames
    assert config.unconfirmed_buffer == (2 if default else 0)
    assert config.motion_model == "velocity"
