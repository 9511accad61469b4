"""`experiment compare`: every preset and every installed external tracker on one dataset,
the paper's comparison table and bubble plot (AssA vs IDP, size ~ HOTA)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from croptrack.config import PRESETS
from croptrack.eval.keys import COMBINED
from croptrack.experiments.adapters import EXTERNAL, external_needs_features, installed
from croptrack.experiments.report import Summary
from croptrack.experiments.sequences import ExperimentOptions, run_summary
from croptrack.io.source import find_sequences
from croptrack.names import DEFAULT_EMBEDDER


def default_trackers(embedder: str = DEFAULT_EMBEDDER) -> list[str]:
    """The presets, then the installed external trackers (those that can run without
    features only, for embedder 'none')."""
    usable = [n for n in EXTERNAL if embedder != "none" or not external_needs_features(n)]
    return [*PRESETS, *(name for name in usable if installed(name))]


def missing_trackers() -> list[str]:
    """External trackers left out because their package is not installed."""
    return [name for name in EXTERNAL if not installed(name)]


def compare(
    dataset: Path,
    out: Path,
    options: ExperimentOptions,
    *,
    trackers: list[str] | None = None,
    paper: str | None = None,
) -> Summary:
    """Run the trackers on `dataset`, write `out/{table.md,table.csv,bubble.png,summary.json}`."""
    notes = []
    if trackers is None and missing_trackers():
        notes.append("Not installed, so not run: " + ", ".join(missing_trackers()) + ".")
    if trackers is None and options.embedder == "none":
        left = [n for n in EXTERNAL if external_needs_features(n)]
        notes.append(
            "Motion only: " + ", ".join(left) + " cannot run without features; "
            "the appearance presets and trackers run on motion alone."
        )
    chosen = trackers or default_trackers(options.embedder)
    notes += counting_floor(dataset)
    return run_summary(
        "compare", chosen, dataset, out, options, paper=paper, plot="bubble.png", notes=notes
    )


def counting_floor(dataset: Path) -> list[str]:
    """A note when some true objects of `dataset` have no detection in any frame (the floor
    under every tracker's `missed`, `croptrack.eval.unseen_sequences`); none otherwise."""
    from croptrack.eval.counting import unseen_sequences
    from croptrack.io.mot import read_gt

    seqs = find_sequences(dataset)
    unseen = unseen_sequences(dataset, [seq.name for seq in seqs])
    if not unseen or not unseen[COMBINED]:
        return []
    gts = (read_gt(seq / "gt" / "gt.txt") for seq in seqs)
    true = sum(len(np.unique(gt[gt[:, 6] != 0, 1])) for gt in gts if len(gt))
    return [
        f"{unseen[COMBINED]} of the {true} true objects ({100 * unseen[COMBINED] / true:.1f} %) "
        "have no detection (IoU > 0.5) in any frame: no tracker can count them, and `missed` "
        "holds them."
    ]
