"""Line and polygon counting on hand-made tracks: crossings checked by hand, both directions,
jitter on the line, a zone entered and left, a whole track file, bad --line/--zone values."""

from __future__ import annotations

import numpy as np
import pytest

from croptrack.counting import LineZone, PolygonZone, ZoneSpec, run_zones
from croptrack.counting.zones import frame_tracks, parse_line, parse_polygon, zone_specs
from croptrack.errors import ConfigError

# A horizontal line drawn left to right at y = 100, from x = 0 to x = 200: up is `in`.
START, END = (0.0, 100.0), (200.0, 100.0)


def box(top: float, track_id: int = 1, cls: int = 0, left: float = 10.0) -> list[float]:
    """One track row (x1, y1, x2, y2, id, score, cls, det) of a 10 x 20 box whose top is `top`."""
    return [left, top, left + 10, top + 20, track_id, 0.9, cls, 0]


def frame(*rows: list[float]) -> np.ndarray:
    return np.array(rows, dtype=np.float64).reshape(-1, 8)


def feed(zone: LineZone, tops: list[float], **kw: float) -> list[tuple[bool, bool]]:
    """(crossed in, crossed out) of one track at each top in turn."""
    return [tuple(m[0] for m in zone.update(frame(box(t, **kw)))) for t in tops]


def test_a_line_counts_up_as_in_and_down_as_out_by_hand() -> None:
    line = LineZone(START, END, min_frames=2)
    # id 1 (class 3) goes up: below (box 120-140), straddling (90-110: no side), above twice.
    assert feed(line, [120, 90, 60, 50], track_id=1, cls=3) == [
        (False, False),
        (False, False),
        (False, False),  # first frame above: not yet (min_frames 2)
        (True, False),  # second frame above: in
    ]
    # id 2 (class 5) goes down: above, then below twice.
    assert feed(line, [40, 130, 150], track_id=2, cls=5) == [
        (False, False),
        (False, False),
        (False, True),
    ]
    assert (line.in_count, line.out_count) == (1, 1)
    assert line.counts() == {"in": {3: 1}, "out": {5: 1}}
    # the ends swapped: the same moves count the other way round
    flipped = LineZone(END, START, min_frames=2)
    feed(flipped, [120, 90, 60, 50], track_id=1, cls=3)
    assert flipped.counts() == {"in": {}, "out": {3: 1}}


def test_a_line_drawn_top_to_bottom_counts_right_as_in() -> None:
    line = LineZone((100.0, 0.0), (100.0, 200.0))
    feed(line, [50, 50], left=70.0)  # x 70-80: left of the line
    assert line.update(frame(box(50, left=120.0)))[0].tolist() == [True]
    assert (line.in_count, line.out_count) == (1, 0)


def test_a_jitter_on_the_line_counts_once() -> None:
    # below, then the box jitters on the line: across (above), straddling, across, straddling...
    # (boxes 100-120 or 85-105 straddle y = 100: no side), ending above
    line = LineZone(START, END)  # the defaults: four corners, one observation
    crossed = feed(line, [130, 60, 85, 70, 90, 60, 85, 60])
    assert [k for k, c in enumerate(crossed) if any(c)] == [1]  # in once, at the first above
    assert (line.in_count, line.out_count) == (1, 0)


def test_a_noisy_anchor_jumping_across_counts_once_per_direction() -> None:
    # one anchor (the centre) jumps across the line and back on every frame after crossing up
    tops = [130, 60, 60, 95, 80, 95, 80, 95, 80, 80]  # centre at 140, 70, 70, 105, 90, ...
    line = LineZone(START, END, anchors=["center"])
    feed(line, tops)
    assert (line.in_count, line.out_count) == (1, 1)  # supervision's LineZone: 4 in, 3 out
    line = LineZone(START, END, anchors=["center"], min_frames=2)
    crossed = feed(line, tops)
    assert [k for k, c in enumerate(crossed) if any(c)] == [2]  # in at the second frame above
    assert (line.in_count, line.out_count) == (1, 0)  # one-frame excursions are no crossing


def test_unknown_sides_neither_extend_nor_break_a_run() -> None:
    line = LineZone(START, END, min_frames=3)
    # below; above, straddling, above, (gone), above: three observations above -> in at the last
    tracks = [
        frame(box(130)),
        frame(box(60)),
        frame(box(92)),
        frame(box(60)),
        frame(),
        frame(box(60)),
    ]
    hits = [line.update(t)[0].any() for t in tracks]
    assert hits == [False, False, False, False, False, True]


