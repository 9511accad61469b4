"""Evaluation: tracking metrics computed by TrackEval."""

from croptrack.eval.metrics import COMBINED, METRIC_KEYS, evaluate, evaluate_arrays

__all__ = ["COMBINED", "METRIC_KEYS", "evaluate", "evaluate_arrays"]
