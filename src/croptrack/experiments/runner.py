"""What every experiment shares: sequences, cached features, one tracker on one sequence, timing.

Features are the expensive part of a sweep (an embedder runs on every detection of every
frame), so they are computed once per sequence and embedder, for every det.txt row, and kept
as a .npy named by the det.txt's content hash: every tracker, preset and later run reads the
same file. Trackers are named by strings (`croptrack`, `roboflow:bytetrack`, ...) so that a
sequence's work can be shipped to a Dask worker as plain data.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np
from tqdm.auto import tqdm

from croptrack.appearance import get_embedder
from croptrack.config import PRESETS, TrackerConfig
from croptrack.errors import InputError
from croptrack.eval import COMBINED, evaluate
from croptrack.io.frames import open_frames
from croptrack.io.mot import SeqInfo, atomic_write_bytes, load_sequence, write_results
from croptrack.pipeline import frame_detections
from croptrack.sinks import mot_rows
from croptrack.tracker import CropTrack

Scores = dict[str, dict[str, float | int]]
T = TypeVar("T")
R = TypeVar("R")


def find_sequences(root: str | Path) -> list[Path]:
    """Sequence folders of `root` (each with gt/gt.txt and det/det.txt), in name order."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "dataset folder not found")
    seqs = sorted(
        p for p in root.iterdir() if (p / "gt" / "gt.txt").is_file() and (p / "det").is_dir()
    )
    if not seqs:
        raise InputError(root, "no sequences found (expected <seq>/gt/gt.txt and det/det.txt)")
    return seqs


# --------------------------------------------------------------------------- cached features


def feature_path(cache: Path, seq_dir: Path, embedder: str) -> Path:
    """Cache file of `embedder`'s features for `seq_dir`'s det.txt (keyed by its content)."""
    digest = hashlib.sha1((seq_dir / "det" / "det.txt").read_bytes()).hexdigest()[:12]
    safe = embedder.replace(":", "_").replace("/", "_")
    return cache / f"{seq_dir.name}-{safe}-{digest}.npy"


def compute_features(seq_dir: Path, embedder: str) -> np.ndarray:
    """(rows of det.txt, D) float32 features, one embedder batch per frame."""
    seq = load_sequence(seq_dir)
    if seq.det is None:
        raise InputError(seq_dir / "det" / "det.txt", "detections not found")
    model = get_embedder(embedder)
    if model is None:
        raise ValueError("compute_features needs an embedder, not 'none'")
    n_frames = seq.info.seq_length if seq.info is not None else None
    out: np.ndarray | None = None
    with open_frames(seq_dir) as frames:
        for (_, image), (_, dets, rows) in zip(
            frames, frame_detections(seq.det, n_frames), strict=False
        ):
            feats = model.embed(image, dets[:, :4])
            if out is None:
                out = np.zeros((len(seq.det), feats.shape[1]), dtype=np.float32)
            out[rows] = feats
    return out if out is not None else np.zeros((len(seq.det), 1), dtype=np.float32)


def cached_features(seq_dir: Path, embedder: str, cache: Path) -> tuple[np.ndarray | None, bool]:
    """The sequence's features from the cache, computed and saved first if missing;
    (None, False) for embedder 'none'. The flag says whether they were computed now."""
    if embedder == "none":
        return None, False
    path = feature_path(cache, seq_dir, embedder)
    if path.is_file():
        return np.load(path), False
    feats = compute_features(seq_dir, embedder)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.npy")
    np.save(tmp, feats)
    tmp.replace(path)
    return feats, True


# --------------------------------------------------------------------------- trackers


class FrameTracker(Protocol):
    """One tracker instance on one sequence: a frame's detections in, MOT rows out."""

    def update(self, frame: int, dets: np.ndarray, features: np.ndarray | None) -> np.ndarray:
        """dets (N, 6) x1 y1 x2 y2 score cls, features (N, D) or None -> (M, 10) MOT rows."""
        ...


@dataclass(frozen=True)
class SequenceContext:
    """What a tracker factory may need to know about the sequence it will run on."""

    name: str
    frame_rate: float
    width: int
    height: int
    features: bool = False  # whether appearance features come with the detections


class _CropTrackRunner:
    def __init__(self, config: TrackerConfig) -> None:
        self.tracker = CropTrack(config)

    def update(self, frame: int, dets: np.ndarray, features: np.ndarray | None) -> np.ndarray:
        return mot_rows(frame, self.tracker.update(dets, features=features))


def preset_config(name: str, overrides: Mapping[str, Any] | None = None) -> TrackerConfig:
    """Preset `name` with the experiment's `--set` overrides (the same for every preset)."""
    return TrackerConfig.preset(name).replace(**dict(overrides or {}))


def make_tracker(
    name: str, ctx: SequenceContext, overrides: Mapping[str, Any] | None = None
) -> FrameTracker:
    """A fresh tracker called `name`: a CropTrack preset (with `overrides`), or
    `package:tracker` (adapters)."""
    if name in PRESETS:
        return _CropTrackRunner(preset_config(name, overrides).replace(frame_rate=ctx.frame_rate))
    from croptrack.experiments.adapters import make_external

    return make_external(name, ctx)


def check_trackers(names: Iterable[str]) -> list[str]:
    """The names, each a preset or an installed external tracker; InputError otherwise."""
    from croptrack.experiments.adapters import check_external

    names = list(names)
    for name in names:
        if name not in PRESETS:
            check_external(name)
    return names


def uses_features(name: str, overrides: Mapping[str, Any] | None = None) -> bool:
    """Whether tracker `name` reads appearance features (so its rows need them computed)."""
    if name in PRESETS:
        return preset_config(name, overrides).appearance_metric != "none"
    from croptrack.experiments.adapters import external_uses_features

    return external_uses_features(name)


