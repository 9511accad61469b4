"""MOTChallenge result file of a run, written once at the end (atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from croptrack.io.mot import mot_rows, write_results


class MotSink:
    """Collects result rows and writes `path` on close, so readers never see half a file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._rows: list[np.ndarray] = []
        self._det_index: list[np.ndarray] = []

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:  # noqa: ARG002 (Sink protocol)
        if len(tracks):
            self._rows.append(mot_rows(frame, tracks))
            self._det_index.append(tracks[:, 7])

    @property
    def rows(self) -> np.ndarray:
        """All rows so far, (N, 10)."""
        return np.concatenate(self._rows) if self._rows else np.empty((0, 10))

    @property
    def det_index(self) -> np.ndarray:
        """Each row's detection among its frame's (the tracker's det_index; -1: none)."""
        return np.concatenate(self._det_index) if self._det_index else np.empty(0)

    def close(self, interrupted: bool = False) -> None:  # noqa: ARG002 (Sink protocol)
        write_results(self.path, self.rows)
