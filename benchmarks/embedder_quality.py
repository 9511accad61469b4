"""Re-identification quality of each embedder on rendered benchmark frames (issue 4).

Renders `--sequences` sequences of each preset (cotton, grapes) into a temporary folder, crops
every ground-truth object at anchor frames t = 1, 11, 21, ... and at t + k (k = 5, 10), and
scores retrieval within a sequence: the query is an object's crop at t + k, the gallery every
object's crop at t. Rank-1 = share of queries whose nearest gallery crop (cosine) is the same
object; mAP = mean average precision (one true match per query, so AP = 1 / its rank).

    .venv/bin/python benchmarks/embedder_quality.py [--sequences 8] [--frames 61] [--seed 1]
        [--sizes 64x64,96x96,128x64,128x128] [--variants main|all|NAME,NAME]

Done when (issue 4): `mobilenet` beats `hsv`. The default embedder was picked from a sweep on
seed 0; the default --seed 1 renders other scenes, so the table is not the data it was tuned on.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from croptrack.appearance import MOBILENET_VARIANTS, Embedder
from croptrack.appearance.base import parse_size
from croptrack.appearance.hsv import HSVEmbedder
from croptrack.data.synth import render_split
from croptrack.io.frames import open_frames
from croptrack.io.mot import frame_index, read_gt, tlwh_to_xyxy

PRESETS = ("cotton", "grapes")
GAPS = (5, 10)
ANCHOR_EVERY = 10


def _mobilenet(**opts: object) -> Callable[[tuple[int, int]], Embedder]:
    def make(size: tuple[int, int]) -> Embedder:
        from croptrack.appearance.mobilenet import MobileNetEmbedder

        return MobileNetEmbedder(crop_size=size, **opts)  # type: ignore[arg-type]

    return make


def _hsv(**opts: object) -> Callable[[tuple[int, int]], Embedder]:
    return lambda size: HSVEmbedder(crop_size=size, **opts)  # type: ignore[arg-type]


# name -> factory(crop size); "L10 4x1" = features.10 map pooled in 4 stripes x 1 column.
MAIN: dict[str, Callable[[tuple[int, int]], Embedder]] = {
    "hsv": _hsv(),
    "hsv+texture": _hsv(texture=True),
    "mobilenet-global (L18 1x1)": _mobilenet(**MOBILENET_VARIANTS["mobilenet-global"]),
    "L18 1x1 + hsv 0.3": _mobilenet(layers=(18,), parts=(1, 1), hsv_weight=0.3),
    "L18 4x1": _mobilenet(layers=(18,), parts=(4, 1), hsv_weight=0.0),
    "L13 4x1": _mobilenet(layers=(13,), parts=(4, 1), hsv_weight=0.0),
    "L10 1x1": _mobilenet(layers=(10,), parts=(1, 1), hsv_weight=0.0),
    "L10 4x1": _mobilenet(layers=(10,), parts=(4, 1), hsv_weight=0.0),
    "L6 4x1": _mobilenet(layers=(6,), parts=(4, 1), hsv_weight=0.0),
    "L13 4x1 + hsv 0.3": _mobilenet(layers=(13,), parts=(4, 1), hsv_weight=0.3),
    "L6 4x1 + hsv 0.3": _mobilenet(layers=(6,), parts=(4, 1), hsv_weight=0.3),
    "mobilenet (L10 4x1 + hsv 0.3)": _mobilenet(**MOBILENET_VARIANTS["mobilenet"]),
}
EXTRA: dict[str, Callable[[tuple[int, int]], Embedder]] = {
    "hsv 6 stripes": _hsv(stripes=6),
    "L16 4x1": _mobilenet(layers=(16,), parts=(4, 1), hsv_weight=0.0),
    "L10 2x2": _mobilenet(layers=(10,), parts=(2, 2), hsv_weight=0.0),
    "L10 6x1": _mobilenet(layers=(10,), parts=(6, 1), hsv_weight=0.0),
    "L6+L13 4x1": _mobilenet(layers=(6, 13), parts=(4, 1), hsv_weight=0.0),
    "L10 4x1 + hsv 0.2": _mobilenet(layers=(10,), parts=(4, 1), hsv_weight=0.2),
    "L10 4x1 + hsv 0.5": _mobilenet(layers=(10,), parts=(4, 1), hsv_weight=0.5),
    "L10 6x1 + hsv 0.3": _mobilenet(layers=(10,), parts=(6, 1), hsv_weight=0.3),
}

# sequence name -> frame -> (gt ids, boxes x1y1x2y2, image)
Frames = dict[str, dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]


def render_frames(root: Path, n_sequences: int, n_frames: int, seed: int) -> Frames:
    """Render both presets and keep the anchor frames (and t + k) of each sequence."""
    anchors = range(1, n_frames - max(GAPS) + 1, ANCHOR_EVERY)
    wanted = {t + d for t in anchors for d in (0, *GAPS)}
    data: Frames = {}
    for preset in PRESETS:
        for seq in render_split(preset, root, n_sequences=n_sequences, seed=seed,
                                n_frames=n_frames):  # fmt: skip
            gt = read_gt(seq / "gt" / "gt.txt")
            rows = frame_index(gt[:, 0])
            kept = {}
            for number, image in open_frames(seq):
                if number in wanted and number in rows:
                    r = rows[number]
                    kept[number] = (gt[r, 1].astype(int), tlwh_to_xyxy(gt[r, 2:6]), image)
            data[seq.name] = kept
    return data


def retrieval(embedder: Embedder, data: Frames, preset: str, gap: int) -> tuple[float, float, int]:
    """Rank-1, mAP and query count for queries `gap` frames after their gallery frame."""
    feats = {
        (seq, n): embedder.embed(image, boxes)
        for seq, frames in data.items()
        if seq.startswith(preset)
        for n, (_, boxes, image) in frames.items()
    }
    ranks: list[np.ndarray] = []
    for seq, frames in data.items():
        if not seq.startswith(preset):
            continue
        for t in sorted(frames):
            if t + gap not in frames or (t - 1) % ANCHOR_EVERY:
                continue
            g_ids, q_ids = frames[t][0], frames[t + gap][0]
            keep = np.isin(q_ids, g_ids)
            if not keep.any():
                continue
            sim = feats[seq, t + gap][keep] @ feats[seq, t].T
            same = q_ids[keep][:, None] == g_ids[None, :]
            # Rank of the true match: gallery items strictly more similar, ties counted against.
            true_sim = sim[same]
            ranks.append(((sim > true_sim[:, None]) | ((sim == true_sim[:, None]) & ~same)).sum(1))
    r = np.concatenate(ranks)
    return float(np.mean(r == 0)), float(np.mean(1.0 / (r + 1))), len(r)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=8, help="sequences per preset")
    ap.add_argument("--frames", type=int, default=61, help="frames per sequence")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sizes", default="64x64,96x96,128x64,128x128", help="crop sizes HxW")
    ap.add_argument("--variants", default="main", help="main, all, or names separated by ,")
    args = ap.parse_args()

    table = {**MAIN, **EXTRA}
    if args.variants == "main":
        names = list(MAIN)
    elif args.variants == "all":
        names = list(table)
    else:
        names = [v.strip() for v in args.variants.split(",")]
        unknown = [v for v in names if v not in table]
        if unknown:
            print(f"unknown variants {unknown}; known: {list(table)}", file=sys.stderr)
            return 2
    sizes = [parse_size(s, (64, 64)) for s in args.sizes.split(",")]

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="croptrack-embq-") as tmp:
        data = render_frames(Path(tmp), args.sequences, args.frames, args.seed)
    print(
        f"rendered {args.sequences} sequences x {len(PRESETS)} presets, {args.frames} frames, "
        f"seed {args.seed} ({time.perf_counter() - t0:.0f} s)\n"
    )
    cols = [(p, k) for p in PRESETS for k in GAPS]
    head = " | ".join(f"{p} k={k} R1 / mAP" for p, k in cols)
    print(f"| variant | crop | {head} | mean R1 / mAP |")
    print("|---|---|" + "---|" * (len(cols) + 1))
    counts: dict[tuple[str, int], int] = {}
    summary: dict[tuple[str, tuple[int, int]], float] = {}
    for name in names:
        for size in sizes:
            embedder = table[name](size)
            scores = []
            for p, k in cols:
                r1, m_ap, n = retrieval(embedder, data, p, k)
                scores.append((r1, m_ap))
                counts[p, k] = n
            mean_r1 = float(np.mean([s[0] for s in scores]))
            mean_ap = float(np.mean([s[1] for s in scores]))
            summary[name, size] = mean_r1
            cells = " | ".join(f"{r1:.3f} / {m:.3f}" for r1, m in scores)
            print(
                f"| {name} | {size[0]}x{size[1]} | {cells} | {mean_r1:.3f} / {mean_ap:.3f} |",
                flush=True,
            )
    print("\nqueries per column: " + ", ".join(f"{p} k={k}: {n}" for (p, k), n in counts.items()))
    best = max(summary, key=summary.__getitem__)
    print(f"best mean rank-1: {best[0]} at {best[1][0]}x{best[1][1]} ({summary[best]:.3f})")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