# --------------------------------------------------------------------------- one sequence


@dataclass
class SequenceRun:
    """Timings of one sequence's runs: seconds per tracker (tracking loop only), frames."""

    name: str
    frames: int
    seconds: dict[str, float]
    feature_seconds: float
    features_computed: bool


def _context(name: str, info: SeqInfo | None, det: np.ndarray, features: bool) -> SequenceContext:
    if info is not None:
        return SequenceContext(name, float(info.frame_rate), info.width, info.height, features)
    x2 = float((det[:, 2] + det[:, 4]).max(initial=1.0))
    y2 = float((det[:, 3] + det[:, 5]).max(initial=1.0))
    return SequenceContext(name, 30.0, int(np.ceil(x2)), int(np.ceil(y2)), features)


def run_sequence(
    seq_dir: Path,
    trackers: Sequence[str],
    embedder: str,
    cache: Path,
    results: Path,
    overrides: Mapping[str, Any] | None = None,
) -> SequenceRun:
    """Run every tracker on one sequence with the same detections and cached features;
    write `results/<tracker>/<seq>.txt` and return the timings."""
    seq = load_sequence(seq_dir)
    if seq.det is None:
        raise InputError(seq_dir / "det" / "det.txt", "detections not found")
    started = time.perf_counter()
    need = embedder != "none" and any(uses_features(t, overrides) for t in trackers)
    features, computed = cached_features(seq_dir, embedder, cache) if need else (None, False)
    feature_seconds = time.perf_counter() - started
    n_frames = seq.info.seq_length if seq.info is not None else None
    per_frame = list(frame_detections(seq.det, n_frames))
    ctx = _context(seq_dir.name, seq.info, seq.det, features is not None)
    seconds: dict[str, float] = {}
    for name in trackers:
        tracker = make_tracker(name, ctx, overrides)
        feats = features if uses_features(name, overrides) else None
        rows: list[np.ndarray] = []
        t0 = time.perf_counter()
        for f, dets, idx in per_frame:
            rows.append(tracker.update(f, dets, feats[idx] if feats is not None else None))
        seconds[name] = time.perf_counter() - t0
        out = np.concatenate(rows) if rows else np.empty((0, 10))
        write_results(results / name.replace(":", "-") / f"{seq_dir.name}.txt", out)
    return SequenceRun(seq_dir.name, len(per_frame), seconds, feature_seconds, computed)


# --------------------------------------------------------------------------- many sequences


def parallel_map(fn: Callable[[T], R], items: Sequence[T], jobs: int, desc: str) -> list[R]:
    """fn over items with a progress bar; `jobs` > 1 runs them on the Dask machinery of
    `croptrack batch` (a local cluster of `jobs` single-threaded worker processes)."""
    if jobs <= 1 or len(items) <= 1:
        return [fn(item) for item in tqdm(items, desc=desc, unit="seq", dynamic_ncols=True)]
    from croptrack.batch.runner import completed, dask_client

    with dask_client(workers=min(jobs, len(items))) as client:
        futures = client.map(fn, items, pure=False)
        for _ in completed(futures, total=len(futures), desc=desc, progress=True):
            pass
        return client.gather(futures)


@dataclass
class ExperimentRun:
    """Scores (TrackEval, per tracker: per sequence and COMBINED) and ms per frame."""

    trackers: list[str]
    scores: dict[str, Scores]
    ms_per_frame: dict[str, float]
    feature_ms_per_frame: float
    features_computed: int
    sequences: list[str] = field(default_factory=list)

    def rows(self) -> list[dict[str, float | int | str]]:
        """A table row per tracker: its COMBINED scores and ms per frame."""
        return [
            {"tracker": t, **self.scores[t][COMBINED], "ms/frame": self.ms_per_frame[t]}
            for t in self.trackers
        ]

    def to_json(self) -> str:
        return json.dumps(self.__dict__, indent=1)


def _run_one(args: tuple[Path, list[str], str, Path, Path, dict[str, Any]]) -> SequenceRun:
    return run_sequence(*args)


def run_trackers(
    seqs: Sequence[Path],
    trackers: Sequence[str],
    *,
    embedder: str,
    cache: Path,
    out: Path,
    jobs: int = 1,
    desc: str = "sequences",
    overrides: Mapping[str, Any] | None = None,
) -> ExperimentRun:
    """Every tracker on every sequence, scored by TrackEval (`evaluate`) on the written files.

    `overrides` (tracker parameters) apply to every CropTrack preset; they are validated here,
    before any work starts.
    """
    trackers = check_trackers(trackers)
    overrides = dict(overrides or {})
    preset_config("croptrack", overrides)
    results = out / "results"
    items = [(s, list(trackers), embedder, cache, results, overrides) for s in seqs]
    runs = parallel_map(_run_one, items, jobs, desc)
    frames = sum(r.frames for r in runs) or 1
    gt_root = seqs[0].parent
    names = [s.name for s in seqs]
    scores = {t: evaluate(gt_root, results / t.replace(":", "-"), names) for t in trackers}
    run = ExperimentRun(
        trackers=list(trackers),
        scores=scores,
        ms_per_frame={t: 1000 * sum(r.seconds[t] for r in runs) / frames for t in trackers},
        feature_ms_per_frame=1000
        * sum(r.feature_seconds for r in runs if r.features_computed)
        / frames,
        features_computed=sum(r.features_computed for r in runs),
        sequences=names,
    )
    atomic_write_bytes(out / "run.json", run.to_json().encode())
    return run
