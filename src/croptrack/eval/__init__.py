"""Evaluation: tracking metrics computed by TrackEval, and counting error."""

from croptrack.eval.counting import (
    COUNT_KEYS,
    DEFAULT_MIN_TRACK_LENGTH,
    count_error,
    count_scores,
    count_sequences,
    unique_objects,
)
from croptrack.eval.metrics import COMBINED, METRIC_KEYS, evaluate, evaluate_arrays

__all__ = [
    "COMBINED",
    "COUNT_KEYS",
    "DEFAULT_MIN_TRACK_LENGTH",
    "METRIC_KEYS",
    "count_error",
    "count_scores",
    "count_sequences",
    "evaluate",
    "evaluate_arrays",
    "unique_objects",
]
