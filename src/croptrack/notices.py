"""The tracker's notes to its user, each said the first time it happens in a run, not once a frame.

Every part of the tracker says them on the `croptrack.tracker` logger, whichever part noticed:
a user silences or captures the tracker's notes with one logger name.
"""

from __future__ import annotations

import logging

log = logging.getLogger("croptrack.tracker")


class Notices:
    """The keys already said in this run (`reset` starts a new run)."""

    def __init__(self) -> None:
        self._said: set[str] = set()

    def reset(self) -> None:
        self._said.clear()

    def warning(self, key: str, message: str) -> None:
        """A one-line warning the first time `key` happens in a run."""
        if self._first(key):
            log.warning("CropTrack: %s (said once a run)", message)

    def info(self, key: str, message: str) -> None:
        """A one-line note the first time `key` happens in a run."""
        if self._first(key):
            log.info("CropTrack: %s", message)

    def _first(self, key: str) -> bool:
        first = key not in self._said
        self._said.add(key)
        return first
