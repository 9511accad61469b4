"""The paper's experiments as functions: compare, ablation, association, noise, and the
report that turns their summaries into docs/results.md (see `croptrack experiment`)."""

from croptrack.experiments.ablation import ablation, association
from croptrack.experiments.compare import compare, default_trackers
from croptrack.experiments.noise import noise
from croptrack.experiments.report import Summary, write_report
from croptrack.experiments.sequences import (
    ExperimentOptions,
    cached_features,
    find_sequences,
    run_trackers,
)

__all__ = [
    "ExperimentOptions",
    "Summary",
    "ablation",
    "association",
    "cached_features",
    "compare",
    "default_trackers",
    "find_sequences",
    "noise",
    "run_trackers",
    "write_report",
]
