"""Crops per second of each embedder's embed(frame, boxes), per crop size and thread count.

One call embeds a batch of boxes of a 960x540 frame (crop, resize, network, pooling), as the
tracker does once per frame. Prints the median over repeats (and the best) as crops/s.

    .venv/bin/python benchmarks/embedder_speed.py [--embedders mobilenet,mobilenet-global,hsv]
        [--sizes 64x64,96x96,128x64,128x128] [--threads 2] [--batch 64] [--repeats 15]

Target (issue 4): mobilenet >= 600 crops/s at 128x64 with 2 threads.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from croptrack.appearance import get_embedder
from croptrack.appearance.base import parse_size

TARGET = ("mobilenet", (128, 64), 2, 600.0)


def scene(n_boxes: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A textured 960x540 frame and `n_boxes` boxes 30..120 px wide and high."""
    frame = rng.integers(0, 256, size=(540, 960, 3), dtype=np.uint8)
    wh = rng.uniform(30, 120, size=(n_boxes, 2))
    xy = rng.uniform(0, [960 - 120, 540 - 120], size=(n_boxes, 2))
    return frame, np.column_stack([xy, xy + wh])


def crops_per_second(embedder: object, frame: np.ndarray, boxes: np.ndarray, repeats: int):
    """(median, best) crops/s of embedder.embed(frame, boxes) after two warm-up calls."""
    for _ in range(2):
        embedder.embed(frame, boxes)  # type: ignore[attr-defined]
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        embedder.embed(frame, boxes)  # type: ignore[attr-defined]
        times.append(time.perf_counter() - t)
    return len(boxes) / float(np.median(times)), len(boxes) / min(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--embedders", default="mobilenet,mobilenet-global,hsv")
    ap.add_argument("--sizes", default="64x64,96x96,128x64,128x128")
    ap.add_argument("--threads", default="2", help="onnxruntime intra-op threads, e.g. 1,2")
    ap.add_argument("--batch", type=int, default=64, help="boxes per embed() call")
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    sizes = [parse_size(s, (64, 64)) for s in args.sizes.split(",")]
    threads = [int(t) for t in args.threads.split(",")]
    frame, boxes = scene(args.batch, np.random.default_rng(0))

    print(f"{os.cpu_count()} CPUs; {args.batch} boxes per call, median (best) of {args.repeats}\n")
    print("| embedder | crop | threads | dim | ms / call | crops/s (best) |")
    print("|---|---|---|---|---|---|")
    results = {}
    for name in args.embedders.split(","):
        for size in sizes:
            for n in threads if name != "hsv" else [1]:
                embedder = get_embedder(name, crop_size=size, threads=n)
                median, best = crops_per_second(embedder, frame, boxes, args.repeats)
                results[name, size, n] = median
                print(
                    f"| {name} | {size[0]}x{size[1]} | {n} | {embedder.dim} | "  # type: ignore[union-attr]
                    f"{1000 * args.batch / median:.1f} | {median:.0f} ({best:.0f}) |",
                    flush=True,
                )
    name, size, n, target = TARGET
    if (name, size, n) in results:
        got = results[name, size, n]
        verdict = "met" if got >= target else "NOT met"
        print(f"\ntarget {name} >= {target:.0f} crops/s at {size[0]}x{size[1]}, {n} threads: "
              f"{got:.0f} crops/s, {verdict}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
