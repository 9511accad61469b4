"""Association stages (croptrack.stages): composed from the configuration, run in order."""

from __future__ import annotations

import numpy as np

from croptrack import CropTrack, TrackerConfig
from croptrack.association import no_matches
from croptrack.stages import (
    STAGES,
    AppearanceReid,
    FirstAssociation,
    Frame,
    Leftover,
    LoosePass,
    LowScore,
    MotionReid,
    Stage,
    UnconfirmedPass,
    _carried,
    stage_names,
    stages_for,
)


def kinds(config: TrackerConfig) -> list[type]:
    return [type(stage) for stage in stages_for(config)]


def test_each_preset_is_a_composition_of_stages():
    assert kinds(TrackerConfig()) == [
        FirstAssociation,
        AppearanceReid,
        LowScore,
        LoosePass,
        MotionReid,
    ]
    assert kinds(TrackerConfig.preset("bytetrack")) == [FirstAssociation, LowScore, UnconfirmedPass]
    assert kinds(TrackerConfig.preset("pinesort"))[-1] is Leftover


def test_a_presets_stages_are_registered_names_in_the_order_they_run():
    assert stage_names(TrackerConfig()) == (
        "first",
        "appearance",
        "low-score",
        "loose",
        "motion-reid",
    )
    assert stage_names(TrackerConfig.preset("croptrack")) == (
        "first",
        "appearance",
        "low-score",
        "unconfirmed",
    )
    assert stage_names(TrackerConfig.preset("pinesort")) == ("first", "low-score", "leftover")
    assert STAGES.names() == (
        "first",
        "appearance",
        "low-score",
        "loose",
        "motion-reid",
        "unconfirmed",
        "leftover",
    )
    assert "association stage 'x'" in STAGES.unknown("x")


