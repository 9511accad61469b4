"""counts.csv: distinct objects per class, the yield count, with a minimum track length."""

from __future__ import annotations

import csv
import io
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from croptrack.io.mot import atomic_write_text


class CountsSink:
    """Counts ids seen in >= `min_track_length` frames; an id's class is its most common one."""

    def __init__(self, path: str | Path, *, min_track_length: int = 1) -> None:
        if min_track_length < 1:
            raise ValueError(f"min_track_length must be >= 1, got {min_track_length}")
        self.path = Path(path)
        self.min_track_length = min_track_length
        self._classes: defaultdict[int, Counter[int]] = defaultdict(Counter)

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:
        for track_id, cls in zip(tracks[:, 4].astype(int), tracks[:, 6].astype(int), strict=True):
            self._classes[int(track_id)][int(cls)] += 1

    def counts(self) -> dict[int, int]:
        """{class: objects} of the frames so far, classes in ascending order."""
        out: Counter[int] = Counter()
        for per_class in self._classes.values():
            if per_class.total() >= self.min_track_length:
                out[per_class.most_common(1)[0][0]] += 1
        return dict(sorted(out.items()))

    def close(self, interrupted: bool = False) -> None:
        counts = self.counts()
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["class", "objects", "min_track_length"])
        for cls, n in counts.items():
            writer.writerow([cls, n, self.min_track_length])
        writer.writerow(["all", sum(counts.values()), self.min_track_length])
        atomic_write_text(self.path, buf.getvalue())
