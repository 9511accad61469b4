"""What a report shows, read from a run's files: which files there are (`RunFiles`), each
track's span and class, and per-frame figures (`TrackTable`), all from the MOT track files.

The track file has no class column (MOT's columns 8-10 are -1): a track's class is read from
column 8 where a writer fills it (MOTChallenge ground truth does), else it is the run's one
class when counts.csv has one, else unknown.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from croptrack.counting import tables
from croptrack.counting.tracklets import median_steps
from croptrack.errors import InputError
from croptrack.io.mot import read_results, read_text

SUMMARY = "summary.json"
COUNTS = "counts.csv"
# `croptrack eval --results OUT --json OUT/metrics.json` (or scores.json, as the README has it)
METRICS = ("metrics.json", "scores.json")
UNKNOWN = "?"  # the class of a track whose class no file gives


@dataclass(frozen=True)
class RunFiles:
    """The files of one run a report reads; None where the run has no such file.

    `truth` is a ground-truth file whose objects give the true count curve (the demo's);
    `figures` are PNG plots the run wrote, shown as they are; `track_class` is every track's
    class where no file gives one (det.txt boxes are all class 0).
    """

    folder: Path
    name: str
    summary: dict[str, Any] = field(default_factory=dict)
    tracks: Path | None = None
    counted: Path | None = None
    video: Path | None = None
    counts: Path | None = None
    metrics: Path | None = None
    truth: Path | None = None
    figures: tuple[Path, ...] = ()
    track_class: str = UNKNOWN

    @classmethod
    def find(cls, folder: str | Path, name: str | None = None) -> RunFiles:
        """The files of the `croptrack track` run in `folder` (its summary.json lists them);
        `name` is the outputs' name (default: that of the first track file listed)."""
        folder = Path(folder)
        summary = read_json(folder / SUMMARY, "run summary")
        outputs = [n for n in summary.get("outputs", []) if isinstance(n, str)]
        if name is None:
            texts = [n for n in outputs if n.endswith(".txt") and not n.endswith(".counted.txt")]
            if not texts:
                raise InputError(folder / SUMMARY, "lists no track file (NAME.txt) in outputs")
            name = texts[0].removesuffix(".txt")
        figures = tuple(folder / n for n in outputs if n.endswith(".png"))
        return cls(
            folder=folder,
            name=name,
            summary=summary,
            tracks=_existing(folder / f"{name}.txt"),
            counted=_existing(folder / f"{name}.counted.txt"),
            video=_existing(folder / f"{name}.mp4"),
            counts=_existing(folder / COUNTS),
            metrics=next(filter(None, (_existing(folder / n) for n in METRICS)), None),
            figures=tuple(p for p in figures if p.is_file()),
        )


def _existing(path: Path) -> Path | None:
    return path if path.is_file() else None


def read_json(path: Path, what: str) -> dict[str, Any]:
    """A JSON object file; InputError naming it when it is missing or not one."""
    try:
        data = json.loads(read_text(path, what))
    except ValueError as exc:
        raise InputError(path, f"not a {what} (JSON: {exc})") from None
    if not isinstance(data, dict):
        raise InputError(path, f"not a {what} (a JSON object expected)")
    return data


def read_counts(path: Path) -> dict[str, int]:
    """counts.csv as {class: objects}, its `all` row last; a class is shown by its `name`
    where the file has one (read by `croptrack.counting.tables`, which wrote it)."""
    rows = {name: n for _, name, n, _ in tables.read_counts(path)}
    return {**rows, "all": sum(rows.values())}


@dataclass(frozen=True)
class TrackTable:
    """Each track of a track file (sorted by first frame): id, first and last frame, frames
    seen, class label; and the rows, for per-frame figures."""

    rows: np.ndarray
    ids: np.ndarray
    first: np.ndarray
    last: np.ndarray
    length: np.ndarray
    classes: np.ndarray

    @classmethod
    def read(cls, path: Path, default_class: str = UNKNOWN) -> TrackTable:
        """The tracks of a MOT file; a track's class is its most common column-8 value where
        that is set (>= 0), else `default_class`."""
        rows = read_results(path)
        order = np.lexsort((rows[:, 0], rows[:, 1]))
        rows = rows[order]
        ids, start, length = np.unique(rows[:, 1], return_index=True, return_counts=True)
        first = rows[start, 0].astype(int)
        last = rows[start + length - 1, 0].astype(int)
        parts = np.split(rows[:, 7], start[1:]) if len(ids) else []
        classes = np.array([_track_class(c, default_class) for c in parts], dtype=object)
        by_first = np.lexsort((ids, first))
        return cls(
            rows,
            ids[by_first].astype(int),
            first[by_first],
            last[by_first],
            length[by_first],
            classes[by_first],
        )

    @property
    def n_frames(self) -> int:
        return int(self.last.max()) if len(self.last) else 0

    def counted_by_frame(self, min_length: int, n_frames: int) -> np.ndarray:
        """Objects counted up to each frame 1..n_frames (see `count_curve`)."""
        return count_curve(self.rows, min_length, n_frames)

    def per_frame(self, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
        """(tracks in each frame, ids new in each frame), frames 1..n_frames."""
        frames = self.rows[:, 0].astype(int)
        tracks = np.bincount(frames, minlength=n_frames + 1)[1 : n_frames + 1]
        new = np.bincount(self.first, minlength=n_frames + 1)[1 : n_frames + 1]
        return tracks, new

    def apparent_motion(self, n_frames: int) -> np.ndarray:
        """Median box-centre shift (px) from the previous frame of the tracks seen in both,
        frames 1..n_frames (NaN where none is): the camera's motion over static crops."""
        known, steps = median_steps(self.rows)  # the step from frame t to t + 1
        motion = np.full(n_frames + 1, np.nan)  # [0] unused: frames count from 1
        at = known + 1
        inside = at <= n_frames
        motion[at[inside]] = np.hypot(*steps[inside].T)
        return motion[1:]

    def merged_groups(self, counted: TrackTable) -> dict[int, int]:
        """{track id: object id} for the tracks a counting stage merged with another: the
        counted file's rows are matched to the track rows of the same frame and box."""
        key = self._box_keys(self.rows)
        other = counted._box_keys(counted.rows)
        both, inverse = np.unique(np.concatenate([key, other]), axis=0, return_inverse=True)
        inverse = inverse.ravel()
        obj = np.full(len(both), -1)
        obj[inverse[len(key) :]] = counted.rows[:, 1].astype(int)
        pairs = np.unique(
            np.column_stack([self.rows[:, 1].astype(int), obj[inverse[: len(key)]]]), axis=0
        )
        pairs = pairs[pairs[:, 1] >= 0]
        objects, n_tracks = np.unique(pairs[:, 1], return_counts=True)
        merged = np.isin(pairs[:, 1], objects[n_tracks > 1])
        return {int(t): int(o) for t, o in pairs[merged]}

    @staticmethod
    def _box_keys(rows: np.ndarray) -> np.ndarray:
        """(frame, box) of each row as integers (boxes to 1/100 px), for matching rows."""
        return np.round(rows[:, [0, 2, 3, 4, 5]] * 100).astype(np.int64)


def count_curve(rows: np.ndarray, min_length: int, n_frames: int) -> np.ndarray:
    """Objects counted up to each frame 1..n_frames of MOT `rows`: an id counts at its
    `min_length`-th frame (the rule of counts.csv)."""
    rows = rows[np.lexsort((rows[:, 0], rows[:, 1]))]
    _, start, length = np.unique(rows[:, 1], return_index=True, return_counts=True)
    long = length >= min_length
    at = np.minimum(rows[start[long] + min_length - 1, 0].astype(int), n_frames + 1)
    return np.cumsum(np.bincount(at, minlength=n_frames + 2)[1 : n_frames + 1])


def busiest(new_ids: np.ndarray, n: int) -> list[int]:
    """The (at most) `n` frames after the first with the most new ids (1-based, the busiest
    first, ties in frame order), leaving out frames with none: where identities broke or
    objects entered."""
    later = np.argsort(-new_ids[1:], kind="stable")[: max(n, 0)] + 2
    return [int(f) for f in later if new_ids[f - 1] > 0]


def _track_class(column: np.ndarray, default: str) -> str:
    set_ = column[column >= 0].astype(int)
    return str(np.bincount(set_).argmax()) if len(set_) else default


def run_class(counts: dict[str, int] | None, default: str = UNKNOWN) -> str:
    """The class every track of a run has when counts.csv names one class; else, without a
    counts.csv, `default`, else UNKNOWN."""
    if counts is None:
        return default
    classes = [c for c in counts if c != "all"]
    return classes[0] if len(classes) == 1 else UNKNOWN
