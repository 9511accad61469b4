"""Line and polygon counting: the objects that cross a line or enter a region, per direction.

supervision's LineZone and PolygonZone are the habit: a line counts an object `in` or `out` by
the side of the line its anchor points move to (all of them: a box straddling the line says
nothing), a polygon the objects whose anchor is inside now and those that entered or left it.
Two choices differ, both for a yield count rather than a traffic count:

- an object counts at most once per direction (an id that crosses in, back out and in again is
  one `in` and one `out`), so a box that jitters across the line is not counted on every frame;
- with `min_frames` > 1, a move to the other side counts only once it is seen there in that
  many observations in a row (frames where the side is unknown neither extend nor break the
  run), so that a short excursion of a noisy box (one anchor, not the four corners) is none.

Coordinates are the frames' pixels, as the tracks'. Each zone is updated with one frame's tracks
(CropTrack's (M, 8) output) at a time, vectorised over the tracks; `run_zones` replays a whole
MOT track file's rows.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from croptrack.errors import ConfigError
from croptrack.io.mot import frame_index, tlwh_to_xyxy

__all__ = [
    "ANCHORS",
    "LineZone",
    "PolygonZone",
    "ZoneSpec",
    "frame_tracks",
    "parse_line",
    "parse_polygon",
    "run_zones",
]

# Anchor points as fractions (x, y) of a box's width and height from its top-left corner.
ANCHORS = {
    "center": (0.5, 0.5),
    "top_left": (0.0, 0.0),
    "top_center": (0.5, 0.0),
    "top_right": (1.0, 0.0),
    "center_left": (0.0, 0.5),
    "center_right": (1.0, 0.5),
    "bottom_left": (0.0, 1.0),
    "bottom_center": (0.5, 1.0),
    "bottom_right": (1.0, 1.0),
}
CORNERS = ("top_left", "top_right", "bottom_left", "bottom_right")
# Observations on a new side a move needs. 1, as supervision's: on the strawberry tracks (aiwei_1,
# a line at x = 640) 4 of the 86 true crossings are seen once on the far side before the track
# ends, and 2 dropped them (82) while the four-corner rule left no jitter to suppress (no `out`).
MIN_FRAMES = 1
_UNSEEN = -1  # state of an id never seen on either side


def anchor_points(boxes: np.ndarray, anchors: Sequence[str]) -> np.ndarray:
    """(M, K, 2) anchor points of (M, 4) x1,y1,x2,y2 boxes."""
    frac = np.array([ANCHORS[a] for a in anchors], dtype=np.float64)  # (K, 2)
    size = boxes[:, None, 2:4] - boxes[:, None, 0:2]
    return boxes[:, None, 0:2] + frac[None] * size


class _Sides:
    """Per-id two-valued state (0 or 1) that changes once a new value is seen `min_frames`
    times in a row, and whether the id was counted moving to each value. Each id has a slot
    (a dict from id to slot, arrays grown by doubling), so one frame's update costs its own
    ids, not every id seen so far."""

    def __init__(self, min_frames: int, initial: int) -> None:
        self.min_frames, self.initial = min_frames, initial
        self._slot: dict[int, int] = {}
        self._state = np.empty(0, dtype=np.int8)
        self._run = np.empty(0, dtype=np.int64)  # observations in a row on the other side
        self.counted = np.zeros((0, 2), dtype=bool)  # per slot: counted moving to 0, to 1

    def _slots(self, ids: np.ndarray) -> np.ndarray:
        """The slots of `ids`, new ids given the next ones (at `initial`)."""
        slot = self._slot
        out = np.fromiter((slot.setdefault(i, len(slot)) for i in ids.tolist()), np.intp, len(ids))
        grow = len(slot) - len(self._state)
        if grow > 0:
            grow = max(grow, len(self._state))  # doubling: amortised constant work an id
            self._state = np.concatenate([self._state, np.full(grow, self.initial, np.int8)])
            self._run = np.concatenate([self._run, np.zeros(grow, np.int64)])
            self.counted = np.concatenate([self.counted, np.zeros((grow, 2), bool)])
        return out

    def update(
        self, ids: np.ndarray, values: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(slot, state before, state after) of each of one frame's (distinct) `ids` seen at
        `values`."""
        slot = self._slots(ids)
        before = self._state[slot]
        run = np.where(values == before, 0, self._run[slot] + 1)
        after = np.where((before == _UNSEEN) | (run >= self.min_frames), values, before)
        self._state[slot] = after
        self._run[slot] = np.where(after != before, 0, run)
        return slot, before, after