class CountFree(Stage):
    """A plug-in stage: matches nothing, counts the high boxes every earlier stage left."""

    left: list[int] = []

    def match(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        self.left.append(len(frame.free_high()))
        return no_matches()


def test_a_registered_stage_runs_after_the_built_in_ones(monkeypatch):
    monkeypatch.setitem(STAGES, "count-free", CountFree)  # the one registration line
    monkeypatch.setattr(CountFree, "left", [])
    config = TrackerConfig(camera_motion="none", appearance_metric="none")
    assert stage_names(config)[-1] == "count-free"
    tracker = CropTrack(config)
    box = np.array([[10.0, 10.0, 50.0, 90.0, 0.9]])
    for _ in range(3):
        tracker.update(box)
    assert CountFree.left == [1, 0, 0]  # a new track in frame 1; then the track took its box


def test_a_detection_updates_at_most_one_track_whatever_the_stages():
    # The loose pass and ByteTrack's unconfirmed step both on (no preset has both): a box the
    # loose pass took is no longer free for the unconfirmed step.
    config = TrackerConfig(unconfirmed_first=False, camera_motion="none", appearance_metric="none")
    rng = np.random.default_rng(0)
    shared = 0
    for _ in range(40):
        tracker = CropTrack(config)
        centres, velocity = rng.uniform(0, 200, (6, 2)), rng.normal(0, 8, (6, 2))
        for frame in range(30):
            c = centres + velocity * frame + rng.normal(0, 6, (6, 2))
            boxes = np.column_stack([c - 15, c + 15, rng.uniform(0.5, 1, 6)])
            rows = tracker.update(boxes[rng.random(6) < 0.8])[:, 7]
            rows = rows[rows >= 0]
            shared += len(rows) - len(np.unique(rows))
    assert shared == 0


def _hidden_fruit(
    tracker: CropTrack,
    back: tuple[float, float],
    side: float = 40.0,
    features: bool = False,
    speed: float = 10.0,
) -> list:
    """Ids a tracker gives a fruit moving +10 px a frame for 10 frames, hidden 15 frames, then
    seen again at `back` (its centre in frame 26) with box side `side`: one id per frame seen.
    `features`: each frame's box with a feature unlike every other frame's."""
    ids, basis = [], np.eye(32)
    for frame in range(1, 31):
        if 10 < frame <= 25:
            tracker.update(np.empty((0, 5)))
            continue
        if frame <= 10:
            cx, cy, s = 100.0 + speed * frame, 200.0, 40.0
        else:
            cx, cy, s = back[0] + speed * (frame - 26), back[1], side
        box = np.array([[cx - s / 2, cy - s / 2, cx + s / 2, cy + s / 2, 0.9]])
        rows = tracker.update(box, basis[frame : frame + 1] if features else None)
        ids += rows[:, 4].astype(int).tolist()
    return ids


def test_without_features_a_lost_track_is_re_identified_by_motion_alone():
    # Hidden 15 frames (last matched in frame 10), the fruit comes back 1.4 box sides (56 px)
    # beyond where its +10 px a frame puts it (x 360): no IoU is left with the prediction,
    # but 1.4 <= gate 1.0 + 0.05 * 16 frames lost = 1.8.
    config = TrackerConfig(camera_motion="none", min_hits=1)
    assert set(_hidden_fruit(CropTrack(config), back=(416.0, 200.0))) == {1}
    # the paper's tracker (no motion re-identification) starts a new track
    paper = config.replace(motion_reid=None)
    assert set(_hidden_fruit(CropTrack(paper), back=(416.0, 200.0))) == {1, 2}
    # 2.0 box sides off (80 px): outside the gate; twice the side: not the same fruit
    assert set(_hidden_fruit(CropTrack(config), back=(440.0, 200.0))) == {1, 2}
    assert set(_hidden_fruit(CropTrack(config), back=(416.0, 200.0), side=80.0)) == {1, 2}
    # an object moving 2 px a frame (0.05 box sides, below min_speed 0.1: someone walking under
    # a still camera) that vanished is taken for gone: back 1.4 sides beyond, a new id
    assert set(_hidden_fruit(CropTrack(config), back=(208.0, 200.0), speed=2.0)) == {1, 2}
    slow = config.replace(**{"motion_reid.min_speed": 0.0})
    assert set(_hidden_fruit(CropTrack(slow), back=(208.0, 200.0), speed=2.0)) == {1}


def _carried_fruit(shift: float, hidden: int = 15, beyond: float = 56.0) -> set[int]:
    """Ids of a fruit that stands still in the field while the camera moves it `shift` px a
    frame (the warp given to `update`, as odometry would): seen in frames 1-10 (box side 40),
    hidden `hidden` frames, then seen `beyond` px past where the camera put it."""
    tracker = CropTrack(TrackerConfig(camera_motion="none", min_hits=1))
    warp = np.array([[1.0, 0.0, shift], [0.0, 1.0, 0.0]])
    ids: set[int] = set()
    for frame in range(1, 31):
        cx = 100.0 + shift * frame + (beyond if frame > 10 + hidden else 0.0)
        box = np.array([[cx - 20, 180.0, cx + 20, 220.0, 0.9]])
        seen = not 10 < frame <= 10 + hidden
        rows = tracker.update(box if seen else np.empty((0, 5)), warp=warp)
        ids |= set(rows[:, 4].astype(int).tolist())
    return ids


def test_a_fruit_the_camera_moves_is_re_identified_though_it_stands_still():
    # The camera's warp moves the prediction, so the filter's own velocity stays near 0 (under
    # min_speed 0.1). 12 px a frame is 0.3 box sides a frame in the image, over image_speed
    # 0.2: the fruit keeps its id (1.4 sides <= gate 1.0 + 0.05 * 16 frames lost = 1.8).
    assert _carried_fruit(12.0) == {1}
    # 6 px a frame (0.15 box sides) is a camera too slow to say the object stood still
    assert _carried_fruit(6.0) == {1, 2}
    # 42 px past (1.05 sides, no IoU with a 40 px box) after one frame missed (2 frames from
    # its last match, under carried_min_lost 3): another object; after two missed (3 frames,
    # gate 1.15), the fruit
    assert _carried_fruit(12.0, hidden=1, beyond=42.0) == {1, 2}
    assert _carried_fruit(12.0, hidden=2, beyond=42.0) == {1}


def test_the_camera_carries_each_centre_by_its_warp():
    centres = np.array([[100.0, 50.0], [0.0, 0.0]])
    shift = np.array([[1.0, 0.0, 5.0], [0.0, 1.0, -3.0], [0.0, 0.0, 1.0]])
    assert np.allclose(_carried(shift, centres), [[5.0, -3.0], [5.0, -3.0]])
    # a zoom x2 about the origin moves (100, 50) to (200, 100), the origin nowhere
    assert np.allclose(_carried(np.diag([2.0, 2.0, 1.0]), centres), [[100, 50], [0, 0]])
    # projective depth 1 + 0.01 x: (100, 0) goes to (50, 0); (-200, 0), at depth -1, is beyond
    # the horizon and is not moved
    horizon = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.01, 0.0, 1.0]])
    points = np.array([[100.0, 0.0], [-200.0, 0.0]])
    assert np.allclose(_carried(horizon, points), [[-50.0, 0.0], [0.0, 0.0]])
    assert np.allclose(_carried(None, centres), 0.0)


def test_with_features_motion_re_identification_leaves_it_to_appearance():
    # the same return as above, but with features, which say another object: a new track
    config = TrackerConfig(camera_motion="none", min_hits=1)
    assert set(_hidden_fruit(CropTrack(config), (416.0, 200.0), features=True)) == {1, 2}
