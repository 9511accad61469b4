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
    Stage,
    UnconfirmedPass,
    stage_names,
    stages_for,
)


def kinds(config: TrackerConfig) -> list[type]:
    return [type(stage) for stage in stages_for(config)]


def test_each_preset_is_a_composition_of_stages():
    assert kinds(TrackerConfig()) == [FirstAssociation, AppearanceReid, LowScore, LoosePass]
    assert kinds(TrackerConfig.preset("bytetrack")) == [FirstAssociation, LowScore, UnconfirmedPass]
    assert kinds(TrackerConfig.preset("pinesort"))[-1] is Leftover


def test_a_presets_stages_are_registered_names_in_the_order_they_run():
    assert stage_names(TrackerConfig()) == ("first", "appearance", "low-score", "loose")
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
