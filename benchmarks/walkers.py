"""A check set of objects that move on their own: walkers under a static or a panning camera.

The benchmark sets are crops: static objects and a moving camera, so the camera's shift explains
most motion. A field user also has people, animals and machines, which move by themselves (the
hidden check includes such sequences). This script makes boxes-only sequences of walkers
(0.5-3.5 px a frame, turning, stopping and starting again, boxes 90-180 px high in 1920x1080),
14 alive at a time, entering and leaving; the camera is still (`static`) or pans at 2-6 px a
frame (`pan`) or at 10-30 px a frame (`fast`: a drone over a herd). Each at 30 fps and at 10 fps
(every 3rd frame), detections by the noise protocol at levels A and B (`croptrack perturb`): 12
sets of 2 sequences of 900 frames at 30 fps. `--herd` makes and runs four sets of a herd seen from
a drone instead (60 animals in view, small boxes, the fast pan, level B; at 30 fps and every 4th
frame, and other animals at 60 fps and every 4th frame of that, as a drone's 60 fps video): many
objects in view for a few frames only, which the counting stage must not take for a noisy
detector's false boxes (docs/counting.md). `--hiding` makes six sets of walkers that hide
each other (30 alive; the one whose box ends lower in the image is nearer and covers the other):
a walker less than half visible gets no box, as a detector misses a person behind another, and
stays in the truth (its visibility in column 9), as MOTChallenge keeps occluded people.

It then runs our presets on every set and prints HOTA / IDF1 / IDsw (TrackEval). The peers on
the same sets: `croptrack experiment compare DIR/SET -o OUT --trackers roboflow:bytetrack,...
--embedder none`.

    .venv/bin/python benchmarks/walkers.py [--out DIR] [--presets default,bytetrack] [--herd]

Figures (each default against the one before, and the best peer) are in docs/results.md's
preamble and the README's table of the default's departures. The presets on 2026-12-17, HOTA /
IDF1 / IDsw: default (7c1141b) 69.26 / 86.91 / 12 on static1-A (croptrack 62.91 / 81.87 /
23, bytetrack 64.53 / 84.50 / 16), 86.06 / 98.16 / 5 on pan3-B (78.93 / 94.28 / 11, 79.42 / 95.35 /
20).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from croptrack import TrackerConfig
from croptrack.data import perturb_sequence
from croptrack.data.perturb import perturb
from croptrack.eval.metrics import evaluate_arrays
from croptrack.io.mot import SeqInfo, load_sequence, write_det, write_seqinfo
from croptrack.pipeline import track_sequence

WIDTH, HEIGHT, FRAMES, ALIVE, HERD = 1920, 1080, 900, 14, 60
CAMERAS = {"static": 0.0, "pan": 4.0, "fast": 20.0}  # mean pan, px a frame at 30 fps


def walkers(seed: int, pan: float, alive: int = ALIVE) -> np.ndarray:
    """Ground truth (N, 9) frame,id,x,y,w,h,1,1,1 of walkers seen by a (panning) camera,
    `alive` of them at a time."""
    rng = np.random.default_rng(seed)
    rows, objects, next_id, camera = [], [], 0, 0.0
    for f in range(1, FRAMES + 1):
        camera += pan * (1 + 0.5 * np.sin(f / 60))
        while len(objects) < alive:
            next_id += 1
            h = rng.uniform(90, 180)
            w = h * rng.uniform(0.35, 0.5)
            x, y = rng.uniform(0, WIDTH - w), rng.uniform(100, HEIGHT - h)
            speed, heading = rng.uniform(0.5, 3.5), rng.choice([0, np.pi]) + rng.normal(0, 0.4)
            objects.append(
                {"id": next_id, "x": x + camera, "y": y, "w": w, "h": h,
                 "vx": speed * np.cos(heading), "vy": speed * np.sin(heading) * 0.5,
                 "life": rng.integers(150, 700)}
            )  # fmt: skip
        kept = []
        for o in objects:
            if rng.random() < 0.01:  # turn, stop or start again
                speed, heading = rng.uniform(0, 3.5), rng.uniform(0, 2 * np.pi)
                o["vx"], o["vy"] = speed * np.cos(heading), speed * np.sin(heading) * 0.5
            o["x"] += o["vx"]
            o["y"] += o["vy"]
            o["life"] -= 1
            sx = o["x"] - camera
            inside = -o["w"] <= sx <= WIDTH and 0 <= o["y"] and o["y"] + o["h"] <= HEIGHT
            if o["life"] <= 0 or not inside:
                continue
            kept.append(o)
            x1, x2 = max(sx, 0), min(sx + o["w"], WIDTH)
            if x2 - x1 > 5:
                rows.append((f, o["id"], x1, o["y"], x2 - x1, o["h"], 1, 1, 1))
        objects = kept
    return np.array(rows)


def herd(seed: int) -> np.ndarray:
    """Ground truth of a herd seen from a drone: 60 animals in view at a time, boxes 0.4 of a
    walker's (14-72 px), the camera panning 10-30 px a frame."""
    gt = walkers(seed, CAMERAS["fast"], alive=HERD)
    centres = gt[:, 2:4] + gt[:, 4:6] / 2
    gt[:, 4:6] *= 0.4
    gt[:, 2:4] = centres - gt[:, 4:6] / 2
    return gt


