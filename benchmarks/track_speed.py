"""Per-frame time of CropTrack.update() on real detection streams, per preset.

Reads every sequence of ../shared/data/public-detections (TexCot22 cotton, AgriSORT grapes),
gives each detection a random unit feature (1024-d, as the paper's PHA model), and times
update() alone. Prints median and p95 ms/frame per preset and sequence, the ratio to the
`bytetrack` preset measured in the same process, and a scale row with 500 boxes per frame.

Random features are far apart (cosine distance ~1), so no pair passes the appearance gate and
CropTrack skips re-ranking. The `look-alike` row gives vid09_01 features that all share one look
(cosine distance ~0.4, as self-similar crops): every candidate pair is informative and
re-ranking runs on every frame, the tracker's slowest regime.

    .venv/bin/python benchmarks/track_speed.py [--presets croptrack,bytetrack] [--repeats 3]

Targets (issue 2): croptrack median <= 1.0 ms/frame on TexCot22 vid09_01, <= 3x bytetrack.
Issue 10: the default <= 1.0 ms/frame on the look-alike row, where the default of that time
(commit 2ba32c1) ran 1.66 ms, and <= 3x bytetrack. This machine's speed changes several-fold
from day to day, so `--against 2ba32c1` times that commit's code in this process, frame by
frame in turn with today's (the same frames, the same load): the absolute target is then the
ratio 1.0 / 1.66 = 0.60 of that commit's default.
Issue 28: the default <= 1.0 ms/frame on the look-alike row; on 2026-12-23 (a loaded machine)
0.92 ms against 1.07 for that morning's tree, timed as `--against FOLDER` (a copy of the
package not yet committed, e.g. `cp -r src/croptrack /tmp/start/croptrack`): 0.87 of it, 2.3x
bytetrack (docs/speed.md). On 2026-12-24: 0.98-0.99 ms, 0.95-0.96 of `--against 5f52017`.

The last rows are degenerate frames (issue 11): 1000 identical boxes with identical features,
every box overlapping every track. Before candidate lists and neighbour sets were bounded, one
such frame took 24-28 s for `croptrack` and over 200 s for `reference`.
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from croptrack import PRESETS, CropTrack, TrackerConfig
from croptrack.io.mot import frame_index, read_det, tlwh_to_xyxy

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "public-detections"
FEATURE_DIM = 1024


def load_stream(det_path: Path, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per-frame (dets (N, 5) x1y1x2y2 score, unit features (N, 1024) float32)."""
    det = read_det(det_path)
    feats = rng.normal(size=(len(det), FEATURE_DIM)).astype(np.float32)
    feats /= np.linalg.norm(feats, axis=1, keepdims=True)
    index = frame_index(det[:, 0])
    stream = []
    for f in range(1, int(det[:, 0].max()) + 1):
        rows = index.get(f, np.empty(0, dtype=int))
        dets = np.column_stack([tlwh_to_xyxy(det[rows, 2:6]), det[rows, 6]])
        stream.append((dets, feats[rows]))
    return stream


def look_alike(stream: list, rng: np.random.Generator) -> list:
    """The same boxes with features sharing one look: cosine distance ~0.4 between any two."""
    look = rng.normal(size=FEATURE_DIM).astype(np.float32)
    look /= np.linalg.norm(look)
    out = []
    for dets, feats in stream:
        f = 1.2 * look + feats
        out.append((dets, f / np.linalg.norm(f, axis=1, keepdims=True)))
    return out


def scale_stream(n_boxes: int, n_frames: int, rng: np.random.Generator) -> list:
    """Synthetic dense stream: n_boxes objects drifting across a 4K frame."""
    centres = rng.uniform([0, 0], [3840, 2160], size=(n_boxes, 2))
    look = rng.normal(size=(n_boxes, FEATURE_DIM)).astype(np.float32)
    stream = []
    for f in range(n_frames):
        c = centres + [4.0 * f, 0.0] + rng.normal(0, 2, size=centres.shape)
        dets = np.column_stack([c - 30, c + 30, rng.uniform(0.3, 1.0, n_boxes)])
        feats = look + 0.3 * rng.normal(size=look.shape).astype(np.float32)
        stream.append((dets, feats / np.linalg.norm(feats, axis=1, keepdims=True)))
    return stream


def time_preset(preset: str, stream: list, repeats: int) -> np.ndarray:
    """ms per frame of update(), the best of `repeats` runs for each frame (less noise)."""
    best = np.full(len(stream), np.inf)
    tracker = CropTrack(TrackerConfig.preset(preset))
    for _ in range(repeats):
        tracker.reset()
        for i, (dets, feats) in enumerate(stream):
            t0 = time.perf_counter()
            tracker.update(dets, feats)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best * 1000.0


def degenerate(preset: str, n_boxes: int, same_features: bool) -> float:
    """Seconds for the third frame of n identical boxes (tracks exist by then)."""
    rng = np.random.default_rng(0)
    dets = np.tile([100.0, 100.0, 150.0, 150.0, 0.9, 0.0], (n_boxes, 1))
    if same_features:
        feats = np.tile(rng.normal(size=FEATURE_DIM).astype(np.float32), (n_boxes, 1))
    else:
        feats = rng.normal(size=(n_boxes, FEATURE_DIM)).astype(np.float32)
    tracker = CropTrack(TrackerConfig.preset(preset))
    tracker.update(dets, feats)
    tracker.update(dets, feats)
    t0 = time.perf_counter()
    tracker.update(dets, feats)
    return time.perf_counter() - t0


