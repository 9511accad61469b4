"""What every experiment shares: sequences, cached features, the trackers on one sequence, timing.

Features are the expensive part of a sweep (an embedder runs on every detection of every
frame), so they are computed once per sequence and embedder, for every det.txt row, and kept
as a .npy named by a hash of the det.txt and of the embedder's model file
(`croptrack.appearance.cache`): every tracker, preset and later run reads the same file, and a
replaced model is recomputed. Trackers are named by strings (`croptrack`,
`roboflow:bytetrack`, ...) so that a sequence's work can be shipped to a Dask worker as plain
data.

Every tracker, CropTrack preset or external, runs through the project's one frame loop
(`croptrack.loop.track_stream`) with the same detections, the same features where it
takes them and, when the sequence has images, the same BGR frames.
"""

from __future__ import annotations

import itertools
import json
import logging
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm.auto import tqdm

from croptrack.appearance import get_embedder
from croptrack.appearance.cache import cache_features, features_cache_file
from croptrack.config import PRESETS, TrackerConfig
from croptrack.counting.config import CountingConfig
from croptrack.counting.counter import ObjectCounter
from croptrack.errors import InputError
from croptrack.eval import COMBINED, DEFAULT_MIN_TRACK_LENGTH, evaluate
from croptrack.eval.counting import count_sequences
from croptrack.experiments.adapters import (
    check_external,
    external_has_cmc,
    external_uses_features,
    make_external,
)
from croptrack.experiments.report import Summary, write_outputs
from croptrack.experiments.trackers import LIVE, SequenceContext, TimedTracker
from croptrack.files import atomic_write_bytes
from croptrack.io.mot import (
    SeqInfo,
    blank_frame_size,
    write_results,
)
from croptrack.io.source import DEFAULT_FPS, find_sequences, has_images, open_source
from croptrack.loop import (
    FrameResult,
    FrameTracker,
    detection_streams,
    frame_detections,
    results_rows,
    track_stream,
)
from croptrack.runs import source_features
from croptrack.tracker import CropTrack

log = logging.getLogger(__name__)

Scores = dict[str, dict[str, float | int]]
T = TypeVar("T")
R = TypeVar("R")


# --------------------------------------------------------------------------- cached features


def feature_path(cache: Path, seq_dir: Path, embedder: str) -> Path:
    """Cache file of `embedder`'s features for `seq_dir`'s det.txt (keyed by its content and
    the embedder's model file's, see `features_cache_file`)."""
    return features_cache_file(cache, Path(seq_dir) / "det" / "det.txt", embedder)


def compute_features(seq_dir: Path, embedder: str) -> np.ndarray:
    """(rows of det.txt, D) float32 features, one embedder batch per frame (`source_features`,
    as `croptrack batch` computes them: through the frame loop, so frames pair with detections
    as in tracking)."""
    seq_dir = Path(seq_dir)
    if not seq_dir.is_dir():
        raise InputError(seq_dir, "sequence folder not found")
    if not (seq_dir / "det" / "det.txt").is_file():
        raise InputError(seq_dir / "det" / "det.txt", "detections not found")
    model = get_embedder(embedder)
    if model is None:
        raise ValueError("compute_features needs an embedder, not 'none'")
    src = open_source(seq_dir)
    out = source_features(src, model)
    # A sequence without a single detection still gets a usable (rows, 1) array.
    return out if out.shape[1] else np.zeros((len(out), 1), dtype=np.float32)


def cached_features(seq_dir: Path, embedder: str, cache: Path) -> tuple[np.ndarray | None, bool]:
    """The sequence's features from the cache, computed and saved first if missing;
    (None, False) for embedder 'none'. The flag says whether they were computed now."""
    if embedder == "none":
        return None, False
    path = feature_path(cache, seq_dir, embedder)
    computed = cache_features(path, lambda: compute_features(seq_dir, embedder))
    return np.load(path, allow_pickle=False), computed


# --------------------------------------------------------------------------- trackers


def own_preset(name: str) -> str | None:
    """The CropTrack preset a tracker name runs (`default`, or `default@live`: the library's
    front door, `update()` frame by frame with nothing held back), None for an external one."""
    preset = name.removesuffix(LIVE)
    return preset if preset in PRESETS else None


