"""Sources per minute of `croptrack batch` on a local Dask cluster of 1 and of 2 workers.

Renders small cotton sequences, then tracks them all (embedder, annotated video and all)
with a fresh output folder per cluster size; worker processes, one thread each.

    .venv/bin/python benchmarks/batch_scaling.py [--sources 8] [--frames 60] [--embedder hsv]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from croptrack.batch import TrackOptions, dask_client, find_sources, run_batch
from croptrack.config import TrackerConfig
from croptrack.data.synth import render_sequence


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, default=8)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--embedder", default="hsv")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    options = TrackOptions(config=TrackerConfig(), embedder=args.embedder)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "in"
        for i in range(args.sources):
            render_sequence("cotton", root, n_frames=args.frames, width=640, height=360, seed=i)
        sources, _ = find_sources(root)
        print(f"{args.sources} sources of {args.frames} frames (640x360), embedder {args.embedder}")
        for n in args.workers:
            with dask_client(workers=n) as client:
                client.wait_for_workers(n)
                started = time.perf_counter()
                result = run_batch(client, sources, Path(tmp) / f"out-{n}", options, progress=False)
                seconds = time.perf_counter() - started
            assert not result.failed, result.failed
            rate = len(result.done) / seconds * 60
            print(f"{n} worker(s): {seconds:6.1f} s, {rate:6.1f} sources/minute")


if __name__ == "__main__":
    main()
