"""What a batch's IN holds: a folder of sources (videos, image folders, MOT sequences) or a list
file of their paths, each with a unique name (its output folder's name)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from croptrack.batch.lock import LOCK
from croptrack.batch.manifest import MANIFEST
from croptrack.errors import ConfigError, InputError
from croptrack.io.mot import read_text
from croptrack.report.output import REPORT

# Files of an IN folder taken as videos; any other file is recorded as skipped.
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".webm", ".wmv")
# Names the batch itself writes into OUT; hidden names (staging folders, the lock, temporary
# files) are refused as a whole. Compared case-insensitively, as some file systems do.
RESERVED = frozenset(n.casefold() for n in (MANIFEST, LOCK, REPORT))


@dataclass(frozen=True)
class BatchSource:
    """One source of a batch: `name` is its output folder under OUT (the entry's stem)."""

    name: str
    path: Path


@dataclass(frozen=True)
class Skipped:
    """An entry of the IN folder that is not a source, and why."""

    name: str
    path: Path
    reason: str


def find_sources(path: str | Path) -> tuple[list[BatchSource], list[Skipped]]:
    """The sources of IN (sorted by name) and the folder entries skipped as not sources.

    A folder's entries are its sub-folders (image folders, sequence folders) and video files;
    hidden entries are ignored. A list file has one path a line (relative to the file's
    folder); blank lines and lines starting with # are ignored.
    """
    path = Path(path)
    if path.is_dir():
        sources, skipped = [], []
        for entry in sorted(path.iterdir()):
            if entry.name.startswith("."):
                continue
            if entry.is_dir() or entry.suffix.lower() in VIDEO_EXTENSIONS:
                sources.append(BatchSource(entry.stem, entry.resolve()))
            else:
                reason = "not a video file, image folder or sequence folder"
                skipped.append(Skipped(entry.name, entry.resolve(), reason))
    elif path.is_file():
        sources, skipped = _read_list(path), []
    else:
        raise InputError(path, "no such folder of sources or list file")
    _check_names(sources)
    return sources, skipped


def _read_list(path: Path) -> list[BatchSource]:
    """The sources a list file names (UTF-8, a BOM allowed: the first name would keep it)."""
    lines = read_text(path, "list of sources").splitlines()
    sources = []
    for line in lines:
        line = line.strip()
        if line and not line.startswith("#"):
            entry = (path.parent / line).resolve()
            sources.append(BatchSource(entry.stem, entry))
    if not sources:
        raise InputError(path, "the list of sources is empty")
    return sources


def _check_names(sources: list[BatchSource]) -> None:
    """Two sources with one name would write into one output folder; a source named like the
    batch's own files (manifest.json, a hidden staging folder) would replace them."""
    seen: dict[str, Path] = {}
    for s in sources:
        if not s.name or s.name.startswith(".") or s.name.casefold() in RESERVED:
            raise ConfigError(
                f"source {s.path}: its output name {s.name!r} is reserved for the batch's own "
                f"files in the output folder ({MANIFEST}, {LOCK}, hidden staging folders); "
                "rename the source"
            )
        if s.name in seen:
            raise ConfigError(
                f"sources {seen[s.name]} and {s.path} share the output name {s.name!r}"
            )
        seen[s.name] = s.path
