"""The counts people read: objects per class (counts.csv), line and zone counts (zones.csv), the
running count (counts.png) of one sequence, and a season's totals over a batch's sequences.

All of them come from track rows through `SequenceCounts`, fed frame by frame: live by a run's
sink (`croptrack.sinks.counts`), or after the fact from a track file's rows (`count_rows`), so
that counts of other rows (the counting stage's merged identities) are written the same way.
Classes are shown by name where one is known (`class_names`), else by id.
"""

from __future__ import annotations

import csv
import io
import json
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from croptrack.counting.zones import LineZone, PolygonZone, ZoneSpec, frame_tracks
from croptrack.errors import ConfigError, InputError
from croptrack.files import atomic_write_bytes, atomic_write_text

__all__ = [
    "CLASSES_JSON",
    "COUNTS",
    "PLOT",
    "ZONES",
    "ClassCounter",
    "SequenceCounts",
    "resolve_class_names",
    "count_outputs",
    "count_rows",
    "counts_csv",
    "parse_class_names",
    "read_counts",
    "season_csv",
    "write_counts",
    "zones_csv",
]

COUNTS, PLOT, ZONES = "counts.csv", "counts.png", "zones.csv"
CLASSES_JSON = "classes.json"  # a sequence's {name: id}, as `croptrack convert strawberry` writes
ALL = "all"
Names = Mapping[int, str]


class ClassCounter:
    """Counts ids seen in >= `min_track_length` frames; an id's class is its most common one
    (the first seen of equally common ones).

    Shared by counts.csv and the video's header, so the two never disagree. Kept up to date
    per frame (only the ids in that frame can change), so the header costs O(tracks), not
    O(every id so far).
    """

    def __init__(self, *, min_track_length: int = 1) -> None:
        if min_track_length < 1:
            raise ValueError(f"min_track_length must be >= 1, got {min_track_length}")
        self.min_track_length = min_track_length
        self._classes: defaultdict[int, Counter[int]] = defaultdict(Counter)
        self._counted: dict[int, int] = {}  # id -> its class, once it is long enough
        self._totals: Counter[int] = Counter()

    def update(self, tracks: np.ndarray) -> bool:
        """Count one frame's (M, 8) tracks (id in column 4, class in column 6); whether the
        counts changed."""
        changed = False
        ids, classes = tracks[:, 4].astype(int).tolist(), tracks[:, 6].astype(int).tolist()
        for track_id, cls in zip(ids, classes, strict=True):
            per_class = self._classes[track_id]
            per_class[cls] += 1
            if per_class.total() >= self.min_track_length:
                new, old = per_class.most_common(1)[0][0], self._counted.get(track_id)
                if new != old:
                    if old is not None:
                        self._totals[old] -= 1
                    self._counted[track_id] = new
                    self._totals[new] += 1
                    changed = True
        return changed

    def counts(self) -> dict[int, int]:
        """{class: objects} of the frames so far, classes in ascending order."""
        return dict(sorted((c, n) for c, n in self._totals.items() if n > 0))

    def classes_of(self, ids: Iterable[int]) -> dict[int, int]:
        """{class: how many of `ids`}: each id of these frames by its most common class, an id
        never seen (the counting stage's object from detections alone) by the commonest class
        of all, so that a one-class run's counts stay in one row."""
        seen = {i: c.most_common(1)[0][0] for i, c in self._classes.items() if c}
        overall = Counter(seen.values()).most_common(1)
        fallback = overall[0][0] if overall else -1
        return dict(sorted(Counter(seen.get(int(i), fallback) for i in ids).items()))


