"""Motion models (croptrack.motion): each predicts the box it should, chosen by its name."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig, kalman
from croptrack.errors import ConfigError
from croptrack.motion import MOTION_MODELS, build_motion_model, motion_model_names
from croptrack.motion.constant_position import ConstantPosition
from croptrack.motion.constant_velocity import ConstantVelocity
from croptrack.motion.dense_flow import DenseFlowMotion
from croptrack.tracks import Tracks, TrackState

# A 20 x 40 box centred on (100, 50), moving 2 px right and 1 px up a frame, growing 0.5 px.
MEAN = [100.0, 50.0, 0.5, 40.0, 2.0, -1.0, 0.0, 0.5]
QUIET = {"camera_motion": "none", "noise_adaptation": 0.0}


def one_track(mean: list[float], state: TrackState = TrackState.TRACKED) -> Tracks:
    empty = Tracks.empty(1)
    columns = {
        f.name: np.zeros((1, *getattr(empty, f.name).shape[1:]), getattr(empty, f.name).dtype)
        for f in dataclasses.fields(empty)
    }
    tracks = Tracks(**columns)
    tracks.mean = np.array([mean])
    tracks.cov = kalman.initiate(tracks.mean[:, :4])[1]
    tracks.state[:] = state
    return tracks


def predicted_box(model, tracks: Tracks, frame=None) -> list[float]:
    model.predict(tracks, frame)
    return kalman.xyah_to_xyxy(tracks.mean)[0].tolist()


def test_constant_velocity_moves_the_box_by_its_velocity():
    # centre (102, 49), height 40.5, width 0.5 * 40.5 = 20.25
    box = predicted_box(ConstantVelocity(TrackerConfig(**QUIET)), one_track(MEAN))
    assert box == pytest.approx([91.875, 28.75, 112.125, 69.25])


def test_constant_velocity_stops_a_lost_tracks_growth():
    tracks = one_track(MEAN, TrackState.LOST)
    box = predicted_box(ConstantVelocity(TrackerConfig(**QUIET)), tracks)
    assert box == pytest.approx([92.0, 29.0, 112.0, 69.0])  # moved, height kept


def test_constant_position_keeps_the_box():
    box = predicted_box(ConstantPosition(TrackerConfig(**QUIET)), one_track(MEAN))
    assert box == pytest.approx([90.0, 30.0, 110.0, 70.0])


def test_constant_position_has_a_covariance_of_its_own():
    """No velocity, no velocity variance: the position's variance grows by the position noise
    alone (h / 20 a frame: 40 / 20 = 2 px, variance 4), not by an unknown velocity's."""
    model = ConstantPosition(TrackerConfig(**QUIET))
    tracks = one_track([100.0, 50.0, 0.5, 40.0, 0.0, 0.0, 0.0, 0.0])
    tracks.mean, tracks.cov = model.initiate(np.array([[90.0, 30.0, 110.0, 70.0]]), tracks)
    start = tracks.cov[0, kalman.VAR, 0]  # (2 * 40 / 20) ** 2 = 16
    assert start == pytest.approx(16.0) and not tracks.cov[0, kalman.VEL_VAR].any()
    for _ in range(3):
        model.predict(tracks)
    assert tracks.cov[0, kalman.VAR, 0] == pytest.approx(16.0 + 3 * 4.0)  # 28
    assert not tracks.cov[0, kalman.COV].any() and not tracks.mean[0, 4:].any()


class ShiftBy:
    """A dense-flow stand-in: every track's centre moves by `shift`."""

    def __init__(self, shift):
        self.shift = np.asarray(shift, float)

    def shifts(self, frame, boxes):
        return np.tile(self.shift, (len(boxes), 1))

    def reset(self):
        pass


def test_dense_flow_moves_the_centre_by_the_flow_and_the_size_by_its_velocity():
    model = DenseFlowMotion(TrackerConfig(**QUIET))
    model.flow = ShiftBy([3.0, -2.0])
    box = predicted_box(model, one_track(MEAN), frame=np.zeros((8, 8, 3), np.uint8))
    # centre (103, 48), height 40.5, width 20.25
    assert box == pytest.approx([92.875, 27.75, 113.125, 68.25])


