"""Time and peak memory of the counting stage (`croptrack.counting.count_objects`) on seeded
synthetic runs, and what its options cost against the plain stage in the same process.

A run is T random tracks of 60 frames each (a 5-frame loss every 20 frames, so the stage cuts
and relinks every track twice), scattered over an 8000 x 8000 px scene under a still camera,
and T lone boxes (one frame each, beyond the scene: objects glimpsed once), all given as
det.txt rows too, each box's look one of 36 colours (its track's) with a little noise: 2T true
objects. Prints, per size: seconds (best of --repeat) and tracemalloc peak of the plain stage,
with the looks (`looks=`), and with `alone` (the reach of a lone box's test) at 1000 box sides
instead of 6, each as a ratio to the plain stage, and the objects counted.

    .venv/bin/python benchmarks/counting_speed.py [--tracks 300 3000] [--repeat 3]

Measured (2-core machine, 2026-12-24, T = 300 / 3000): the looks 1.41 / 1.23x the plain
stage's time and 4.1x its peak (the looks themselves: 36 numbers a box), and 5991 objects
counted of 6000 against the plain stage's 5965 (they refuse joins of tracks of other colours);
`alone` 1000 as fast as 6 and in the same memory (a lone box is compared with the tracked
rows near it in time only; before, a KD-tree's neighbour lists grew with the reach: 1.2 GB for
300 lone boxes among 100,000 rows at 1000 box sides). It counts T there, rightly: every lone
box has a tracked row within 1000 box sides.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from collections.abc import Callable

import numpy as np

from croptrack.counting import CountingConfig, count_objects


def scene(n_tracks: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, detections, looks) of a seeded run of `n_tracks` tracks (see the module)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n_tracks):
        first = int(rng.integers(1, 2000))
        x, y = rng.uniform(0, 8000, 2)
        frames = np.arange(first, first + 60)
        frames = frames[(frames - first) % 20 < 15]  # a 5-frame loss every 20 frames
        rows += [[f, k + 1, x, y, 40, 40, 0.9, -1, -1, -1] for f in frames]
    tracks = np.array(rows, dtype=np.float64)
    lone = np.full((n_tracks, 10), -1.0)
    lone[:, 0] = rng.integers(1, 2000, n_tracks)
    lone[:, 2:4] = rng.uniform(9000, 20000, (n_tracks, 2))  # away from every track
    lone[:, 4:7] = (40, 40, 0.9)
    detections = np.vstack([tracks, lone])
    detections[:, 1] = -1
    colour = np.r_[tracks[:, 1] % 36, rng.integers(0, 36, n_tracks)].astype(np.intp)
    looks = rng.uniform(0.0, 0.05, (len(detections), 36))
    looks[np.arange(len(detections)), colour] += 1.0
    return tracks, detections, looks


def measure(run: Callable[[], np.ndarray], repeat: int) -> tuple[float, float, int]:
    """(best seconds, peak MB of the first run, objects counted) of `run`."""
    tracemalloc.start()
    out = run()
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    best = np.inf
    for _ in range(repeat):
        started = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - started)
    return best, peak, len(np.unique(out[:, 1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", type=int, nargs="+", default=[300, 3000])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"{'tracks':>6} {'rows':>7} {'variant':<12} {'s':>7} {'x plain':>8} {'MB':>7} "
          f"{'x plain':>8} {'objects':>8}")  # fmt: skip
    for n in args.tracks:
        rows, dets, looks = scene(n)
        variants = {
            "plain": lambda r=rows, d=dets: count_objects(r, frame_rate=30, detections=d),
            "looks": lambda r=rows, d=dets, lk=looks: count_objects(
                r, frame_rate=30, detections=d, looks=lk
            ),
            "alone 1000": lambda r=rows, d=dets: count_objects(
                r, frame_rate=30, detections=d, config=CountingConfig(alone=1000.0)
            ),
        }
        base = None
        for name, run in variants.items():
            seconds, peak, objects = measure(run, args.repeat)
            base = base or (seconds, peak)
            print(f"{n:>6} {len(rows):>7} {name:<12} {seconds:>7.2f} {seconds / base[0]:>8.2f} "
                  f"{peak:>7.0f} {peak / base[1]:>8.2f} {objects:>8}")  # fmt: skip


if __name__ == "__main__":
    main()
