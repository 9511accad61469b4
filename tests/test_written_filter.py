"""The written box's own filter (motion.output_noise_min): the constant-velocity model keeps a
second estimate of each track on the same detections, whose process noise may fall lower than
the association's, and writes its box; the association never sees it."""

from __future__ import annotations

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.errors import ConfigError
from croptrack.motion import build_motion_model
from croptrack.motion.constant_velocity import ConstantVelocity
from croptrack.tracks import Tracks

ONE_FILTER = {"motion.output_noise_min": 0.5}  # = noise_scale_min: the association's box


def jittered_walk(frames: int = 120) -> list[np.ndarray]:
    """One 20 x 40 box moving 3 px right a frame, its detection 4 px left and right in turn."""
    out = []
    for f in range(frames):
        x = 100.0 + 3.0 * f + (4.0 if f % 2 else -4.0)
        out.append(np.array([[x - 10.0, 40.0, x + 10.0, 80.0, 0.9]]))
    return out


def centre_errors(tracker: CropTrack, frames: list[np.ndarray]) -> tuple[float, float]:
    """Mean |x error| of the written box's centre and of the association's state, frames 60 on
    (the noise scales have long reached their floors)."""
    written, association = [], []
    for f, dets in enumerate(frames):
        out = tracker.update(dets)
        if f >= 60:
            truth = 100.0 + 3.0 * f
            written.append(abs((out[0, 0] + out[0, 2]) / 2 - truth))
            association.append(abs(tracker.tracks.mean[0, 0] - truth))
    return float(np.mean(written)), float(np.mean(association))


def test_a_jittered_box_is_written_from_the_filter_whose_noise_falls_lower():
    tracker = CropTrack(TrackerConfig(camera_motion="none", min_hits=1))
    written, association = centre_errors(tracker, jittered_walk())
    # innovations that alternate: each scale's log falls 0.1 a frame to its floor
    assert tracker.motion.noise.scale == pytest.approx(0.5)
    assert tracker.motion.out_noise.scale == pytest.approx(0.25)
    assert written < 0.7 * association  # 1.61 against 2.57 px of the 4 px jitter
    one = CropTrack(TrackerConfig(camera_motion="none", min_hits=1, **ONE_FILTER))
    alone, same = centre_errors(one, jittered_walk())
    assert one.motion.out_noise is None
    assert same == association and alone == pytest.approx(association)  # its own box written


def test_the_association_never_sees_the_written_filter():
    """Ids, matches and the association's states are those of a tracker with one filter."""
    rng = np.random.default_rng(3)
    starts = rng.uniform(50, 900, (12, 2))
    both = CropTrack(TrackerConfig(camera_motion="none"))
    one = CropTrack(TrackerConfig(camera_motion="none", **ONE_FILTER))
    differ = 0
    for f in range(60):
        centres = starts + f * np.array([2.0, -1.0]) + rng.normal(0, 2.0, starts.shape)
        keep = rng.random(len(centres)) > 0.1  # a missed box now and then
        dets = np.column_stack([centres - 15, centres + 15, rng.uniform(0.5, 1.0, len(centres))])
        a, b = both.update(dets[keep]), one.update(dets[keep])
        np.testing.assert_array_equal(a[:, 4:], b[:, 4:])  # ids, scores, classes, det rows
        np.testing.assert_array_equal(both.tracks.mean, one.tracks.mean)
        differ += int(not np.array_equal(a[:, :4], b[:, :4]))
    assert differ > 30  # once the two scales part (36 of the 60 frames): the other boxes


def test_a_track_found_again_writes_its_box_from_the_association_state():
    tracker = CropTrack(TrackerConfig(camera_motion="none", min_hits=1))
    frames = jittered_walk(40)
    for dets in frames[:30]:
        tracker.update(dets)
    t = tracker.tracks
    assert not np.allclose(t.out_mean, t.mean)
    tracker.update(np.empty((0, 5)))
    tracker.update(np.empty((0, 5)))  # two frames lost: each estimate coasts on its own
    tracker.update(frames[32])
    t = tracker.tracks
    np.testing.assert_array_equal(t.out_mean, t.mean)
    np.testing.assert_array_equal(t.out_cov, t.cov)


def test_the_camera_moves_both_estimates():
    model = ConstantVelocity(TrackerConfig(camera_motion="none"))
    tracks = Tracks.born(
        np.array([[90.0, 30.0, 110.0, 70.0, 0.9, 0.0]]),
        np.array([0]),
        *model.initiate(np.array([[90.0, 30.0, 110.0, 70.0]]), Tracks.empty(1)),
        first_id=1,
        frame_id=1,
        activated=True,
        n_prototypes=1,
        dim=0,
        history=0,
    )
    tracks.out_mean[:, 0] = 97.0  # the written estimate elsewhere
    shift = np.array([[1.0, 0.0, 10.0], [0.0, 1.0, -5.0], [0.0, 0.0, 1.0]])
    model.warp(tracks, shift)
    assert tracks.mean[0, :2].tolist() == pytest.approx([110.0, 45.0])
    assert tracks.out_mean[0, :2].tolist() == pytest.approx([107.0, 45.0])


def test_a_run_that_holds_results_back_smooths_the_written_filter():
    tracker = CropTrack(TrackerConfig(camera_motion="none"))
    tracker.hold_back(True)
    for dets in jittered_walk(20):
        tracker.update(dets)
    states, t = tracker.filter_states, tracker.tracks
    np.testing.assert_array_equal(states.mean, t.out_mean)
    assert not np.array_equal(states.mean, t.mean)


@pytest.mark.parametrize(
    "preset", ["croptrack", "bytetrack", "reference", "agrisort", "fasttracker", "ntrack"]
)
def test_the_paper_and_the_rebuilt_trackers_keep_one_filter(preset):
    """Their noise is not adapted (or their box is the detection's): nothing reads the field."""
    config = TrackerConfig.preset(preset)
    assert config.unread(["motion.output_noise_min"])
    model = build_motion_model(config)
    assert getattr(model, "inner", model).out_noise is None


def test_the_field_is_read_where_it_can_be_and_bounded():
    assert TrackerConfig().unread(["motion.output_noise_min"]) == []
    (why,) = TrackerConfig(**{"motion.output_box": "detection"}).unread(["motion.output_noise_min"])
    assert "motion.output_box kalman" in why
    (why,) = TrackerConfig(**{"motion.noise_adaptation": 0.0}).unread(["motion.output_noise_min"])
    assert "motion.noise_adaptation" in why
    for bad in (0.0, 1.5, "low"):
        with pytest.raises(ConfigError, match="output_noise_min"):
            TrackerConfig(**{"motion.output_noise_min": bad})
