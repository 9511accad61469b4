"""Evaluation: tracking metrics computed by TrackEval, and counting error (with the objects
counted twice, missed and false)."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from croptrack.eval.counting import (
    COUNT_KEYS,
    DEFAULT_MIN_TRACK_LENGTH,
    count_error,
    count_matches,
    count_scores,
    count_sequences,
    unique_objects,
    unseen_objects,
    unseen_sequences,
)
from croptrack.eval.keys import COMBINED, METRIC_KEYS

if TYPE_CHECKING:
    from croptrack.eval.metrics import evaluate, evaluate_arrays

__all__ = [
    "COMBINED",
    "COUNT_KEYS",
    "DEFAULT_MIN_TRACK_LENGTH",
    "METRIC_KEYS",
    "count_error",
    "count_matches",
    "count_scores",
    "count_sequences",
    "evaluate",
    "evaluate_arrays",
    "unique_objects",
    "unseen_objects",
    "unseen_sequences",
]


def __getattr__(name: str) -> Any:
    """`evaluate`, `evaluate_arrays`: TrackEval and SciPy are imported on their first use."""
    if name in ("evaluate", "evaluate_arrays"):
        return getattr(importlib.import_module("croptrack.eval.metrics"), name)
    raise AttributeError(f"module 'croptrack.eval' has no attribute {name!r}")
