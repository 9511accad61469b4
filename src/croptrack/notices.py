"""The tracker's notes to its user, each said the first time it happens in a run, not once a frame.

Every part of the tracker says them on the `croptrack.tracker` logger, whichever part noticed:
a user silences or captures the tracker's notes with one logger name.
"""

from __future__ import annotations

import logging

log = logging.getLogger("croptrack.tracker")


class Notices:
    """The keys already said in this run (`reset` starts a new run). `logger` and `template`
    (of a warning) are the tracker's by default; another part that says things once a run
    (the backfill's image budget) gives its own."""

    def __init__(
        self, logger: logging.Logger = log, template: str = "CropTrack: %s (said once a run)"
    ) -> None:
        self._said: set[str] = set()
        self._log, self._template = logger, template

    def reset(self) -> None:
        self._said.clear()

    def warning(self, key: str, message: str) -> None:
        """A one-line warning the first time `key` happens in a run."""
        if self._first(key):
            self._log.warning(self._template, message)

    def info(self, key: str, message: str) -> None:
        """A one-line note the first time `key` happens in a run."""
        if self._first(key):
            self._log.info("CropTrack: %s", message)

    def _first(self, key: str) -> bool:
        first = key not in self._said
        self._said.add(key)
        return first
