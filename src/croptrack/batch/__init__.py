"""Many sources, many trials: `croptrack batch` and `croptrack tune` on Dask distributed.

A campaign's videos and a parameter sweep's trials are independent tasks, so they run as Dask
tasks, on an in-process `LocalCluster` or on a cluster the user already operates
(`dask scheduler` + `dask worker`, Slurm via dask-jobqueue). The client alone writes the
bookkeeping (`manifest.json`, `trials.jsonl`), atomically, so a stopped run resumes where it
stopped; each worker writes only its own source's output folder, published by a rename.

Modules: `sources` (what IN holds), `jobs` (the functions the workers run), `manifest` (per-source
status, resume), `lock` (one batch at a time per OUT), `cluster` (the Dask client and its progress
bar), `quiet` (a local cluster's workers keep our task errors to one line), `campaign` (a batch end
to end), `tune` (search space sampling, trials store, best trial).

Embedding on other workers: with `embed_resources` (CLI `--embed-resources GPU=1`) each source
becomes two tasks, `embed_features` (constrained to workers started with
`dask worker --resources GPU=1`) returning the (detections, D) features as a Dask result, and
`track_to_folder` consuming them on any worker.
"""

from __future__ import annotations

from croptrack.batch.campaign import BatchResult, run_batch
from croptrack.batch.cluster import dask_client, parse_resources
from croptrack.batch.jobs import embed_features, track_to_folder
from croptrack.batch.manifest import Manifest
from croptrack.batch.sources import BatchSource, find_sources
from croptrack.runs import TrackOptions

__all__ = [
    "BatchResult",
    "BatchSource",
    "Manifest",
    "TrackOptions",
    "dask_client",
    "embed_features",
    "find_sources",
    "parse_resources",
    "run_batch",
    "track_to_folder",
]