def load_version(ref: str, into: Path) -> ModuleType:
    """`croptrack` as it was at `ref`, a commit of this repository's history or a folder holding
    a copy of the package (a working tree not yet committed), importable beside today's under
    the name croptrack_<ref>: its own imports are renamed to match."""
    name = "croptrack_" + re.sub(r"\W", "_", version_label(ref))
    package = into / name
    if Path(ref).is_dir():
        shutil.copytree(ref, package, ignore=shutil.ignore_patterns("__pycache__"))
    else:
        archive = subprocess.run(
            ["git", "-C", str(REPO), "archive", ref, "src/croptrack"],
            check=True,
            capture_output=True,
        ).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(into, filter="data")
        (into / "src" / "croptrack").rename(package)
    for path in package.rglob("*.py"):
        text = path.read_text()
        text = re.sub(r"\b(from|import) croptrack\b", rf"\1 {name}", text)
        path.write_text(re.sub(r"([\"'])croptrack\.", rf"\1{name}.", text))
    sys.path.insert(0, str(into))
    return importlib.import_module(name)


def version_label(ref: str) -> str:
    """A commit as given; a folder by its parent's name (.../before/croptrack: before)."""
    path = Path(ref)
    return path.resolve().parent.name if path.is_dir() else ref


def against(ref: str, streams: list[tuple[str, list]], repeats: int) -> None:
    """Today's default and bytetrack against `ref`'s (load_version), updated in turn on every
    frame."""
    commit = version_label(ref)
    with tempfile.TemporaryDirectory() as tmp:
        old = load_version(ref, Path(tmp))
        print(f"\nagainst {commit}, in this process, frame by frame in turn (median ms)")
        for name, stream in streams:
            trackers = {
                f"{commit} default": old.CropTrack(old.TrackerConfig()),
                f"{commit} bytetrack": old.CropTrack(old.TrackerConfig.preset("bytetrack")),
                "default": CropTrack(TrackerConfig()),
                "bytetrack": CropTrack(TrackerConfig.preset("bytetrack")),
            }
            best = {key: np.full(len(stream), np.inf) for key in trackers}
            for _ in range(repeats):
                for tracker in trackers.values():
                    tracker.reset()
                for i, (dets, feats) in enumerate(stream):
                    for key, tracker in trackers.items():
                        t0 = time.perf_counter()
                        tracker.update(dets, feats)
                        best[key][i] = min(best[key][i], time.perf_counter() - t0)
            ms = {key: float(np.median(t)) * 1000.0 for key, t in best.items()}
            cells = "  ".join(f"{key} {t:.3f}" for key, t in ms.items())
            ratio = ms["default"] / ms[f"{commit} default"]
            to_bt = (
                ms["default"] / ms["bytetrack"],
                ms[f"{commit} default"] / ms[f"{commit} bytetrack"],
            )
            print(
                f"{name:28s} {cells}  default / {commit}'s: {ratio:.2f}  "
                f"x bytetrack: {to_bt[0]:.2f} ({commit}: {to_bt[1]:.2f})",
                flush=True,
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default=",".join(PRESETS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sequences", default="", help="comma-separated names (default: all)")
    parser.add_argument("--no-degenerate", action="store_true", help="skip the degenerate rows")
    parser.add_argument(
        "--against",
        default="",
        help="also time the default and bytetrack of this commit (git) or package folder",
    )
    args = parser.parse_args()
    presets = [p for p in args.presets.split(",") if p]
    if "bytetrack" not in presets:
        presets.insert(0, "bytetrack")
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} not found (the shared data sits beside the repository)")
        return 0
    rng = np.random.default_rng(0)
    seqs = sorted(SHARED.glob("*/*/det/det.txt"))
    wanted = {s for s in args.sequences.split(",") if s}
    if wanted:
        seqs = [s for s in seqs if s.parents[1].name in wanted]

    print(f"CropTrack update() speed, {FEATURE_DIM}-d features, best of {args.repeats} per frame")
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} CPUs")
    header = f"{'sequence':28s} {'boxes/f':>7s}" + "".join(f" {p:>22s}" for p in presets)
    print(header)
    print(" " * 37 + "".join(f" {'median / p95 (x bt)':>22s}" for _ in presets))
    rows = [(f"{s.parents[2].name}/{s.parents[1].name}", load_stream(s, rng)) for s in seqs]
    rows += [(f"{name} look-alike", look_alike(st, rng)) for name, st in rows if "vid09_01" in name]
    rows.append(("scale: 500 boxes/frame", scale_stream(500, 60, rng)))
    for name, stream in rows:
        boxes = np.mean([len(d) for d, _ in stream])
        ms = {preset: time_preset(preset, stream, args.repeats) for preset in presets}
        base = np.median(ms["bytetrack"])
        cells = [
            f"{np.median(t):6.3f} / {np.percentile(t, 95):6.3f} ({np.median(t) / base:4.1f}x)"
            for t in ms.values()
        ]
        print(f"{name:28s} {boxes:7.1f}" + "".join(f" {c:>22s}" for c in cells), flush=True)
    if args.against:
        # the issue's rows (vid09_01, plain and look-alike), else every sequence asked for
        issue_rows = [r for r in rows if "vid09_01" in r[0]]
        real_rows = [r for r in rows if not r[0].startswith("scale")]
        against(args.against, issue_rows or real_rows, args.repeats)
    if not args.no_degenerate:
        print("\ndegenerate frame: 1000 identical boxes, s for one frame (x bytetrack)")
        for same in (True, False):
            names = ("bytetrack", "default", "croptrack", "reference")
            sec = {p: degenerate(p, 1000, same) for p in names}
            cells = [f"{p} {t:6.2f} s ({t / sec['bytetrack']:5.1f}x)" for p, t in sec.items()]
            label = "identical features" if same else "random features"
            print(f"{label:28s} " + "  ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
