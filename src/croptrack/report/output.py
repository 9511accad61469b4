"""Writing a report: atomically, never over a user's file of the same name, recorded in the
run's summary.json (so `--overwrite` replaces it), and never at the cost of the results."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import ParamSpec

from croptrack.errors import ConfigError
from croptrack.files import atomic_write_text
from croptrack.report.html import GENERATOR

log = logging.getLogger(__name__)

P = ParamSpec("P")
REPORT = "report.html"
_HEAD_BYTES = 4096  # the generator mark is in a page's head


def write_page(path: Path, html: str) -> Path:
    """Write `html` to `path` atomically (after `check_page`)."""
    check_page(path)
    atomic_write_text(path, html)
    return path


def check_page(path: Path) -> None:
    """ConfigError if `path` holds a file no croptrack report wrote: a user's page is never
    replaced."""
    if os.path.lexists(path) and not (path.is_file() and is_report(path)):
        raise ConfigError(
            f"{path}: exists and is not a croptrack report, so it is never replaced; move it "
            "away to write the report"
        )


def is_report(path: Path) -> bool:
    """Whether `path` is a page a croptrack report wrote (its head has the generator mark)."""
    try:
        with path.open("rb") as fh:
            return GENERATOR.encode() in fh.read(_HEAD_BYTES)
    except OSError:
        return False


def list_in_summary(summary: Path, name: str = REPORT) -> None:
    """Add `name` to summary.json's `outputs` (rewritten atomically) if it is not there: a rerun
    with --overwrite replaces what that list holds, and a batch replaces only folders whose
    every file it lists."""
    data = json.loads(summary.read_text(encoding="utf-8"))
    outputs = data.get("outputs")
    if isinstance(outputs, list) and name not in outputs:
        data["outputs"] = [*outputs, name]
        atomic_write_text(summary, json.dumps(data, indent=2) + "\n")


def write_or_warn(write: Callable[P, Path], *args: P.args, **kwargs: P.kwargs) -> Path | None:
    """`write(*args, **kwargs)`, or a warning and None if it fails: a report is a view of the
    results, and its failure must not lose or fail the run that wrote them."""
    try:
        return write(*args, **kwargs)
    except Exception as exc:
        where = next((a for a in args if isinstance(a, str | Path)), "")
        log.warning("%s: no %s written (%s); the results are kept", where, REPORT, exc)
        return None
