"""ObjectCounter: the counting stage at the end of your own loop, fed the tracker's output frame
by frame (hand-built here: a panning camera over fruit, one hidden by a leaf)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from croptrack.counting import ObjectCounter, count_objects
from croptrack.errors import ConfigError

PAN = 10.0  # px per frame: the camera pans, the scene moves right in the image
SIDE = 40.0


def _box(frame: int, x0: float) -> list[float]:
    """x1, y1, x2, y2 of a fruit static in the scene at image x0 in frame 1 (centre y 300)."""
    x = x0 + PAN * (frame - 1)
    return [x - SIDE / 2, 300 - SIDE / 2, x + SIDE / 2, 300 + SIDE / 2]


# (image x in frame 1, class, {frame: the id the tracker gives it}); three neighbours seen
# throughout give the camera's path and the layout; the fruit at x 200 is hidden by a leaf in
# frames 31-70 (40 frames) and found again under a new id
FRUIT = [
    (100.0, 0, dict.fromkeys(range(1, 101), 10)),
    (300.0, 0, dict.fromkeys(range(1, 101), 11)),
    (500.0, 1, dict.fromkeys(range(1, 101), 12)),
    (200.0, 1, {**dict.fromkeys(range(1, 31), 1), **dict.fromkeys(range(71, 101), 2)}),
]
GLIMPSED = (700.0, {50: 0.9, 51: 0.95})  # a fruit the tracker never confirmed: two boxes


def _frames(glimpsed: bool = False):
    """(frame, tracks (M, 8), detections (N, 6)) of frames 1-100, as a loop would have them."""
    for frame in range(1, 101):
        dets, tracks = [], []
        for x0, cls, ids in FRUIT:
            if frame in ids:
                tracks.append([*_box(frame, x0), ids[frame], 0.9, cls, len(dets)])
                dets.append([*_box(frame, x0), 0.9, cls])
        x0, scores = GLIMPSED
        if glimpsed and frame in scores:
            dets.append([*_box(frame, x0), scores[frame], 0])
        yield frame, np.array(tracks).reshape(-1, 8), np.array(dets).reshape(-1, 6)


def test_a_fruit_hidden_40_frames_counts_once_at_the_end_of_the_loop() -> None:
    counter = ObjectCounter(frame_rate=30)
    for frame, tracks, _ in _frames():
        counter.update(tracks, frame=frame)
    objects = counter.objects()
    assert sorted(np.unique(objects[:, 1])) == [1, 10, 11, 12]  # id 2 is fruit 1 found again
    assert len(objects) == 4 * 100 - 40  # every row kept
    assert (objects[objects[:, 0] > 70][:, 1] != 2).all()
    assert counter.total == 4
    assert counter.counts() == {0: 2, 1: 2}
    assert counter.frame == 100
    slow = ObjectCounter(frame_rate=10)  # the same 40 frames are 4 s, beyond max_gap (2 s)
    for frame, tracks, _ in _frames():
        slow.update(tracks, frame=frame)
    assert slow.total == 5


def test_with_the_detections_a_fruit_the_tracker_never_confirmed_counts_too() -> None:
    with_dets, without = ObjectCounter(frame_rate=30), ObjectCounter(frame_rate=30)
    for frame, tracks, dets in _frames(glimpsed=True):
        with_dets.update(tracks, dets, frame)
        without.update(tracks)  # frames counted from 1 on
    assert without.total == 4
    assert with_dets.total == 5
    glimpsed = with_dets.objects()[~np.isin(with_dets.objects()[:, 1], [1, 10, 11, 12])]
    assert glimpsed[:, 0].tolist() == [50, 51]
    assert glimpsed[:, 6].tolist() == [0.9, 0.95]
    # an id the tracker never gave takes the commonest class of the tracker's ids (1: ids 1, 2
    # and 12 of 5)
    assert with_dets.counts() == {0: 2, 1: 3}


def test_the_counter_is_the_counting_stage_on_the_loops_rows() -> None:
    counter = ObjectCounter(frame_rate=30)
    rows, det_index, det_rows = [], [], []
    for frame, tracks, dets in _frames(glimpsed=True):
        counter.update(tracks, dets, frame)
        for x1, y1, x2, y2, tid, score, _, k in tracks:
            rows.append([frame, tid, x1, y1, x2 - x1, y2 - y1, score, -1, -1, -1])
            det_index.append(k)
        for x1, y1, x2, y2, score, _ in dets:
            det_rows.append([frame, -1, x1, y1, x2 - x1, y2 - y1, score, -1, -1, -1])
    expected = count_objects(
        np.array(rows),
        frame_rate=30,
        detections=np.array(det_rows),
        last_frame=100,
        det_index=np.array(det_index),
    )
    assert np.array_equal(counter.objects(), expected)


def test_empty_frames_and_reset() -> None:
    counter = ObjectCounter(frame_rate=30)
    counter.update(np.empty((0, 8)), np.empty((0, 6)))
    counter.update(np.empty((0, 8)), np.empty((0, 5)))
    assert counter.frame == 2
    assert counter.objects().shape == (0, 10)
    assert counter.total == 0 and counter.counts() == {}
    for frame, tracks, _ in _frames():
        counter.reset() if frame == 1 else None
        counter.update(tracks, frame=frame)
    assert counter.total == 4
    counter.reset()
    assert counter.frame == 0 and counter.total == 0
    counter.update(np.array([[10, 10, 50, 50, 1, 0.9, 0, -1]]), frame=1)  # after reset: frame 1
    assert counter.objects().shape == (1, 10)


def test_bad_input_gets_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="frame_rate must be a number > 0, got 0"):
        ObjectCounter(frame_rate=0)
    with pytest.raises(ConfigError, match="frame_rate"):
        ObjectCounter(frame_rate=float("nan"))
    counter = ObjectCounter(frame_rate=30)
    frames = _frames()
    frame, tracks, dets = next(frames)
    counter.update(tracks, dets, frame)
    with pytest.raises(ValueError, match="frame must be a whole number after 1, got 1"):
        counter.update(tracks, dets, 1)
    with pytest.raises(ValueError, match="frame 2: tracks must be \\(M, 8\\)"):
        counter.update(tracks[:, :6], dets, 2)
    with pytest.raises(ValueError, match="frame 2: detections given before but not now"):
        counter.update(tracks, None, 2)
    with pytest.raises(ValueError, match="frame 2: a track names detection 3 of 2"):
        counter.update(tracks, dets[:2], 2)
    with pytest.raises(ValueError, match="frame 2: detections must be \\(N, 5\\) or \\(N, 6\\)"):
        counter.update(tracks, dets[:, :4], 2)
    assert counter.frame == 1  # a refused frame is not counted
    fresh = ObjectCounter(frame_rate=30)
    fresh.update(tracks)
    with pytest.raises(ValueError, match="frame 2: detections given now but not before"):
        fresh.update(tracks, dets)


def test_with_the_frames_the_looks_decide_which_of_two_starts_continues_a_hidden_fruit() -> None:
    # a red fruit (id 1) at x 200 in frames 1-30, hidden 31-70; at frame 71 two tracks start
    # where it is expected: 2 exactly there but green, 3 8 px off (a fifth of a box) and red.
    # Ten neighbours, each a colour of its own, seen throughout. By position alone 2 continues
    # the fruit; given the frames, the counter sees that 3 looks like it and 2 does not.
    hues = [0, 60] + [20, 40, 80, 100, 120, 140, 160, 10, 30, 50]  # OpenCV hue, 0-180
    fruit = {10 + k: (100.0 + 200 * k, 2 + k, range(1, 101)) for k in range(10)}
    fruit |= {1: (200.0, 0, range(1, 31)), 2: (200.0, 1, range(71, 101))}
    fruit |= {3: (208.0, 0, range(71, 101))}
    by_position, by_looks = ObjectCounter(frame_rate=30), ObjectCounter(frame_rate=30)
    for frame in range(1, 101):
        hsv = np.zeros((600, 3100, 3), np.uint8)
        tracks, dets = [], []
        for tid, (x0, colour, frames) in fruit.items():
            if frame not in frames:
                continue
            x1, y1, x2, y2 = _box(frame, x0)
            hsv[int(y1) : int(y2), int(x1) : int(x2)] = (hues[colour], 255, 255)
            tracks.append([x1, y1, x2, y2, tid, 0.9, 0, len(dets)])
            dets.append([x1, y1, x2, y2, 0.9, 0])
        image = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
        tracks, dets = np.array(tracks), np.array(dets)
        by_position.update(tracks, dets, frame)
        by_looks.update(tracks, dets, frame, image)
    later = by_position.objects()[by_position.objects()[:, 0] >= 71]
    assert set(np.unique(later[:, 1])) >= {1, 3}  # 2 continues 1, by position
    seen = by_looks.objects()
    assert 3 not in seen[:, 1] and 2 in seen[:, 1]  # 3 is fruit 1; 2 another object
    ones = seen[(seen[:, 1] == 1) & (seen[:, 0] >= 71)]
    assert len(ones) == 30 and np.allclose(ones[:, 2], 208.0 + PAN * (ones[:, 0] - 1) - SIDE / 2)
    assert by_looks.total == by_position.total == 12
    with pytest.raises(ValueError, match="frame 101: an image weighs the detections' looks"):
        ObjectCounter(30).update(tracks, frame=101, image=image)