def preset_config(name: str, overrides: Mapping[str, Any] | None = None) -> TrackerConfig:
    """Preset `name` (or `name@live`) with the experiment's `--set` overrides (the same for
    every preset)."""
    return TrackerConfig.preset(own_preset(name) or name).replace(**dict(overrides or {}))


def make_tracker(
    name: str, ctx: SequenceContext, overrides: Mapping[str, Any] | None = None
) -> FrameTracker:
    """A fresh tracker called `name`: a CropTrack preset (with `overrides`), or
    `package:tracker` (adapters)."""
    if own_preset(name):
        return CropTrack(preset_config(name, overrides).replace(frame_rate=ctx.frame_rate))
    return make_external(name, ctx)


def check_trackers(names: Iterable[str]) -> list[str]:
    """The names, each a preset or an installed external tracker; ConfigError otherwise."""
    names = list(names)
    for name in names:
        if not own_preset(name):
            check_external(name)
    return names


def uses_features(name: str, overrides: Mapping[str, Any] | None = None) -> bool:
    """Whether tracker `name` reads appearance features (so its rows need them computed)."""
    if own_preset(name):
        return preset_config(name, overrides).appearance.metric != "none"
    return external_uses_features(name)


def frames_note(
    trackers: Sequence[str],
    with_images: int,
    sequences: int,
    overrides: Mapping[str, Any] | None = None,
) -> str:
    """One line for the experiment's outputs: whether trackers got frames, and so which ran
    camera-motion compensation (peers with CMC run it exactly when frames exist)."""
    if with_images == sequences:
        text, state = f"Frames: yes ({sequences} of {sequences} sequences have images)", "on"
    elif with_images == 0:
        text, state = "Frames: no (detections only)", "off"
    else:
        text = f"Frames: on {with_images} of {sequences} sequences (those with images)"
        state = "on (with images only)"
    parts = [text]
    cmc = [t for t in trackers if not own_preset(t) and external_has_cmc(t)]
    if cmc:
        parts.append(f"camera-motion compensation {state} for {', '.join(cmc)}")
    own = {t: preset_config(t, overrides).motion.camera for t in trackers if own_preset(t)}
    if any(m != "none" for m in own.values()):
        moving = ", ".join(f"{t} ({m})" for t, m in own.items() if m != "none")
        parts.append(f"CropTrack camera_motion: {moving}")
    return "; ".join(parts) + "."


# --------------------------------------------------------------------------- one sequence


@dataclass
class SequenceRun:
    """Timings of one sequence's runs: seconds per tracker (its update calls only), frames."""

    name: str
    frames: int
    seconds: dict[str, float]
    feature_seconds: float
    features_computed: bool
    images: bool = False  # whether the trackers were given the sequence's frames


def _context(
    name: str,
    info: SeqInfo | None,
    det: np.ndarray,
    features: bool,
    frames: bool,
    det_path: Path | None = None,
) -> SequenceContext:
    """What adapters are told of a sequence; its size is the one `croptrack track --no-images`
    gives blank frames (adapters allocate a blank frame of this size when there are no images)."""
    rate = float(info.frame_rate) if info is not None else DEFAULT_FPS
    width, height = blank_frame_size(det, det_path, info)
    return SequenceContext(name, rate, width, height, features, frames)