class SequenceCounts:
    """One sequence's counts, fed frame by frame: objects per class (a ClassCounter), their
    running count at each frame it changed (for the plot), and the line and polygon zones."""

    def __init__(self, *, min_track_length: int = 1, zones: Sequence[ZoneSpec] = ()) -> None:
        self.objects = ClassCounter(min_track_length=min_track_length)
        self.zones = {spec.name: (spec, spec.build()) for spec in zones}
        self.history: list[tuple[int, dict[int, int]]] = []  # (frame, counts) where they changed
        self.last_frame = 0

    @property
    def min_track_length(self) -> int:
        return self.objects.min_track_length

    def update(self, frame: int, tracks: np.ndarray) -> None:
        """Count one frame's (M, 8) tracks."""
        self.last_frame = max(self.last_frame, frame)
        if self.objects.update(tracks):
            self.history.append((frame, self.objects.counts()))
        for _, zone in self.zones.values():
            zone.update(tracks)

    def curve(self) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """(frames, {class: objects counted by each of those frames}): steps where they change,
        from frame 0 (nothing yet) to the last frame."""
        frames = np.array([0, *(f for f, _ in self.history), self.last_frame])
        classes = sorted({c for _, counts in self.history for c in counts})
        steps = [{}, *(counts for _, counts in self.history)]
        steps.append(steps[-1])
        return frames, {c: np.array([s.get(c, 0) for s in steps]) for c in classes}


def count_rows(
    rows: np.ndarray,
    *,
    min_track_length: int = 1,
    zones: Sequence[ZoneSpec] = (),
    n_frames: int = 0,
) -> SequenceCounts:
    """The SequenceCounts of a whole track file's MOT rows (N, >= 7) frame,id,x,y,w,h,score
    [,cls]: column 7 is the class where the rows have one (gt's layout; a results file's -1).
    `n_frames`: the sequence's length, where its last frames have no rows (the plot's end)."""
    counts = SequenceCounts(min_track_length=min_track_length, zones=zones)
    for frame, tracks in frame_tracks(rows):
        counts.update(frame, tracks)
    counts.last_frame = max(counts.last_frame, n_frames)
    return counts


def _label(cls: int, names: Names | None) -> str:
    return (names or {}).get(cls, str(cls))


