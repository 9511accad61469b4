"""`experiment ablation` (the paper's ladder ByteTrack -> +Re-ID -> +Reranking -> +Greedy ->
+NSA = CropTrack) and `experiment association` (greedy vs Hungarian first association)."""

from __future__ import annotations

from pathlib import Path

from croptrack.experiments.report import Summary
from croptrack.experiments.sequences import ExperimentOptions, run_summary
from croptrack.presets import LADDER as PRESET_ORDER

LADDER = PRESET_ORDER[1:]  # the paper's ladder, bottom-up: the presets' order after `default`
ASSOCIATION = ("hungarian", "croptrack")


def ablation(
    dataset: Path, out: Path, options: ExperimentOptions, *, paper: str | None = None
) -> Summary:
    """The ablation ladder on `dataset`; writes `out/{table.md,table.csv,summary.json}`."""
    return run_summary("ablation", LADDER, dataset, out, options, paper=paper)


def association(dataset: Path, out: Path, options: ExperimentOptions) -> Summary:
    """CropTrack with its greedy one-to-many first association vs Hungarian."""
    return run_summary("association", ASSOCIATION, dataset, out, options)