def run_sequence(
    seq_dir: Path,
    trackers: Sequence[str],
    embedder: str,
    cache: Path,
    results: Path,
    overrides: Mapping[str, Any] | None = None,
    staged: Sequence[str] = (),
    counting: CountingConfig | None = None,
) -> SequenceRun:
    """Run every tracker on one sequence with the same detections, cached features and (when
    the sequence has images) frames; write `results/<tracker>/<seq>.txt` (and for those in
    `staged`, the counting stage's `results/<tracker>.counted/<seq>.txt`, with the thresholds
    `counting`, None: its defaults), return the timings.

    The trackers run side by side, one `track_stream` each, in step over one pass of the
    frames: each image is decoded once and then dropped, whatever the sequence's length, and
    no tracker's time includes decoding (see `TimedTracker`).
    """
    src = open_source(seq_dir, images=has_images(seq_dir))
    assert src.det is not None  # opened with need_dets: for the type checker
    started = time.perf_counter()
    need = embedder != "none" and any(uses_features(t, overrides) for t in trackers)
    features, computed = cached_features(seq_dir, embedder, cache) if need else (None, False)
    feature_seconds = time.perf_counter() - started
    # one lazy pass over the frames per tracker, in step (no list of every frame)
    per_frame = itertools.tee(frame_detections(src.det, src.n_frames), len(trackers))
    ctx = _context(
        seq_dir.name, src.seqinfo, src.det, features is not None, src.images, src.det_path
    )
    timed = [TimedTracker(make_tracker(name, ctx, overrides)) for name in trackers]
    collected: list[list[FrameResult]] = [[] for _ in trackers]
    with src.frames if src.images else nullcontext() as frames:  # the images bound the run
        copies = itertools.tee(frames, len(trackers)) if frames is not None else None
        streams = []
        for i, (name, tracker) in enumerate(zip(trackers, timed, strict=True)):
            feats = features if uses_features(name, overrides) else None
            dets, feat_stream = detection_streams(per_frame[i], feats)
            images = copies[i] if copies is not None else None
            held = not name.endswith(LIVE)
            streams.append(track_stream(tracker, dets, images, feat_stream, hold_back=held))
        # what `croptrack track` writes beside the tracks: the counting stage's objects
        stages = {name: ObjectCounter(ctx.frame_rate, counting) for name in staged}
        for step in zip(*streams, strict=True):
            for name, out, r in zip(trackers, collected, step, strict=True):
                out.append(FrameResult(r.frame, r.tracks))  # the tracks only: drop the image
                if name in stages:
                    stages[name].update(r.tracks, r.detections, r.frame, r.image)
    for name, out in zip(trackers, collected, strict=True):
        rows = results_rows(out)
        write_results(results / name.replace(":", "-") / f"{seq_dir.name}.txt", rows)
        if name in stages:
            counted = stages[name].objects()
            write_results(results / f"{name}{STAGE}" / f"{seq_dir.name}.txt", counted)
    seconds = {name: t.seconds for name, t in zip(trackers, timed, strict=True)}
    frames_run = len(collected[0]) if collected else 0
    return SequenceRun(seq_dir.name, frames_run, seconds, feature_seconds, computed, src.images)


# --------------------------------------------------------------------------- many sequences


def parallel_map(fn: Callable[[T], R], items: Sequence[T], jobs: int, desc: str) -> list[R]:
    """fn over items with a progress bar; `jobs` > 1 runs them on the Dask machinery of
    `croptrack batch` (a local cluster of `jobs` single-threaded worker processes)."""
    if jobs <= 1 or len(items) <= 1:
        return [fn(item) for item in tqdm(items, desc=desc, unit="seq", dynamic_ncols=True)]
    from croptrack.batch.cluster import completed, dask_client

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
    with_images: int = 0  # sequences whose frames the trackers were given
    notes: list[str] = field(default_factory=list)  # for the experiment's outputs

    def rows(self) -> list[dict[str, float | int | str]]:
        """A table row per tracker: its COMBINED scores and ms per frame."""
        return [
            {"tracker": t, **self.scores[t][COMBINED], "ms/frame": self.ms_per_frame[t]}
            for t in self.trackers
        ]

    def to_json(self) -> str:
        return json.dumps(self.__dict__, indent=1)


STAGE = ".counted"  # the row (and results folder) of a preset's tracks after the counting stage
# the preset `croptrack track` runs, and as your own loop runs it (`ObjectCounter` there): a
# compare shows the counting stage on the tracks of each
STAGED = ("default", f"default{LIVE}")
COUNT_COLUMNS = ("CountErr", "double", "missed")  # the count's columns of every tracker


