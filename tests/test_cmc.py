"""Camera-motion compensation: the detection-shift estimator, the registry, the tracker seam."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.cmc import as_homography, camera_motion_names, get_camera_motion
from croptrack.cmc.detections import DetectionShift
from croptrack.errors import ConfigError


def _boxes(centres, size=40.0):
    c = np.asarray(centres, dtype=float)
    return np.column_stack([c - size / 2, c + size / 2])


def _dets(boxes, score=0.9):
    return np.column_stack([boxes, np.full(len(boxes), score)])


def _scattered(n, seed=0):
    return np.random.default_rng(seed).uniform(50, 900, (n, 2))


def test_recovers_a_common_shift_within_noise():
    centres = _scattered(20)
    tracks = _boxes(centres)
    noise = np.random.default_rng(1).normal(0, 2.0, (20, 4))
    est = DetectionShift(prior_weight=0.0)  # the vote and refinement alone
    warp = est.estimate(None, _dets(_boxes(centres + [30, -12]) + noise), tracks)
    # The median of 20 inliers with 2 px box noise (centre noise 1.4 px): within 1.5 px.
    assert warp[:2, :2].tolist() == [[1, 0], [0, 1]]
    assert np.linalg.norm(warp[:2, 2] - [30, -12]) < 1.5


def test_inliers_a_fraction_of_a_box_off_do_not_move_the_shift():
    # 6 boxes moved exactly by (30, -12), 2 more by a further 10 px (a quarter of a 40 px box,
    # inside the 0.3-box tolerance: a jittered box, an object walking on its own). The mean
    # of the 8 inliers would be 2.5 px off; their median is the camera's shift.
    centres = _scattered(8)
    moved = centres + [30, -12]
    moved[:2, 0] += 10
    est = DetectionShift(prior_weight=0.0)  # the vote and refinement alone
    warp = est.estimate(None, _dets(_boxes(moved)), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [30, -12], atol=1e-9)


@pytest.mark.parametrize("n_dets", [0, 1, 2])
def test_too_few_boxes_give_no_estimate(n_dets):
    centres = _scattered(5)
    est = DetectionShift()
    assert est.estimate(None, _dets(_boxes(centres[:n_dets] + 20)), _boxes(centres)) is None
    assert est.estimate(None, _dets(_boxes(centres)), _boxes(centres[:n_dets])) is None


def test_all_new_boxes_and_a_frame_of_outliers_give_no_estimate():
    tracks = _boxes(_scattered(12, seed=0))
    est = DetectionShift()
    assert est.estimate(None, _dets(_boxes(_scattered(12, seed=5))), tracks) is None
    far = _boxes(_scattered(12, seed=0) + 2000)  # every box beyond the search radius
    assert est.estimate(None, _dets(far), tracks) is None


def test_outliers_do_not_pull_the_shift():
    centres = _scattered(15)
    moved = _boxes(centres + [25, 10])
    outliers = _boxes(_scattered(10, seed=9))  # false boxes: a third of the frame
    est = DetectionShift(prior_weight=0.0)  # the vote and refinement alone
    warp = est.estimate(None, _dets(np.vstack([moved, outliers])), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [25, 10], atol=1e-9)


def test_holds_the_last_motion_then_gives_up():
    centres = _scattered(10)
    est = DetectionShift(hold=2, prior_weight=0.0)
    assert est.estimate(None, _dets(_boxes(centres + [15, 0])), _boxes(centres)) is not None
    empty = np.empty((0, 5))
    for _ in range(2):  # two frames without boxes: the camera keeps moving by (15, 0)
        np.testing.assert_allclose(est.estimate(None, empty, _boxes(centres))[:2, 2], [15, 0])
    assert est.estimate(None, empty, _boxes(centres)) is None
    est.reset()
    assert est.estimate(None, empty, _boxes(centres)) is None


def test_ties_on_a_regular_row_go_to_the_shift_nearest_the_last_one():
    # A row of look-alikes 100 px apart moved by 30 px: shifts of 30 and of 30 - 100 explain
    # all but one box; the search starts at the last motion (35), so 30 wins.
    centres = np.column_stack([np.arange(10) * 100.0 + 100, np.full(10, 300.0)])
    est = DetectionShift(prior_weight=0.0)
    est.remember(np.array([35.0, 0.0]))
    warp = est.estimate(None, _dets(_boxes(centres + [30, 0])), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [30, 0])


def test_a_shift_far_from_the_last_one_needs_more_votes():
    # 8 tracks moved by (30, 0); 6 detections say (30, 0), and 7 false ones, placed 100 px to the
    # left of 7 of the tracks, say (-70, 0): 7 votes against 6. The search starts at the last
    # shift (30, 0) with a radius of 4 box sizes (160 px): (-70, 0) lies 100 px away and loses
    # 3 * (100 / 160)^2 = 1.17 votes, so (30, 0) wins with 6 against 5.83. Without the penalty
    # the alias wins.
    centres = np.column_stack([np.arange(8) * 300.0 + 100, np.full(8, 300.0)])
    true = _boxes(centres[:6] + [30, 0])
    alias = _boxes(centres[1:] + [-70, 0])
    dets = _dets(np.vstack([true, alias]))
    for penalty, expected in ((3.0, [30, 0]), (0.0, [-70, 0])):
        est = DetectionShift(prior_weight=0.0, jump_penalty=penalty, min_fraction=0.0)
        est.remember(np.array([30.0, 0.0]))
        warp = est.estimate(None, dets, _boxes(centres))
        np.testing.assert_allclose(warp[:2, 2], expected)


def test_each_tracks_pair_nearest_the_last_shift_is_a_hypothesis():
    # 10 tracks in a row 100 px apart, all moved by (20, 0), the last shift (18, 0). Within the
    # window (4 box sides, 160 px) each track pairs with its own box (20), and its neighbours'
    # (-80, 120): 28 pairs. A stride of one hypothesis takes the first pair only, track 0 with
    # the first box, which is track 1's: (120, 0), on which 9 tracks agree; it would give
    # (9 * 120 + 3 * 18) / 12 = 94.5. Each track's pair nearest (18, 0) is a hypothesis too:
    # (20, 0) gets all 10, and the estimate is (10 * 20 + 3 * 18) / 13.
    centres = np.column_stack([np.arange(10) * 100.0 + 100, np.full(10, 300.0)])
    moved = np.roll(centres + [20, 0], -1, axis=0)  # track 1's box first
    est = DetectionShift(max_hypotheses=1)
    est.remember(np.array([18.0, 0.0]))
    warp = est.estimate(None, _dets(_boxes(moved)), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [254 / 13, 0])


def test_the_last_shift_weighs_as_prior_weight_more_inliers():
    # 10 tracks agree on (30, 0); the last shift (20, 6) counts as 3 more: (300 + 60) / 13 and
    # 18 / 13. With 4 agreeing tracks it pulls harder: (120 + 60) / 7.
    centres = _scattered(10)
    est = DetectionShift()
    est.remember(np.array([20.0, 6.0]))
    warp = est.estimate(None, _dets(_boxes(centres + [30, 0])), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [360 / 13, 18 / 13])
    est.remember(np.array([20.0, 6.0]))
    warp = est.estimate(None, _dets(_boxes(centres[:4] + [30, 0])), _boxes(centres[:4]))
    np.testing.assert_allclose(warp[:2, 2], [180 / 7, 18 / 7])
    est.reset()  # no last motion to weigh: the boxes' own (30, 0); then 34 against it: 430 / 13
    warp = est.estimate(None, _dets(_boxes(centres + [30, 0])), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [30, 0])
    warp = est.estimate(None, _dets(_boxes(centres + [34, 0])), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [(340 + 90) / 13, 0])


def test_the_prior_weighs_the_same_at_every_frame_rate():
    # 3 inliers' worth at 5 fps too: (10 * 30 + 3 * 20) / 13. Weighed less at low frame rates,
    # the vote lost its anchor among noisy boxes (aiwei_1 level A, 15 fps).
    centres = _scattered(10)
    est = get_camera_motion("detections", 5.0)
    est.remember(np.array([20.0, 0.0]))
    warp = est.estimate(None, _dets(_boxes(centres + [30, 0])), _boxes(centres))
    np.testing.assert_allclose(warp[:2, 2], [360 / 13, 0])
    assert get_camera_motion("detections", 60.0).prior_weight == 3.0
    assert get_camera_motion("auto", 10.0).boxes.prior_weight == 3.0


@pytest.mark.parametrize(
    "options",
    [
        {"radius": 0},
        {"min_inliers": 0},
        {"hold": -1},
        {"min_fraction": 2.0},
        {"prior_weight": -1},
        {"jump_penalty": -0.5},
    ],
)
def test_estimator_options_are_validated(options):
    with pytest.raises(ConfigError, match="DetectionShift"):
        DetectionShift(**options)


def test_registry_and_config_validation():
    assert {"none", "detections", "sparse-flow", "orb", "auto"} <= set(camera_motion_names())
    assert get_camera_motion("none") is None
    with pytest.raises(ConfigError, match="camera motion"):
        get_camera_motion("gyro")
    with pytest.raises(ConfigError, match="motion.camera must be one of"):
        TrackerConfig(camera_motion="gyro")
    with pytest.raises(ValueError, match="warp= must be"):
        as_homography(np.eye(2))
    np.testing.assert_array_equal(as_homography([[1, 0, 3], [0, 1, 4]])[2], [0, 0, 1])


def _row_scene(step_px, n_frames=20, n_objects=8, size=40.0):
    """Static crops 150 px apart; the camera pans `step_px` per frame (a low frame rate)."""
    xs = np.arange(n_objects) * 150.0 + 100
    for f in range(n_frames):
        centres = np.column_stack([xs + 2000 - step_px * f, np.full(n_objects, 300.0)])
        yield _dets(_boxes(centres, size))


def _ids(config, scene, warps=None):
    """(ids output, rows output) over the scene."""
    tracker = CropTrack(config)
    ids, rows = set(), 0
    for f, dets in enumerate(scene):
        warp = None if warps is None else warps[f]
        out = tracker.update(dets, warp=warp)
        ids |= {int(i) for i in out[:, 4]}
        rows += len(out)
    return ids, rows


def test_low_frame_rate_pan_is_lost_by_the_old_gates_and_kept_with_camera_motion():
    # 60 px per frame with 40 px boxes: a prediction with the velocity it has never overlaps.
    # The old gates: every track is lost on frame 2 and every new one (born at rest) on its
    # second frame; lost tracks only catch the next crop of the row as it passes. 20 of 160.
    old = TrackerConfig.preset("croptrack")
    _, rows = _ids(old, _row_scene(60.0))
    assert rows <= 20
    # With the detections' common shift: one id per crop, every box of every frame.
    for config in (old.replace(camera_motion="detections"), TrackerConfig()):
        ids, rows = _ids(config, _row_scene(60.0))
        assert len(ids) == 8 and rows == 160


def test_a_given_warp_is_applied_before_association():
    old = TrackerConfig.preset("croptrack")
    warps = [None] + [np.array([[1.0, 0, -60.0], [0, 1.0, 0]])] * 19  # odometry
    assert _ids(old, _row_scene(60.0), warps) == ({1, 2, 3, 4, 5, 6, 7, 8}, 160)
    tracker = CropTrack(old)
    tracker.update(next(_row_scene(60.0)))
    before = tracker.tracks.mean[:, :2].copy()
    tracker.update(np.empty((0, 5)), warp=np.array([[1.0, 0, 7.0], [0, 1.0, -3.0]]))
    np.testing.assert_allclose(tracker.tracks.mean[:, :2], before + [7.0, -3.0])