def test_the_registry_lists_the_three_models_and_the_config_builds_them():
    # the built-ins first, in this order; a user's model registers after them
    assert motion_model_names()[:3] == ("velocity", "position", "flow")
    for name, kind in [("velocity", ConstantVelocity), ("position", ConstantPosition)]:
        assert type(build_motion_model(TrackerConfig(motion_model=name))) is kind
    flow = build_motion_model(TrackerConfig(motion_model="flow", camera_motion="none"))
    assert type(flow) is DenseFlowMotion and type(flow.inner) is ConstantVelocity
    # the removed flat key track_flow is the model `flow`, which runs over velocity only
    old = build_motion_model(TrackerConfig(track_flow=True, camera_motion="none"))
    assert type(old) is DenseFlowMotion and type(old.inner) is ConstantVelocity
    with pytest.raises(ConfigError, match="track_flow is motion.model flow now"):
        TrackerConfig(track_flow=True, motion_model="position", **QUIET)


def test_an_unknown_motion_model_is_a_one_line_error():
    with pytest.raises(ConfigError) as exc:
        TrackerConfig(motion_model="wobble")
    message = str(exc.value)
    assert "\n" not in message and "motion.model" in message and "velocity" in message


class Drift(ConstantVelocity):
    """A plug-in model: every box drifts 5 px right a frame, whatever its own velocity."""

    def moving(self, tracks: Tracks, state: np.ndarray | None = None) -> np.ndarray:
        mean = super().moving(tracks, state)
        mean[:, 4] = 5.0
        return mean


def test_a_registered_motion_model_is_used_when_its_name_is_configured(monkeypatch):
    monkeypatch.setitem(MOTION_MODELS, "drift", Drift)  # the one registration line
    tracker = CropTrack(TrackerConfig(motion_model="drift", appearance_metric="none", **QUIET))
    assert isinstance(tracker.motion, Drift)
    tracker.update(np.array([[90.0, 30.0, 110.0, 70.0, 0.9]]))
    tracker.update(np.empty((0, 5)))  # missed: the prediction is all there is
    assert tracker.tracks.mean[0, 0] == pytest.approx(105.0)


def test_a_new_track_starts_with_its_measured_neighbours_velocity():
    model = ConstantVelocity(TrackerConfig(**QUIET))
    neighbour = one_track([100.0, 50.0, 0.5, 40.0, 30.0, -2.0, 0.0, 0.0])
    neighbour.activated[:], neighbour.det_index[:], neighbour.length[:] = True, 3, 2
    box = np.array([[190.0, 30.0, 210.0, 70.0]])
    assert model.initiate(box, neighbour)[0][0, 4:6].tolist() == [30.0, -2.0]
    # not matched this frame, or matched only once since its birth: no velocity to go by
    for column, value in (("det_index", -1), ("length", 1)):
        unmeasured = dataclasses.replace(neighbour, **{column: np.array([value])})
        assert not model.initiate(box, unmeasured)[0][0, 4:].any()
    paper = ConstantVelocity(TrackerConfig(**QUIET, **{"motion.birth_motion": "zero"}))
    assert not paper.initiate(box, neighbour)[0][0, 4:].any()


def _ids_of_a_late_fruit(birth_motion: str) -> set[int]:
    """Three fruit speed up by 5 px a frame to 35 px a frame (box side 40: consecutive boxes then
    IoU 5 / 75 = 0.07, under every IoU gate) with no camera estimate, so the tracks' velocities
    hold the motion; a fourth appears beside them in frame 12. The ids the fourth is shown with."""
    config = TrackerConfig(**QUIET, min_hits=1, **{"motion.birth_motion": birth_motion})
    tracker, ids, x = CropTrack(config), set(), 0.0
    for frame in range(1, 21):
        x += min(5.0 * frame, 35.0)
        xs = np.array([x, x, x] + ([x + 120.0] if frame >= 12 else []))
        ys = np.array([100.0, 200.0, 300.0, 400.0])[: len(xs)]
        boxes = np.column_stack([xs - 20, ys - 20, xs + 20, ys + 20, np.full(len(xs), 0.9)])
        rows = tracker.update(boxes)
        ids |= set(rows[rows[:, 7] == 3, 4].astype(int).tolist())
    return ids


def test_a_fruit_seen_late_moves_with_the_others_from_its_first_frame():
    # the three keep their ids 1-3 throughout; the fourth keeps id 4 only if it starts moving
    assert _ids_of_a_late_fruit("neighbours") == {4}
    assert len(_ids_of_a_late_fruit("zero")) > 1
