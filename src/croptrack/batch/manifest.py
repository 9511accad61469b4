"""OUT/manifest.json: each source's status (pending, done, failed with its error, skipped),
rewritten atomically after every change so that a killed batch leaves a valid record to resume;
with it OUT/counts.csv, the season's counts: each done source's counts.csv and their totals."""

from __future__ import annotations

import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

from croptrack.counting.tables import COUNTS, read_counts, season_csv
from croptrack.errors import ConfigError, InputError
from croptrack.files import atomic_write_text

Status = Literal["pending", "done", "failed", "skipped"]
STATUSES = ("pending", "done", "failed", "skipped")
MANIFEST = "manifest.json"
VERSION = 1


class Manifest:
    """Per-source records `{source, status, error, runs, ...}` of one OUT folder.

    `runs` counts the times a source was tracked, so a resumed batch can be seen not to
    have tracked a done source again. The manifest lists OUT/counts.csv in its `outputs` (a
    record, as `croptrack.outputs` reads them), so that a user's file of that name is refused.
    """

    def __init__(self, path: Path, sources: dict[str, dict[str, Any]] | None = None) -> None:
        self.path = path
        self.sources = sources if sources is not None else {}
        self._counts: dict[str, list[tuple[int, str, int]]] = {}  # done source -> its counts

    @classmethod
    def load(cls, out: str | Path) -> Manifest:
        """The manifest of `out`, empty when there is none yet."""
        path = Path(out) / MANIFEST
        if not path.is_file():
            _check_counts(path, [])
            return cls(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            sources = data["sources"]
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(path, f"not a croptrack batch manifest ({exc})") from None
        _check_counts(path, data.get("outputs"))
        if not isinstance(sources, dict):
            raise InputError(path, "not a croptrack batch manifest (sources is not an object)")
        for name, entry in sources.items():
            _check_entry(path, name, entry)
        return cls(path, sources)

    def is_done(self, name: str) -> bool:
        """Done in an earlier run and its output folder still there: nothing to recompute."""
        entry = self.sources.get(name, {})
        return entry.get("status") == "done" and (self.path.parent / name).is_dir()

    def status(self, name: str) -> Status | None:
        return self.sources.get(name, {}).get("status")

    def set(self, name: str, status: Status, *, save: bool = True, **fields: Any) -> None:
        """Record `status` (and fields) for `name`; `error` is cleared unless given."""
        entry = self.sources.setdefault(name, {"runs": 0})
        entry.update(status=status, error=fields.pop("error", None), **fields)
        self._counts.pop(name, None)  # read again once done
        entry["updated"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        if save:
            self.save()

    def finish(self, name: str, status: Status, **fields: Any) -> None:
        """A run of `name` ended (done or failed): count it and save."""
        self.sources.setdefault(name, {"runs": 0})["runs"] += 1
        self.set(name, status, **fields)

    def save(self) -> None:
        """The manifest, then the season's counts.csv (listed by it first: a stop in between
        leaves no unlisted file)."""
        doc = {"version": VERSION, "outputs": [COUNTS], "sources": self.sources}
        atomic_write_text(self.path, json.dumps(doc, indent=2) + "\n")
        atomic_write_text(self.path.parent / COUNTS, season_csv(self._done_counts()))

    def _done_counts(self) -> dict[str, list[tuple[int, str, int]]]:
        """Each done source's counts by name (read once from OUT/<name>/counts.csv; a source
        without one, tracked by a croptrack before it, is left out)."""
        for name in self.sources:
            counts = self.path.parent / name / COUNTS
            if name not in self._counts and self.status(name) == "done" and counts.is_file():
                self._counts[name] = read_counts(counts)
        return {n: c for n, c in sorted(self._counts.items()) if self.status(n) == "done"}

    def count(self, status: Status, names: list[str] | None = None) -> int:
        """How many sources (of `names`, default all) have `status`."""
        keys = self.sources if names is None else names
        return sum(1 for n in keys if self.status(n) == status)


def _check_counts(path: Path, outputs: Any) -> None:
    """ConfigError if OUT/counts.csv exists but the manifest at `path` does not list it: a file
    no batch wrote is never replaced (checked before the batch starts)."""
    counts = path.parent / COUNTS
    if os.path.lexists(counts) and not (isinstance(outputs, list) and COUNTS in outputs):
        raise ConfigError(
            f"{counts}: exists and no croptrack batch wrote it (its {MANIFEST} does not list "
            "it), so it is never replaced; move it away, or choose another --out"
        )


def _check_entry(path: Path, name: str, entry: Any) -> None:
    """A source's record as `set` and `finish` read it; an entry without `runs` (hand-edited,
    or of an older croptrack) counts as not run yet, so its status and error are kept."""
    if not isinstance(entry, dict) or entry.get("status") not in STATUSES:
        raise InputError(
            path, f"source {name!r}: not a record with a status ({', '.join(STATUSES)})"
        )
    runs = entry.setdefault("runs", 0)
    if not (isinstance(runs, int) and not isinstance(runs, bool) and runs >= 0):
        raise InputError(path, f"source {name!r}: runs must be a count, got {runs!r}")