class _Zone:
    """What a line and a polygon share: debounced per-id sides, objects counted once per
    direction (`directions[v]`: a move to side v, 1 the line's `in` or the polygon's inside),
    counts per class."""

    directions: tuple[str, str]

    def __init__(self, min_frames: int, initial: int) -> None:
        if not (isinstance(min_frames, int) and min_frames >= 1):
            raise ConfigError(f"min_frames must be an integer >= 1, got {min_frames!r}")
        self.min_frames, self._initial = min_frames, initial
        self.reset()

    def reset(self) -> None:
        """Forget every id and count: the zone as new, for another sequence."""
        self._sides = _Sides(self.min_frames, self._initial)
        self._per_class: tuple[Counter[int], Counter[int]] = (Counter(), Counter())

    def _moves(self, tracks: np.ndarray, known: np.ndarray, values: np.ndarray) -> list[np.ndarray]:
        """Masks over `tracks` of the objects counted now moving to value 0 and to value 1;
        `known` the rows whose value says something (their side is determined)."""
        masks = [np.zeros(len(tracks), dtype=bool), np.zeros(len(tracks), dtype=bool)]
        if not known.any():
            return masks
        rows = np.flatnonzero(known)
        ids = tracks[rows, 4].astype(np.int64)
        slot, before, after = self._sides.update(ids, values[rows].astype(np.int8))
        moved = (before != _UNSEEN) & (before != after)
        counted = self._sides.counted
        for value in (0, 1):
            hit = moved & (after == value) & ~counted[slot, value]
            counted[slot[hit], value] = True
            classes, n = np.unique(tracks[rows[hit], 6].astype(np.int64), return_counts=True)
            self._per_class[value].update(dict(zip(classes.tolist(), n.tolist(), strict=True)))
            masks[value][rows[hit]] = True
        return masks

    def counts(self) -> dict[str, dict[int, int]]:
        """{direction: {class: objects}}, classes ascending (a class appears once counted)."""
        return {self.directions[v]: dict(sorted(self._per_class[v].items())) for v in (1, 0)}


