"""summary.json: what ran (config, versions), how fast, how much it found, whether it finished,
and every warning the run gave."""

from __future__ import annotations

import contextvars
import json
import logging
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

import croptrack
from croptrack.eval.counting import unique_objects
from croptrack.files import atomic_write_text

LOGGER = "croptrack"
MAX_WARNINGS = 100  # distinct lines kept; a run that warns per frame says how many more

# The run whose warnings a thread's records belong to. Threads the run starts copy it
# (`croptrack.threads`), so records from its read-ahead and writer threads count as its.
_RUN: contextvars.ContextVar[Warnings | None] = contextvars.ContextVar(
    "croptrack_run", default=None
)


def one_line(text: str) -> str:
    """`text` on one line: its non-blank lines joined by spaces."""
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


class _Relay(logging.Handler):
    """The one handler on the `croptrack` logger while a run collects: hands each record to
    that run, and prints it as one line on stderr where no other handler would show it (a
    handler anywhere hides Python's last-resort printing, which the CLI relies on)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.users = 0  # open collectors; the relay is attached while there is one

    def emit(self, record: logging.LogRecord) -> None:
        line = one_line(record.getMessage())
        run = _RUN.get()
        if run is not None:
            run.add(line)
        if not self._others_handle(record):
            sys.stderr.write(line + "\n")

    def _others_handle(self, record: logging.LogRecord) -> bool:
        """Whether another handler on the record's way up the logger tree takes it."""
        logger: logging.Logger | None = logging.getLogger(record.name)
        while logger is not None:
            if any(h is not self and record.levelno >= h.level for h in logger.handlers):
                return True
            logger = logger.parent if logger.propagate else None
        return False


_relay = _Relay()
_relay_lock = threading.Lock()


class Warnings:
    """Collects the `croptrack` logger's WARNING (and above) records of one run, as distinct
    one-line strings in order (`lines`), from `open` to `close`; also a context manager.

    The run is the thread that opens it and the threads started from it meanwhile (they copy
    its context); another run on another thread collects its own.
    """

    def __init__(self) -> None:
        self.lines: list[str] = []
        self._seen: set[str] = set()
        self._more = 0  # distinct lines past MAX_WARNINGS
        self._lock = threading.Lock()
        self._token: contextvars.Token[Warnings | None] | None = None

    def open(self) -> Warnings:
        """Collect this thread's (and its new threads') warnings from now on."""
        if self._token is None:
            self._token = _RUN.set(self)
            with _relay_lock:
                if _relay.users == 0:
                    logging.getLogger(LOGGER).addHandler(_relay)
                _relay.users += 1
        return self

    def close(self) -> None:
        """Stop collecting (idempotent); `lines` stays."""
        if self._token is None:
            return
        token, self._token = self._token, None
        try:
            _RUN.reset(token)
        except ValueError:  # closed from another context: that one's value is not ours to reset
            pass
        with _relay_lock:
            _relay.users -= 1
            if _relay.users == 0:
                logging.getLogger(LOGGER).removeHandler(_relay)

    def add(self, line: str) -> None:
        """Keep `line` unless it was seen (or MAX_WARNINGS lines are kept: then count it)."""
        with self._lock:
            if self._token is None or line in self._seen:
                return
            self._seen.add(line)
            if len(self.lines) < MAX_WARNINGS:
                self.lines.append(line)
            else:
                self._more += 1

    @property
    def said(self) -> list[str]:
        """The lines, with a last one counting those past MAX_WARNINGS."""
        with self._lock:
            more = [f"... and {self._more} more distinct warnings"] if self._more else []
            return [*self.lines, *more]

    def __enter__(self) -> Warnings:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


def versions() -> dict[str, str]:
    """Versions that decide a run's numbers, for reproducing it."""
    return {
        "croptrack": croptrack.__version__,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "python": platform.python_version(),
    }


class SummarySink:
    """Writes `meta` plus the run's figures on close; the clock runs from creation (make it just
    before the first frame) to the last frame, so writing the outputs is not counted.

    `status` is "done", "interrupted" (Ctrl-C) or "failed" (after `fail(reason)`, with the
    reason as "error"); meta's "outputs" lists only the files that exist when it closes (a
    run that failed before its first frame wrote no video). "warnings" lists the run's
    warnings: those of the `Warnings` collecting where it is made (`track_to_folder` opens one
    before it opens the source), else of its own, open from its creation to its close.
    """

    def __init__(
        self, path: str | Path, *, min_track_length: int = 1, meta: dict[str, Any] | None = None
    ) -> None:
        self.path = Path(path)
        self.min_track_length = min_track_length
        self.meta = dict(meta or {})
        self._frames = 0
        self._last_frame = 0
        self._ids: list[np.ndarray] = []
        self._error: str | None = None
        self._started = self._last_time = time.perf_counter()
        current = _RUN.get()
        self._own = current is None  # no run collecting here: collect from now to close
        self.warnings = Warnings().open() if current is None else current

    def fail(self, reason: str) -> None:
        """The run stopped on an error: the summary says "failed" and why (its first line)."""
        self._error = (reason.strip().splitlines() or ["unknown error"])[0]

    def add(self, frame: int, image: np.ndarray | None, tracks: np.ndarray) -> None:  # noqa: ARG002 (Sink protocol)
        self._last_time = time.perf_counter()
        self._frames += 1
        self._last_frame = frame
        self._ids.append(tracks[:, 4])

    def summary(self, interrupted: bool = False) -> dict[str, Any]:
        """The JSON document: meta first, then frames, seconds, fps, tracks, counted, status,
        warnings, versions."""
        seconds = self._last_time - self._started
        ids = np.concatenate(self._ids) if self._ids else np.empty(0)
        status = "failed" if self._error is not None else "interrupted" if interrupted else "done"
        meta = dict(self.meta)
        if "outputs" in meta:
            folder, own = self.path.parent, self.path.name
            meta["outputs"] = [n for n in meta["outputs"] if n == own or (folder / n).is_file()]
        return {
            **meta,
            "frames": self._frames,
            "last_frame": self._last_frame,
            "seconds": round(seconds, 3),
            "fps": round(self._frames / seconds, 2) if seconds > 0 else None,
            "tracks": unique_objects(ids),
            "counted": unique_objects(ids, self.min_track_length),
            "min_track_length": self.min_track_length,
            "status": status,
            "interrupted": status == "interrupted",
            "error": self._error,
            "warnings": self.warnings.said,
            "versions": versions(),
        }

    def close(self, interrupted: bool = False) -> None:
        if self._own:
            self.warnings.close()
        atomic_write_text(self.path, json.dumps(self.summary(interrupted), indent=2) + "\n")