def visibility(gt: np.ndarray) -> np.ndarray:
    """(N,) share of each truth box that no nearer box (one whose bottom edge is lower in the
    image) covers, on a 24 x 48 grid of points over the box."""
    vis = np.ones(len(gt))
    u, v = np.meshgrid(np.linspace(0, 1, 24), np.linspace(0, 1, 48))
    for f in np.unique(gt[:, 0]):
        rows = np.nonzero(gt[:, 0] == f)[0]
        x, y, w, h = (gt[rows, c] for c in range(2, 6))
        px = x[:, None, None] + u * w[:, None, None]  # (K, 48, 24) points of each box
        py = y[:, None, None] + v * h[:, None, None]
        nearer = (y + h)[None, :] > (y + h)[:, None]  # (K, K): box m ends lower than box k
        inside = (  # (K, K, 48, 24): box k's points inside box m
            (px[:, None] >= x[None, :, None, None])
            & (px[:, None] <= (x + w)[None, :, None, None])
            & (py[:, None] >= y[None, :, None, None])
            & (py[:, None] <= (y + h)[None, :, None, None])
        )
        covered = (inside & nearer[:, :, None, None]).any(axis=1)
        vis[rows] = 1 - covered.mean(axis=(1, 2))
    return vis


def write_hiding_set(folder: Path, seeds: list[int], pan: float, step: int, level: str) -> Path:
    """`folder` with one sequence of 30 walkers that hide each other per seed: the truth keeps
    every walker (visibility in column 9), the detections (noise protocol at `level`, perturb
    seed = walkers' seed + 7) have none for a walker less than half visible."""
    for s, seed in enumerate(seeds):
        gt = walkers(seed, pan, alive=30)
        gt[:, 8] = visibility(gt)
        seq, gt = write_truth(folder / f"walk-{s:02d}", gt, step)
        seen = gt.copy()
        seen[seen[:, 8] < 0.5, 6] = 0  # not used by the noise protocol: no box
        write_det(
            seq / "det" / "det.txt", perturb(seen, level, width=WIDTH, height=HEIGHT, seed=seed + 7)
        )
    return folder


def make_hiding_sets(root: Path) -> list[Path]:
    """The six sets of walkers that hide each other (seeds 600-601): a still camera and the
    slow pan at 30 and 10 fps, level B, and two at level A."""
    sets = {
        "static1-B": (0.0, 1, "B"),
        "static3-B": (0.0, 3, "B"),
        "pan1-B": (4.0, 1, "B"),
        "pan3-B": (4.0, 3, "B"),
        "static1-A": (0.0, 1, "A"),
        "pan3-A": (4.0, 3, "A"),
    }
    return [
        write_hiding_set(root / f"hiding-{name}", [600, 601], pan, step, level)
        for name, (pan, step, level) in sets.items()
    ]


def write_set(
    folder: Path,
    truths: list[np.ndarray],
    step: int,
    level: str,
    seed: int,
    prefix: str = "walk",
    rate: float = 30.0,
) -> Path:
    """`folder` with one sequence per truth (`prefix`-00, ...; each at `rate` fps), every
    `step`-th frame (renumbered), detections by the noise protocol at `level` (perturb seed
    `seed` + the sequence's index)."""
    for s, gt in enumerate(truths):
        seq, _ = write_truth(folder / f"{prefix}-{s:02d}", gt, step, rate)
        perturb_sequence(seq, level, seed=seed + s)
    return folder