def _csv(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def counts_csv(
    counts: Mapping[int, int],
    min_track_length: int,
    names: Names | None,
    counted: Mapping[int, int] | None = None,
) -> str:
    """counts.csv: one row per class and an `all` row. Its first three columns are those of
    croptrack before names (class id, objects, min_track_length), so old readers still work;
    `name` is the class's name (its id where none is known); `counted`, where the counting
    stage ran, its objects (NAME.counted.txt: broken identities joined, false tracks dropped,
    short real ones kept), the count to trust."""
    classes = sorted({*counts, *(counted or {})})
    rows = [(c, counts.get(c, 0), min_track_length, _label(c, names)) for c in classes]
    rows.append((ALL, sum(counts.values()), min_track_length, ALL))
    header = ("class", "objects", "min_track_length", "name")
    if counted is None:
        return _csv(header, rows)
    totals = [*(counted.get(c, 0) for c in classes), sum(counted.values())]
    return _csv((*header, "counted"), [(*r, n) for r, n in zip(rows, totals, strict=True)])


def zones_csv(
    zones: Mapping[str, tuple[ZoneSpec, LineZone | PolygonZone]], names: Names | None
) -> str:
    """zones.csv: per zone and direction, objects per class and `all`. A table of its own, not
    rows of counts.csv: its rows are zone x direction x class, which counts.csv's readers (one
    row per class, summed or looked up by class) would misread."""
    rows = []
    for name, (spec, zone) in zones.items():
        points = ",".join(f"{v:g}" for v in spec.points)
        for direction, per_class in zone.counts().items():
            for c, n in per_class.items():
                rows.append((name, points, direction, c, _label(c, names), n))
            rows.append((name, points, direction, ALL, ALL, sum(per_class.values())))
    return _csv(("zone", "points", "direction", "class", "name", "objects"), rows)


def count_outputs(zones: bool) -> list[str]:
    """The files `write_counts` writes into a run folder (zones.csv only with zones)."""
    return [COUNTS, PLOT, *([ZONES] if zones else [])]


def write_counts(
    out: str | Path,
    counts: SequenceCounts,
    names: Names | None = None,
    counted: Mapping[int, int] | None = None,
) -> None:
    """counts.csv, counts.png and (with zones) zones.csv of `counts` into `out`, atomically;
    `counted`: the counting stage's objects per class (counts.csv's `counted`)."""
    from croptrack.counting.plot import running_count_png  # Matplotlib: only when writing

    out = Path(out)
    objects = counts.objects.counts()
    text = counts_csv(objects, counts.min_track_length, names, counted)
    atomic_write_text(out / COUNTS, text)
    frames, curves = counts.curve()
    labelled = {_label(c, names): n for c, n in curves.items()}
    atomic_write_bytes(out / PLOT, running_count_png(frames, labelled, counts.min_track_length))
    if counts.zones:
        atomic_write_text(out / ZONES, zones_csv(counts.zones, names))


def parse_class_names(text: str) -> dict[int, str]:
    """`--class-names`: ID=NAME pairs (`0=ripe,1=unripe`) or a classes.json file ({name: id})."""
    if Path(text).suffix == ".json" or Path(text).is_file():
        return read_classes_json(text)
    names = {}
    for pair in text.split(","):
        key, sep, name = pair.partition("=")
        if not (sep and key.strip().isdigit() and name.strip()):
            raise ConfigError(
                f"--class-names {text!r}: expected ID=NAME pairs such as 0=ripe,1=unripe, or a "
                f"classes.json file; {pair!r} is neither"
            )
        names[int(key)] = name.strip()
    return dict(sorted(names.items()))


def read_classes_json(path: str | Path) -> dict[int, str]:
    """{id: name} of a classes.json ({name: id}, as `croptrack convert strawberry` writes)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, "class names file not found") from None
    except (OSError, ValueError) as exc:
        raise InputError(path, f"not a JSON file of class names ({exc})") from None
    ok = isinstance(data, dict) and all(
        isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in data.values()
    )
    if not ok or len(set(data.values())) != len(data):
        raise InputError(path, 'expected {"name": id, ...} with distinct class ids >= 0')
    return dict(sorted((v, k) for k, v in data.items()))


def resolve_class_names(
    given: Names | None, detector: Names | None, source: str | Path | None
) -> dict[int, str] | None:
    """The names a run shows: --class-names, else the detector's own (an ONNX model's metadata),
    else the classes.json in `source` (a sequence folder), else None (classes shown by id)."""
    if given:
        return dict(given)
    if detector:
        return dict(detector)
    if source is not None and (file := Path(source) / CLASSES_JSON).is_file():
        return read_classes_json(file)
    return None


def read_counts(path: str | Path) -> list[tuple[int, str, int, int | None]]:
    """(class, name, objects, counted) rows of a run's counts.csv, `all` left out; one of
    croptrack before names has none: the class id is its name; `counted` is None where the run
    had no counting stage."""
    path = Path(path)
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            table = list(csv.DictReader(fh))
        return [
            (int(r["class"]), r.get("name") or r["class"], int(r["objects"]), _counted(r))
            for r in table
            if r["class"] != ALL
        ]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"not a croptrack counts.csv ({exc})") from None


def _counted(row: Mapping[str, str]) -> int | None:
    return int(row["counted"]) if row.get("counted") not in (None, "") else None


def season_csv(per_source: Mapping[str, Sequence[tuple[int, str, int, int | None]]]) -> str:
    """A batch's counts.csv: each source's objects per class and in all, then the season's
    (source `all`): per class (id and name) summed over the sources, and everything; with the
    counting stage's `counted` beside them where every source has it (a season's total of it
    that left a source out would read as the whole season's)."""
    rows: list[tuple[object, ...]] = []
    season: Counter[tuple[int, str, str]] = Counter()
    counts = [c for cs in per_source.values() for c in cs]
    staged = bool(counts) and all(c[3] is not None for c in counts)
    columns = ("objects", "counted") if staged else ("objects",)
    for source, source_counts in per_source.items():
        totals: Counter[str] = Counter()
        for cls, name, *values in source_counts:
            row = dict(zip(("objects", "counted"), values, strict=True))
            rows.append((source, cls, name, *(row[c] for c in columns)))
            for c in columns:
                season[cls, name, c] += row[c]
                totals[c] += row[c]
        rows.append((source, ALL, ALL, *(totals[c] for c in columns)))
    for cls, name in sorted({(cls, name) for cls, name, _ in season}):
        rows.append((ALL, cls, name, *(season[cls, name, c] for c in columns)))
    grand = [sum(n for (_, _, c), n in season.items() if c == col) for col in columns]
    rows.append((ALL, ALL, ALL, *grand))
    return _csv(("source", "class", "name", *columns), rows)
