"""OUT/.croptrack.lock: one batch at a time per output folder.

Two batches on one OUT would both redo every pending source, overwrite each other's manifest
updates, and one's `remove_stale` would delete the other's live staging folders. The lock is a
file created atomically (O_CREAT | O_EXCL) holding its owner's pid and host, removed at exit;
a lock whose pid no longer runs on this host (a killed batch) is taken over.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from croptrack.errors import ConfigError

log = logging.getLogger(__name__)

LOCK = ".croptrack.lock"


@dataclass(frozen=True)
class OutputLock:
    """Held lock of the folder `out`: what `remove_stale` and `run_batch` ask for as proof."""

    out: Path
    path: Path
    text: str  # what this holder wrote: release removes the file only while it still holds it


def acquire(out: str | Path) -> OutputLock:
    """Lock `out` (created if missing) for this process; ConfigError naming the folder and the
    holder's pid while another live run holds it."""
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK
    owner = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "token": uuid.uuid4().hex,
    }
    text = json.dumps(owner) + "\n"
    for _ in range(3):  # a stale lock taken over, then another run may have been faster
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            held = _read(path)
            if held is None or not _stale(held[1]):
                raise ConfigError(_held_message(out, path, held)) from None
            _take_over(path, held[0], held[1])
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        return OutputLock(out, path, text)
    raise ConfigError(_held_message(out, path, _read(path)))


def release(lock: OutputLock) -> None:
    """Remove the lock file if it is still this holder's."""
    held = _read(lock.path)
    if held is not None and held[0] == lock.text:
        lock.path.unlink(missing_ok=True)


@contextmanager
def locked(out: str | Path) -> Iterator[OutputLock]:
    """`acquire(out)`, released however the block ends."""
    lock = acquire(out)
    try:
        yield lock
    finally:
        release(lock)


def _read(path: Path) -> tuple[str, dict[str, Any]] | None:
    """(text, owner) of a lock file; None while it is missing, being written or unreadable."""
    try:
        text = path.read_text()
        owner = json.loads(text)
    except (OSError, ValueError):
        return None
    return (text, owner) if isinstance(owner, dict) else None


def _stale(owner: dict[str, Any]) -> bool:
    """The lock's pid is not running on this host (on another host it cannot be known)."""
    pid = owner.get("pid")
    if owner.get("host") != socket.gethostname() or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # PermissionError: alive, another user's
        return False
    return False


def _take_over(path: Path, text: str, owner: dict[str, Any]) -> None:
    """Remove the stale lock `text`: moved aside first (atomic), so that a lock another run
    created meanwhile is put back, not deleted."""
    aside = path.with_name(f"{path.name}.stale-{uuid.uuid4().hex[:8]}")
    try:
        os.rename(path, aside)
    except FileNotFoundError:  # another run took it over first
        return
    if aside.read_text() == text:
        aside.unlink()
        log.warning(
            "%s: took over the lock of pid %s (started %s), which is no longer running",
            path.parent,
            owner.get("pid"),
            owner.get("started", "?"),
        )
    else:
        os.replace(aside, path)


def _held_message(out: Path, path: Path, held: tuple[str, dict[str, Any]] | None) -> str:
    if held is None:
        who = "another run (its lock file is being written or unreadable)"
    else:
        owner = held[1]
        who = f"pid {owner.get('pid')} on {owner.get('host')} (since {owner.get('started', '?')})"
    return (
        f"{out}: another croptrack batch is using this output folder: {who}; wait for it to "
        f"finish, or delete {path} if no such run is active"
    )
