"""counts.csv, counts.png and zones.csv of a run: its SequenceCounts fed live, written on close."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from croptrack.counting.tables import SequenceCounts, write_counts
from croptrack.counting.zones import ZoneSpec
from croptrack.sinks.counted import CountedSink

__all__ = ["CountsSink"]


class CountsSink(SequenceCounts):
    """The counts of a run (`croptrack.counting.tables`), written into `out` on close (also
    after Ctrl-C: the frames so far). `names` label the classes; `counted`, the run's counting
    stage, adds its objects per class."""

    def __init__(
        self,
        out: str | Path,
        *,
        min_track_length: int = 1,
        names: Mapping[int, str] | None = None,
        zones: Sequence[ZoneSpec] = (),
        counted: CountedSink | None = None,
    ) -> None:
        super().__init__(min_track_length=min_track_length, zones=zones)
        self.out, self.names, self.stage = Path(out), names, counted

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:  # noqa: ARG002 (Sink protocol)
        self.update(frame, tracks)

    def counts(self) -> dict[int, int]:
        """{class: objects} of the frames so far."""
        return self.objects.counts()

    def close(self, interrupted: bool = False) -> None:  # noqa: ARG002 (Sink protocol)
        """Written after the counting stage's sink (earlier in the run's sinks) has closed."""
        rows = self.stage.counted if self.stage is not None else None
        counted = self.objects.classes_of(np.unique(rows[:, 1])) if rows is not None else None
        write_counts(self.out, self, self.names, counted)
