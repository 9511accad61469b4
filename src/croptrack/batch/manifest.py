"""OUT/manifest.json: each source's status (pending, done, failed with its error, skipped),
rewritten atomically after every change so that a killed batch leaves a valid record to resume."""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

from croptrack.errors import InputError
from croptrack.files import atomic_write_text

Status = Literal["pending", "done", "failed", "skipped"]
STATUSES = ("pending", "done", "failed", "skipped")
MANIFEST = "manifest.json"
VERSION = 1


class Manifest:
    """Per-source records `{source, status, error, runs, ...}` of one OUT folder.

    `runs` counts the times a source was tracked, so a resumed batch can be seen not to
    have tracked a done source again.
    """

    def __init__(self, path: Path, sources: dict[str, dict[str, Any]] | None = None) -> None:
        self.path = path
        self.sources = sources if sources is not None else {}

    @classmethod
    def load(cls, out: str | Path) -> Manifest:
        """The manifest of `out`, empty when there is none yet."""
        path = Path(out) / MANIFEST
        if not path.is_file():
            return cls(path)
        try:
            sources = json.loads(path.read_text(encoding="utf-8"))["sources"]
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(path, f"not a croptrack batch manifest ({exc})") from None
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
        entry["updated"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        if save:
            self.save()

    def finish(self, name: str, status: Status, **fields: Any) -> None:
        """A run of `name` ended (done or failed): count it and save."""
        self.sources.setdefault(name, {"runs": 0})["runs"] += 1
        self.set(name, status, **fields)

    def save(self) -> None:
        text = json.dumps({"version": VERSION, "sources": self.sources}, indent=2)
        atomic_write_text(self.path, text + "\n")

    def count(self, status: Status, names: list[str] | None = None) -> int:
        """How many sources (of `names`, default all) have `status`."""
        keys = self.sources if names is None else names
        return sum(1 for n in keys if self.status(n) == status)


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
