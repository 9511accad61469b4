"""`experiment ablation` (the paper's ladder ByteTrack -> +Re-ID -> +Reranking -> +Greedy ->
+NSA = CropTrack) and `experiment association` (greedy vs Hungarian first association)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from croptrack.experiments.report import Summary, write_outputs
from croptrack.experiments.runner import find_sequences, run_trackers

LADDER = ("bytetrack", "reid", "reranking", "greedy", "croptrack")
ASSOCIATION = ("hungarian", "croptrack")


def _run(
    kind: str,
    trackers: tuple[str, ...],
    dataset: Path,
    out: Path,
    *,
    embedder: str,
    cache: Path,
    jobs: int,
    title: str | None,
    paper: str | None,
    command: str,
    overrides: Mapping[str, Any] | None,
) -> Summary:
    run = run_trackers(
        find_sequences(dataset),
        trackers,
        embedder=embedder,
        cache=cache,
        out=out,
        jobs=jobs,
        overrides=overrides,
    )
    summary = Summary(
        kind=kind,
        title=title or f"{kind.capitalize()} on {dataset.name}",
        dataset=str(dataset),
        command=command,
        embedder=embedder,
        sequences=run.sequences,
        rows=run.rows(),
        feature_ms_per_frame=run.feature_ms_per_frame,
        features_computed=run.features_computed,
        paper=paper,
        notes=run.notes,
    )
    write_outputs(summary, out)
    return summary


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
    return _run(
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
    return _run(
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
