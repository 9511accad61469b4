"""A batch end to end: skip what an earlier run finished, submit one task per remaining source
(two with separate embedding), record each outcome in the manifest as it arrives."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from croptrack.batch.jobs import TrackOptions, embed_features, remove_stale, track_to_folder
from croptrack.batch.manifest import Manifest
from croptrack.batch.runner import completed
from croptrack.batch.sources import BatchSource, Skipped

if TYPE_CHECKING:
    from distributed import Client


@dataclass(frozen=True)
class BatchResult:
    """What this run did: sources tracked, failed, already done before, not sources at all."""

    manifest: Manifest
    done: list[str]
    failed: list[str]
    resumed: list[str]
    skipped: list[str]


def run_batch(
    client: Client,
    sources: list[BatchSource],
    out: str | Path,
    options: TrackOptions,
    *,
    skipped: Sequence[Skipped] = (),
    embed_resources: dict[str, float] | None = None,
    progress: bool = True,
) -> BatchResult:
    """Track every source not yet done into OUT/<name>/; the manifest is saved after each one.

    With `embed_resources` features are computed by a separate task that needs those worker
    resources (a GPU worker) and sent to the tracking task. A failed source is recorded with
    its error and the others go on.
    """
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    remove_stale(out)
    manifest = Manifest.load(out)
    for s in skipped:
        manifest.set(s.name, "skipped", source=str(s.path), error=s.reason, save=False)
    resumed = [s.name for s in sources if manifest.is_done(s.name)]
    todo = [s for s in sources if not manifest.is_done(s.name)]
    for s in todo:
        manifest.set(s.name, "pending", source=str(s.path), save=False)
    manifest.save()

    run_id = uuid.uuid4().hex[:8]  # unique task keys: a shared cluster may hold other batches
    futures = {}
    for s in todo:
        features = None
        if embed_resources:
            features = client.submit(
                embed_features,
                str(s.path),
                options,
                key=f"embed-{s.name}-{run_id}",
                resources=embed_resources,
            )
        fut = client.submit(
            track_to_folder,
            str(s.path),
            str(out / s.name),
            options,
            features,
            key=f"track-{s.name}-{run_id}",
        )
        futures[fut] = s
    done, failed = [], []
    for fut in completed(futures, total=len(todo), desc="sources", progress=progress):
        s = futures[fut]
        try:
            summary = fut.result()
        except Exception as exc:
            manifest.finish(s.name, "failed", error=str(exc) or type(exc).__name__)
            failed.append(s.name)
        else:
            manifest.finish(s.name, "done", frames=summary["frames"], seconds=summary["seconds"])
            done.append(s.name)
        fut.release()
    return BatchResult(manifest, done, failed, resumed, [s.name for s in skipped])