def _run_one(
    args: tuple[Path, list[str], str, Path, Path, dict[str, Any], list[str], CountingConfig | None],
) -> SequenceRun:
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
    staged: Sequence[str] = (),
    counting: CountingConfig | None = None,
) -> ExperimentRun:
    """Every tracker on every sequence, scored by TrackEval (`evaluate`) on the written files.

    `overrides` (tracker parameters) apply to every CropTrack preset; they are validated here,
    before any work starts. The trackers in `staged` get a second row, `<tracker>.counted`: the
    counting stage (`croptrack.counting.stitch`) on their tracks, with the thresholds
    `counting` (None: its defaults).
    """
    trackers = check_trackers(trackers)
    overrides = dict(overrides or {})
    preset_config("croptrack", overrides)
    results = out / "results"
    staged = [t for t in trackers if t in staged]  # each with the counting stage on its tracks
    if counting is not None and not staged:
        log.warning("--set counting.*: never read (the counting stage runs on compare's default)")
    items = [
        (s, list(trackers), embedder, cache, results, overrides, staged, counting) for s in seqs
    ]
    runs = parallel_map(_run_one, items, jobs, desc)
    frames = sum(r.frames for r in runs) or 1
    gt_root = seqs[0].parent
    names = [s.name for s in seqs]
    ms = {t: 1000 * sum(r.seconds[t] for r in runs) / frames for t in trackers}
    for t in staged:
        ms[f"{t}{STAGE}"] = ms[t]
    shown = [*trackers, *(f"{t}{STAGE}" for t in staged)]
    scores = {t: evaluate(gt_root, results / t.replace(":", "-"), names) for t in shown}
    for t in shown:  # counting (NTrack's CountErr, objects counted twice, missed) beside them
        rule = 1 if t.endswith(STAGE) else DEFAULT_MIN_TRACK_LENGTH  # the stage's ids all count
        counts = count_sequences(gt_root, results / t.replace(":", "-"), names, rule)
        scores[t][COMBINED].update({k: counts[COMBINED][k] for k in COUNT_COLUMNS})
    run = ExperimentRun(
        trackers=shown,
        scores=scores,
        ms_per_frame=ms,
        feature_ms_per_frame=1000
        * sum(r.feature_seconds for r in runs if r.features_computed)
        / frames,
        features_computed=sum(r.features_computed for r in runs),
        sequences=names,
        with_images=sum(r.images for r in runs),
        notes=[frames_note(trackers, sum(r.images for r in runs), len(runs), overrides)],
    )
    atomic_write_bytes(out / "run.json", run.to_json().encode())
    return run


@dataclass(frozen=True)
class ExperimentOptions:
    """What an experiment runs its trackers with, whatever the experiment (plain data): the
    embedder and its feature cache, sequences run in parallel, the report's section title (None:
    "<Kind> on <dataset>"), the command line it records and tracker parameters for every
    CropTrack preset."""

    embedder: str
    cache: Path
    jobs: int = 1
    title: str | None = None
    command: str = ""
    overrides: Mapping[str, Any] | None = None
    counting: CountingConfig | None = None  # the counting stage's thresholds (None: defaults)


def run_summary(
    kind: str,
    trackers: Sequence[str],
    dataset: Path,
    out: Path,
    options: ExperimentOptions,
    *,
    paper: str | None = None,
    plot: str | None = None,
    notes: Sequence[str] = (),
) -> Summary:
    """`run_trackers` on the sequences of `dataset`, its Summary (the run's notes, then
    `notes`) written to `out` by `write_outputs`: an experiment over one dataset, end to end."""
    run = run_trackers(
        find_sequences(dataset),
        trackers,
        embedder=options.embedder,
        cache=options.cache,
        out=out,
        jobs=options.jobs,
        overrides=options.overrides,
        staged=STAGED if kind == "compare" else (),
        counting=options.counting,
    )
    summary = Summary(
        kind=kind,
        title=options.title or f"{kind.capitalize()} on {dataset.name}",
        dataset=str(dataset),
        command=options.command,
        embedder=options.embedder,
        sequences=run.sequences,
        rows=run.rows(),
        feature_ms_per_frame=run.feature_ms_per_frame,
        features_computed=run.features_computed,
        paper=paper,
        plot=plot,
        notes=[*run.notes, *notes],
    )
    write_outputs(summary, out)
    return summary
