"""A batch end to end: skip what an earlier run finished, submit one task per remaining source
(two with separate embedding), record each outcome in the manifest as it arrives."""

from __future__ import annotations

import os
import uuid
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from croptrack.batch.cluster import completed
from croptrack.batch.jobs import TrackOptions, embed_features, remove_stale, track_to_folder
from croptrack.batch.lock import LOCK, OutputLock, locked
from croptrack.batch.manifest import MANIFEST, Manifest
from croptrack.batch.sources import BatchSource, Skipped
from croptrack.errors import ConfigError
from croptrack.outputs import check_inputs, read_record
from croptrack.report import write_batch_report, write_or_warn
from croptrack.sinks import SUMMARY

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
    overwrite: bool = False,
    lock: OutputLock | None = None,
) -> BatchResult:
    """Track every source not yet done into OUT/<name>/; the manifest is saved after each one.

    With `embed_resources` features are computed by a separate task that needs those worker
    resources (a GPU worker) and sent to the tracking task. A failed source is recorded with
    its error and the others go on. OUT is locked for the run (`lock`, if the caller already
    holds it); an OUT/<name> the manifest does not record as this batch's is refused unless
    `overwrite`.
    """
    out = Path(out).resolve()
    if lock is not None and lock.out != out:
        raise ValueError(f"the lock given is for {lock.out}, not {out}")
    with nullcontext(lock) if lock is not None else locked(out) as held:
        return _run(client, sources, held, options, skipped, embed_resources, progress, overwrite)


def _run(
    client: Client,
    sources: list[BatchSource],
    lock: OutputLock,
    options: TrackOptions,
    skipped: Sequence[Skipped],
    embed_resources: dict[str, float] | None,
    progress: bool,
    overwrite: bool,
) -> BatchResult:
    """run_batch's work, while holding the lock of OUT."""
    out = lock.out
    remove_stale(lock)
    check_out(lock, sources, overwrite=overwrite)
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
    write_or_warn(write_batch_report, out)
    return BatchResult(manifest, done, failed, resumed, [s.name for s in skipped])


def check_sources(out: Path, sources: Sequence[BatchSource], inputs: Sequence[Path] = ()) -> None:
    """ConfigError if an output would change an input: OUT lies inside a source or `inputs`
    (IN), or OUT/<name> is or holds one (`croptrack.outputs.check_inputs`). Call it before
    OUT is made for the lock."""
    names = [s.name for s in sources]
    check_inputs(out, [*names, MANIFEST, LOCK], [*inputs, *(s.path for s in sources)])


def check_out(
    lock: OutputLock,
    sources: Sequence[BatchSource],
    *,
    overwrite: bool,
    inputs: Sequence[Path] = (),
) -> None:
    """ConfigError if an output would change an input (`check_sources`), or OUT/<name> exists
    for a source still to track but is not this batch's output (no pending, done or failed
    record in the manifest): publishing would delete it. With `overwrite` such a folder is
    replaced only if it is a croptrack run's (each of its entries listed in its summary.json);
    a rerun resuming its own manifest passes. Cheap: call it before starting a cluster."""
    out = lock.out
    check_sources(out, sources, inputs)
    manifest = Manifest.load(out)
    ours = ("pending", "done", "failed")
    foreign = [
        s.name
        for s in sources
        if not manifest.is_done(s.name)
        and os.path.lexists(out / s.name)
        and manifest.status(s.name) not in ours
    ]
    if overwrite:
        foreign = [n for n in foreign if not _a_run_folder(out / n)]
        if foreign:
            raise ConfigError(
                f"{out / foreign[0]}: holds files no croptrack run wrote (its summary.json does "
                "not list them), so it is never replaced, also with --overwrite; move it away, "
                "or choose another --out"
            )
    elif foreign:
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        raise ConfigError(
            f"{out}: holds {', '.join(foreign[:3])}{more}, not results recorded in its "
            f"{MANIFEST}; pass --overwrite to replace them, or choose another --out"
        )


def _a_run_folder(folder: Path) -> bool:
    """Whether `folder` holds a croptrack run's outputs and nothing else (its summary.json)."""
    if folder.is_symlink() or not folder.is_dir():
        return False
    listed = read_record(folder / SUMMARY)
    return bool(listed) and all(p.name in listed for p in folder.iterdir())