class LineZone(_Zone):
    """Objects that cross the segment `start` -> `end`, counted `in` and `out`.

    As supervision's: for a line drawn left to right, moving up across it is `in` (to the left
    of start -> end as seen in the image), down is `out`; swapping the ends swaps them. An object
    is on a side when all its `anchors` (default: the box's four corners) are strictly on it
    and between the segment's ends (a box passing beside the segment does not count).
    """

    directions = ("out", "in")

    def __init__(
        self,
        start: tuple[float, float],
        end: tuple[float, float],
        *,
        anchors: Sequence[str] = CORNERS,
        min_frames: int = MIN_FRAMES,
    ) -> None:
        self.start, self.end = np.asarray(start, np.float64), np.asarray(end, np.float64)
        self.anchors = _check_anchors(anchors)
        if not np.all(np.isfinite([*self.start, *self.end])) or np.all(self.start == self.end):
            raise ConfigError(f"a line needs two distinct finite points, got {start}, {end}")
        super().__init__(min_frames, _UNSEEN)

    def update(self, tracks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(crossed_in, crossed_out) masks over one frame's (M, 8) tracks: the objects counted
        in this frame (each at most once per direction over the zone's life)."""
        tracks = np.asarray(tracks, dtype=np.float64)
        d = self.end - self.start
        rel = anchor_points(tracks[:, :4], self.anchors) - self.start  # (M, K, 2)
        cross = d[0] * rel[..., 1] - d[1] * rel[..., 0]  # < 0: to the left on screen (y down)
        along = (rel @ d) / (d @ d)
        between = ((along >= 0) & (along <= 1)).all(axis=1)
        left, right = (cross < 0).all(axis=1), (cross > 0).all(axis=1)
        out, into = self._moves(tracks, between & (left | right), left)
        return into, out

    @property
    def in_count(self) -> int:
        return sum(self._per_class[1].values())

    @property
    def out_count(self) -> int:
        return sum(self._per_class[0].values())


class PolygonZone(_Zone):
    """Objects whose anchor (default: the box's bottom centre) is inside a polygon: those inside
    now (`current_count`, per class `current`), and those that `entered` and `left` it so far.

    An id unseen is outside, so one first seen inside has entered (once it is seen there in
    `min_frames` observations in a row).
    """

    directions = ("left", "entered")

    def __init__(
        self,
        polygon: Sequence[tuple[float, float]] | np.ndarray,
        *,
        anchor: str = "bottom_center",
        min_frames: int = MIN_FRAMES,
    ) -> None:
        from matplotlib.path import Path  # vectorised point-in-polygon; only where a zone is used

        self.polygon = np.asarray(polygon, dtype=np.float64)
        if self.polygon.ndim != 2 or self.polygon.shape[1] != 2 or len(self.polygon) < 3:
            raise ConfigError(f"a polygon needs at least 3 (x, y) points, got {polygon!r}")
        if not np.isfinite(self.polygon).all() or _area(self.polygon) == 0:
            raise ConfigError("a polygon needs finite points enclosing an area")
        self.anchor = _check_anchors([anchor])[0]
        self._path = Path(self.polygon)
        super().__init__(min_frames, 0)

    def reset(self) -> None:
        super().reset()
        self.current: dict[int, int] = {}

    def update(self, tracks: np.ndarray) -> np.ndarray:
        """Mask over one frame's (M, 8) tracks of those whose anchor is inside now."""
        tracks = np.asarray(tracks, dtype=np.float64)
        points = anchor_points(tracks[:, :4], [self.anchor])[:, 0]
        inside = self._path.contains_points(points) if len(points) else np.zeros(0, bool)
        self._moves(tracks, np.ones(len(tracks), dtype=bool), inside)
        classes, n = np.unique(tracks[inside, 6].astype(np.int64), return_counts=True)
        self.current = dict(zip(classes.tolist(), n.tolist(), strict=True))
        return inside

    @property
    def current_count(self) -> int:
        return sum(self.current.values())

    @property
    def entered_count(self) -> int:
        return sum(self._per_class[1].values())

    @property
    def left_count(self) -> int:
        return sum(self._per_class[0].values())


def _area(points: np.ndarray) -> float:
    """The shoelace area of a polygon (0: its points are on one line)."""
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def _check_anchors(anchors: Sequence[str]) -> tuple[str, ...]:
    unknown = [a for a in anchors if a not in ANCHORS]
    if unknown or not anchors:
        raise ConfigError(f"anchors must be some of {', '.join(ANCHORS)}; got {list(anchors)}")
    return tuple(anchors)


@dataclass(frozen=True)
class ZoneSpec:
    """A line or polygon as the CLI gives it (plain data: it travels to batch workers)."""

    name: str  # line1, zone1, ...: the row label in zones.csv
    points: tuple[float, ...]  # x1,y1,x2,y2,... in pixels
    min_frames: int = MIN_FRAMES

    @property
    def is_line(self) -> bool:
        return len(self.points) == 4

    def build(self) -> LineZone | PolygonZone:
        xy = np.reshape(self.points, (-1, 2))
        if self.is_line:
            return LineZone(tuple(xy[0]), tuple(xy[1]), min_frames=self.min_frames)
        return PolygonZone(xy, min_frames=self.min_frames)


def _numbers(text: str, option: str) -> tuple[float, ...]:
    try:
        values = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise ConfigError(f"{option} {text!r}: expected numbers separated by commas") from None
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{option} {text!r}: coordinates must be finite numbers")
    return values


def parse_line(text: str, name: str, min_frames: int = MIN_FRAMES) -> ZoneSpec:
    """`--line x1,y1,x2,y2` (pixels) as a ZoneSpec; ConfigError naming the problem."""
    values = _numbers(text, "--line")
    if len(values) != 4:
        raise ConfigError(f"--line {text!r}: expected x1,y1,x2,y2 (4 numbers), got {len(values)}")
    if values[:2] == values[2:]:
        raise ConfigError(f"--line {text!r}: its two points are the same")
    return ZoneSpec(name, values, min_frames)


def parse_polygon(text: str, name: str, min_frames: int = MIN_FRAMES) -> ZoneSpec:
    """`--zone x1,y1,x2,y2,x3,y3,...` (pixels, 3 points or more) as a ZoneSpec."""
    values = _numbers(text, "--zone")
    if len(values) < 6 or len(values) % 2:
        raise ConfigError(
            f"--zone {text!r}: expected x1,y1,x2,y2,x3,y3,... (3 points or more, an even count "
            f"of numbers), got {len(values)} numbers"
        )
    if _area(np.reshape(values, (-1, 2))) == 0:
        raise ConfigError(f"--zone {text!r}: its points enclose no area (they lie on one line)")
    return ZoneSpec(name, values, min_frames)


def zone_specs(
    lines: Iterable[str] = (), polygons: Iterable[str] = (), min_frames: int = MIN_FRAMES
) -> tuple[ZoneSpec, ...]:
    """The `--line` and `--zone` options as ZoneSpecs named line1.., zone1.. in their order."""
    specs = [parse_line(t, f"line{k}", min_frames) for k, t in enumerate(lines, 1)]
    specs += [parse_polygon(t, f"zone{k}", min_frames) for k, t in enumerate(polygons, 1)]
    return tuple(specs)


def frame_tracks(rows: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """MOT rows (N, >= 7) frame,id,x,y,w,h,score[,cls] -> (frame, (M, 8) tracks) in frame order,
    as CropTrack.update gives them (x1,y1,x2,y2,id,score,cls,-1; class -1 where rows have none)."""
    rows = np.asarray(rows, dtype=np.float64)
    if not len(rows):
        return
    cls = rows[:, 7] if rows.shape[1] > 7 else np.full(len(rows), -1.0)
    tracks = np.column_stack(
        [tlwh_to_xyxy(rows[:, 2:6]), rows[:, 1], rows[:, 6], cls, np.full(len(rows), -1.0)]
    )
    for frame, index in sorted(frame_index(rows[:, 0]).items()):
        yield int(frame), tracks[index]


def run_zones(
    rows: np.ndarray, zones: Sequence[LineZone | PolygonZone]
) -> Sequence[LineZone | PolygonZone]:
    """`zones` reset and run over a whole track file's MOT rows (see `frame_tracks`)."""
    for zone in zones:
        zone.reset()
    for _, tracks in frame_tracks(rows):
        for zone in zones:
            zone.update(tracks)
    return zones