def test_a_line_counts_only_boxes_between_its_ends_and_each_row_of_a_frame() -> None:
    line = LineZone(START, END, min_frames=1)
    line.update(frame(box(130, 1), box(130, 2, left=300.0), box(60, 3)))
    crossed_in, crossed_out = line.update(frame(box(60, 1), box(60, 2, left=300.0), box(130, 3)))
    assert crossed_in.tolist() == [True, False, False]  # id 2 passes beside the segment
    assert crossed_out.tolist() == [False, False, True]
    line.reset()
    assert (line.in_count, line.out_count) == (0, 0)
    line.update(frame(box(60, 1)))  # first seen above after the reset: no crossing
    assert line.in_count == 0


def test_a_zone_entered_and_left() -> None:
    square = [(0, 0), (100, 0), (100, 100), (0, 100)]
    zone = PolygonZone(square, min_frames=2)  # anchor: the box's bottom centre (y = top + 20)
    inside = [zone.update(frame(box(t, cls=2))).tolist() for t in (150, 50, 50, 40)]
    assert inside == [[False], [True], [True], [True]]  # inside now: from the second frame
    assert (zone.entered_count, zone.current_count, zone.current) == (1, 1, {2: 1})
    for t in (150, 150):  # out for two frames: it left
        zone.update(frame(box(t, cls=2)))
    assert (zone.entered_count, zone.left_count, zone.current_count) == (1, 1, 0)
    for t in (50, 50):  # back in: still one object entered
        zone.update(frame(box(t, cls=2)))
    assert zone.counts() == {"entered": {2: 1}, "left": {2: 1}}
    # one frame inside is no entry; an object first seen inside enters (unseen is outside)
    zone.update(frame(box(150, 7), box(50, 8)))
    zone.update(frame(box(50, 7), box(50, 8)))
    zone.update(frame(box(150, 7), box(50, 8)))
    assert zone.entered_count == 2 and zone.current_count == 1  # id 8 entered, id 7 did not


def test_run_zones_replays_a_track_file_in_frame_order() -> None:
    # MOT rows frame,id,x,y,w,h,score,cls of id 4 going up across the line, rows shuffled
    tops = {1: 130, 2: 90, 3: 60, 4: 50}
    rows = np.array([[f, 4, 10, t, 10, 20, 0.9, 6, -1, -1] for f, t in tops.items()])[[2, 0, 3, 1]]
    assert [f for f, _ in frame_tracks(rows)] == [1, 2, 3, 4]
    np.testing.assert_allclose(next(frame_tracks(rows))[1], [[10, 130, 20, 150, 4, 0.9, 6, -1]])
    (line,) = run_zones(rows, [ZoneSpec("line1", (*START, *END)).build()])
    assert line.counts() == {"in": {6: 1}, "out": {}}
    (again,) = run_zones(rows, [line])  # reset first: the same counts, not twice as many
    assert again.in_count == 1
    results = rows[:, :7]  # a results file's rows have no class: -1
    assert run_zones(results, [line])[0].counts()["in"] == {-1: 1}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,2,3", r"expected x1,y1,x2,y2 \(4 numbers\), got 3"),
        ("1,2,x,4", "expected numbers separated by commas"),
        ("1,2,nan,4", "coordinates must be finite numbers"),
        ("5,5,5,5", "its two points are the same"),
    ],
)
def test_bad_lines_are_one_clear_error(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=rf"^--line '{text}': {message}"):
        parse_line(text, "line1")


@pytest.mark.parametrize(
    ("text", "message"),
    [("0,0,10,0", "3 points or more"), ("0,0,10,0,5", "3 points or more"),
     ("0,0,1,1,2,2", "enclose no area"), ("0,0,inf,0,0,9", "finite")],
)  # fmt: skip
def test_bad_zones_are_one_clear_error(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_polygon(text, "zone1")


def test_zone_specs_are_named_in_order_and_build_their_zone() -> None:
    specs = zone_specs(["0,100,200,100", "5,0,5,50"], ["0,0,9,0,9,9"], min_frames=3)
    assert [s.name for s in specs] == ["line1", "line2", "zone1"]
    built = [s.build() for s in specs]
    assert [type(z).__name__ for z in built] == ["LineZone", "LineZone", "PolygonZone"]
    assert built[2].min_frames == 3
    with pytest.raises(ConfigError, match="anchors must be some of"):
        LineZone(START, END, anchors=["middle"])


def test_many_ids_each_count_once_per_direction_in_any_order() -> None:
    # 300 ids, in an order that is not their numbering, each go up across the line (min_frames
    # 1), come back down and go up again: 300 in and 300 out, once each, whatever the ids' slots
    line = LineZone(START, END, min_frames=1)
    ids = np.random.default_rng(0).permutation(np.arange(1, 301) * 7)
    for top in (120, 60, 120, 60):
        line.update(frame(*(box(top, track_id=int(i)) for i in ids)))
    assert (line.in_count, line.out_count) == (300, 300)
    line.reset()
    line.update(frame(box(120, track_id=7)))
    assert line.update(frame(box(60, track_id=7)))[0].tolist() == [True]  # counted again anew
