"""`experiment ablation` (the paper's ladder ByteTrack -> +Re-ID -> +Reranking -> +Greedy ->
+NSA = CropTrack) and `experiment association` (greedy vs Hungarian first association)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from croptrack.experiments.report import Summary
from croptrack.experiments.sequences import run_summary
from croptrack.presets import LADDER as PRESET_ORDER

LADDER = PRESET_ORDER[1:]  # the paper's ladder, bottom-up: the presets' order after `default`
ASSOCIATION = ("hungarian", "croptrack")


def ablation(
    dataset: Path,
    out: Path,
    *,
    embedder: str,
    cache: Path,
    jobs: int = 1,
    title: str | None = None,
    paper: str | None = None,
    command: str = "",
    overrides: Mapping[str, Any] | None = None,
) -> Summary:
    """The ablation ladder on `dataset`; writes `out/{table.md,table.csv,summary.json}`."""
    return run_summary(
        "ablation",
        LADDER,
        dataset,
        out,
        embedder=embedder,
        cache=cache,
        jobs=jobs,
        title=title,
        paper=paper,
        command=command,
        overrides=overrides,
    )


def association(
    dataset: Path,
    out: Path,
    *,
    embedder: str,
    cache: Path,
    jobs: int = 1,
    title: str | None = None,
    command: str = "",
    overrides: Mapping[str, Any] | None = None,
) -> Summary:
    """CropTrack with its greedy one-to-many first association vs Hungarian."""
    return run_summary(
        "association",
        ASSOCIATION,
        dataset,
        out,
        embedder=embedder,
        cache=cache,
        jobs=jobs,
        title=title,
        paper=None,
        command=command,
        overrides=overrides,
    )
