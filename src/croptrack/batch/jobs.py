"""The functions Dask workers run: features of a source's detections, and one source tracked into
its own output folder, published atomically (a rename) so that a folder under OUT is complete."""

from __future__ import annotations

import functools
import inspect
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import numpy as np

from croptrack import runs
from croptrack.appearance import Embedder, embedder_factory, get_embedder
from croptrack.batch.lock import OutputLock
from croptrack.errors import ConfigError, CropTrackError
from croptrack.io.source import Source
from croptrack.outputs import STAGING, publish, staging_folder
from croptrack.runs import TrackOptions, check_embeddable, source_features

P = ParamSpec("P")
R = TypeVar("R")


class TaskError(RuntimeError):
    """A source's failure as one message: library exceptions need not unpickle on the client."""


def as_task_error(func: Callable[P, R]) -> Callable[P, R]:
    """Re-raise any failure of `func` as a TaskError whose message says what went wrong."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except TaskError:  # a task calling another: its message is already the one line
            raise
        except CropTrackError as exc:
            raise TaskError(str(exc)) from None
        except Exception as exc:
            raise TaskError(f"{type(exc).__name__}: {exc}") from None

    return wrapper


@functools.lru_cache(maxsize=4)
def _shared_embedder(name: str) -> Embedder | None:
    """One embedder per worker process and name: loading a network per source is wasted time.

    One inference thread: a batch's parallelism is its workers (one per core by default).
    """
    return get_embedder(name, threads=1)


def _reads_det(name: str) -> bool:
    """Whether embedder `name` is built from the source's det.txt (`precomputed`: the .npy
    beside it, read frame by frame), so that one built for a source serves no other."""
    factory, _, _ = embedder_factory(name)
    return "det" in inspect.signature(factory).parameters


def _embedder(name: str, src: Source) -> Embedder | None:
    """The embedder of `name` for `src`: built from the source's det.txt for one that reads
    it, else the worker's shared one (which would ignore the det.txt)."""
    if _reads_det(name):
        return get_embedder(name, threads=1, det=src.det_path)
    return _shared_embedder(name)


@as_task_error
def embed_features(source: str | Path, options: TrackOptions) -> np.ndarray:
    """(det.txt rows, D) float32 features of a source's detections, row i for det row i.

    The task that needs the accelerator: run it on a GPU worker and hand the array to
    `track_to_folder` on any other. Rows of frames past the video's end stay zero.
    """
    src = options.open(source, need_dets=options.detector is None)
    check_embeddable(src, source)  # before an embedder is loaded for nothing
    emb = _embedder(options.embedder, src)
    if emb is None:
        raise ConfigError("separate embedding needs an embedder, not 'none'")
    return source_features(src, emb)


@as_task_error
def track_to_folder(
    source: str | Path,
    out_dir: str | Path,
    options: TrackOptions,
    features: np.ndarray | None = None,
) -> dict[str, Any]:
    """Track one source into `out_dir` (<name>.txt, .mp4, counts.csv, summary.json); its summary.

    `features` (from `embed_features`) replace the embedder. Outputs go to a staging folder
    beside `out_dir` that replaces it only once complete.
    """
    out_dir = Path(out_dir)
    staging = staging_folder(out_dir)
    try:
        summary, stats, _ = runs.track_to_folder(
            source, staging, out_dir.name, options, embedder=_embedder, features=features
        )
        publish(staging, out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return {**summary, "frames": stats.frames, "seconds": round(stats.seconds, 3)}


def remove_stale(lock: OutputLock) -> None:
    """Staging folders left by a run that was killed: never published, never to be.

    Takes the folder's held lock: without it, these could be a live run's staging folders.
    """
    for p in lock.out.glob(f".*{STAGING}*"):
        shutil.rmtree(p, ignore_errors=True)