def write_truth(
    seq: Path, gt: np.ndarray, step: int, rate: float = 30.0
) -> tuple[Path, np.ndarray]:
    """`seq` with gt/gt.txt and seqinfo.ini of every `step`-th frame of `gt` (renumbered; `gt`
    at `rate` fps); the sequence's folder and the truth written."""
    if step > 1:
        gt = gt[(gt[:, 0] - 1) % step == 0]
        gt[:, 0] = (gt[:, 0] - 1) // step + 1
    (seq / "gt").mkdir(parents=True, exist_ok=True)
    # %g (6 significant digits): the sets the README's figures were measured on;
    # io.mot.write_gt keeps every digit, which moves the perturbed boxes.
    np.savetxt(seq / "gt" / "gt.txt", gt, delimiter=",", fmt="%g")
    write_seqinfo(seq, SeqInfo(seq.name, rate / step, int(gt[:, 0].max()), WIDTH, HEIGHT))
    return seq, gt


def double_rate(gt: np.ndarray) -> np.ndarray:
    """The truth a camera at twice the simulator's rate sees: frame f renumbered 2f - 1, and
    between two consecutive frames of an object its box halfway (the simulator moves every
    object and the camera in straight steps)."""
    gt = gt[np.lexsort((gt[:, 0], gt[:, 1]))]
    after = (gt[1:, 1] == gt[:-1, 1]) & (gt[1:, 0] == gt[:-1, 0] + 1)
    halfway, following = gt[:-1][after], gt[1:][after]  # copies (boolean indexing)
    halfway[:, 2:6] = (halfway[:, 2:6] + following[:, 2:6]) / 2
    halfway[:, 0] *= 2
    doubled = gt.copy()
    doubled[:, 0] = 2 * gt[:, 0] - 1
    rows = np.vstack([doubled, halfway])
    return rows[np.lexsort((rows[:, 1], rows[:, 0]))]


def make_herd_sets(root: Path) -> list[Path]:
    """The herd's four sets under `root`, level B, 2 sequences each: herd1-B (30 fps) and
    herd4-B (every 4th frame, 7.5 fps); herd60-B, other animals (seeds 500-501) at 60 fps, and
    herd60x4-B, every 4th frame of it (15 fps): a drone's 60 fps video and a run that reads every
    4th frame of it."""
    sets = [
        write_set(root / f"herd{step}-B", [herd(400 + s) for s in range(2)], step, "B", 11, "herd")
        for step in (1, 4)
    ]
    at_60 = [double_rate(herd(500 + s)) for s in range(2)]
    for step, name in ((1, "herd60-B"), (4, "herd60x4-B")):
        sets.append(write_set(root / name, at_60, step, "B", 21, "herd", rate=60.0))
    return sets


def make_sets(root: Path) -> list[Path]:
    """The 12 sets under `root` (static1-B ... fast3-A: camera, frame step, noise level)."""
    return [
        write_set(root / f"{camera}{step}-{level}", [walkers(100 + s, pan) for s in range(2)],
                  step, level, 0)
        for camera, pan in CAMERAS.items()
        for step in (1, 3)
        for level in "BA"
    ]  # fmt: skip


def score(folder: Path, config: TrackerConfig) -> str:
    """HOTA / IDF1 / IDsw of `config` on a set: the mean over its sequences, switches summed."""
    metrics = []
    for seq in sorted(p for p in folder.iterdir() if (p / "gt" / "gt.txt").is_file()):
        result = track_sequence(seq, config)
        sequence = load_sequence(seq)
        n = sequence.info.seq_length if sequence.info else None
        metrics.append(evaluate_arrays(sequence.gt, result, seq.name, num_frames=n)["COMBINED"])
    hota, idf1 = (float(np.mean([m[k] for m in metrics])) for k in ("HOTA", "IDF1"))
    return f"{hota:6.2f} / {idf1:6.2f} / {int(sum(m['IDsw'] for m in metrics)):3d}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="keep the sets here (else a temporary folder)")
    parser.add_argument("--presets", default="default,croptrack,bytetrack")
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--herd", action="store_true", help="the herd's 4 sets instead")
    kind.add_argument("--hiding", action="store_true", help="6 sets of walkers hiding each other")
    args = parser.parse_args()
    presets = args.presets.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        make = make_herd_sets if args.herd else make_hiding_sets if args.hiding else make_sets
        print(f"making the sets in {root} ...", flush=True)
        sets = make(root)
        w = max(len(f.name) for f in sets) + 2
        print(f"{'set':{w}s}" + "".join(f"{p:>26s}" for p in presets))
        print(f"{'':{w}s}" + "".join(f"{'HOTA / IDF1 / IDsw':>26s}" for _ in presets))
        for folder in sets:
            cells = [score(folder, TrackerConfig.preset(p)) for p in presets]
            print(f"{folder.name:{w}s}" + "".join(f"{c:>26s}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
