"""The one frame loop: detections (+ frames, + features) through the tracker to MOT rows.

Every front door (CLI commands, experiments, the streaming API) drives these functions, so
there is exactly one place where frames, detections, features and the tracker meet:
`track_stream` is the loop; `track_sequence` collects its rows for a MOTChallenge folder,
`run_sinks` feeds it to output writers (`croptrack track`, `croptrack demo`),
`croptrack.experiments.sequences` drives CropTrack presets and other packages' trackers (any
`FrameTracker`) through it, and `embed_detections` uses it to pair frames with detections for
cached features.

What a source is (frames or blank ones, detections, frame rate, name, seqinfo) is resolved
once, by `croptrack.io.source.open_source` (re-exported here with `Source` and `has_images`);
this module only runs the loop over what it found.
"""

from __future__ import annotations

import functools
import itertools
import logging
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import closing, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np
from tqdm.auto import tqdm

from croptrack.appearance import get_embedder
from croptrack.appearance.precomputed import det_features
from croptrack.backfill import Backfill, HeldImages
from croptrack.background import ReadAhead
from croptrack.config import TrackerConfig
from croptrack.detectors import ClassFilter, Detector, keep_classes, load_detector
from croptrack.errors import ConfigError, InputError
from croptrack.io.frames import STREAM_TIMEOUT, open_frames
from croptrack.io.mot import frame_index, frames_without_images, load_sequence, tlwh_to_xyxy
from croptrack.io.source import NO_FRAME_RATE, Source, has_images, open_source
from croptrack.names import DEFAULT_EMBEDDER
from croptrack.outputs import run_inputs
from croptrack.sinks import Sink, feed, mot_rows, output_sinks
from croptrack.sinks.summary import Warnings
from croptrack.sinks.video import check_video_width
from croptrack.tracker import CropTrack, Embedder

log = logging.getLogger(__name__)

T = TypeVar("T")

# onnxruntime threads of the embedder `track_to_folder` builds. It has a pipeline thread of its
# own (see track_stream) beside decoding, tracking and video writing: on two cores one thread
# per stage does more than two threads in one stage, which spend half their time waiting
# (measured: the same features, half the CPU time per frame).
EMBEDDER_THREADS = 1


class FrameTracker(Protocol):
    """What the frame loop drives: CropTrack, or an adapter around another package's tracker.

    `update` takes one frame's (N, 6) x1, y1, x2, y2, score, cls detections, optional (N, D)
    features and the optional BGR frame, and returns that frame's tracks as (M, 8) x1, y1, x2,
    y2, id, score, cls, det_index (ids from 1; det_index -1 where the tracker does not say).
    `reset` forgets every track, so one instance can run video after video.
    A tracker may also hold results back (`backfill_window` frames, `tentative` rows: see
    `CropTrack`); the loop then does (`croptrack.backfill`).
    """

    def update(
        self,
        dets: np.ndarray,
        features: np.ndarray | None = None,  # noqa: ARG002 (FrameTracker protocol)
        frame: np.ndarray | None = None,
    ) -> np.ndarray: ...

    def reset(self) -> None: ...


NO_TRACKS = np.empty((0, 8))


@dataclass(frozen=True)
class FrameResult:
    """One frame's tracks: `tracks` the tracker's (M, 8) output; `image` the frame, if any."""

    frame: int
    tracks: np.ndarray
    image: np.ndarray | None = None


def frame_detections(
    det: np.ndarray, n_frames: int | None = None
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """(frame number, (N, 6) x1y1x2y2 score cls, row indices into det) for frames 1..n_frames.

    Frames without detections yield empty arrays, so the tracker sees every frame (lost tracks
    age correctly). Lazy: consumers stop at their last image, whatever n_frames says.
    """
    index = frame_index(det[:, 0]) if len(det) else {}
    last = n_frames if n_frames is not None else (int(det[:, 0].max()) if len(det) else 0)
    empty = np.empty(0, dtype=np.intp)
    for f in range(1, last + 1):
        rows = index.get(f, empty)
        d = det[rows]
        yield f, np.column_stack([tlwh_to_xyxy(d[:, 2:6]), d[:, 6], np.zeros(len(d))]), rows


def track_stream(
    tracker: FrameTracker,
    detections: Iterable[tuple[int, np.ndarray]] | Detector,
    frames: Iterable[tuple[int, np.ndarray]] | None = None,
    features: Iterable[np.ndarray | None] | None = None,
    *,
    read_ahead: bool = False,
    hold_back: bool = True,
) -> Iterator[FrameResult]:
    """Streaming tracking for a robot's loop: (frame, dets) in, that frame's tracks out.

    `detections` is an iterable of (frame number, (N, 5|6) boxes) or a detector callable
    (image -> (N, 6)) run on each of `frames`. `frames` (frame number, BGR image) go to the
    tracker with every update (CropTrack's embedder and frame-based camera motion, other
    trackers' CMC); `features` gives precomputed per-detection features. All are consumed in
    step; the stream ends when the detections or the frames end. A stream is one video: the
    tracker is reset before its first frame.

    `read_ahead` overlaps the stages on two background threads, a few frames ahead of this
    loop (`croptrack.background.ReadAhead`): one decodes `frames`, the other pairs them with
    the detections (or runs the detector) and computes CropTrack's appearance features with
    its own embedder, exactly as `update` would have; tracking stays here, frame by frame, in
    order, with the same results. Errors from those threads are raised here, at their frame.
    Close the stream (`contextlib.closing`) before closing the frame source: closing stops
    and joins the threads.

    With `hold_back` (and CropTrack's `backfill`), each frame's result comes
    `config.confirm_window` frames late, with the rows of the tracks confirmed since
    (`croptrack.backfill`); the last frames come when the input ends. False: each frame's
    result as `update` returns it, at once (a live loop).
    """
    stages: list[ReadAhead] = []
    try:
        if read_ahead and frames is not None:
            frames = ReadAhead(frames, name="croptrack-decode")
            stages.append(frames)
        if callable(detections):
            if frames is None:
                raise ValueError("a detector callable needs frames to run on")
            inputs: Iterator[tuple[int, np.ndarray | None, np.ndarray]] = _detected(
                detections, frames
            )
        else:
            inputs = _with_frames(detections, frames)
        steps = _steps(inputs, features, _embedder_ahead(tracker) if read_ahead else None)
        if read_ahead:
            steps = ReadAhead(steps, name="croptrack-detect-embed")
            stages.append(steps)
        tracker.reset()
        yield from _tracked(tracker, steps, _backfill(tracker) if hold_back else None)
    finally:
        for stage in reversed(stages):  # the pairing thread reads the decoding one: stop it first
            stage.close()


def _tracked(
    tracker: FrameTracker,
    steps: Iterable[tuple[int, np.ndarray | None, np.ndarray, np.ndarray | None]],
    backfill: Backfill[np.ndarray | bytes | None] | None,
) -> Iterator[FrameResult]:
    """The loop itself: each step through `tracker.update`, through `backfill` if any.

    The frames `backfill` holds come out at the end, and also before an error or Ctrl-C
    raised in the loop goes on, so that a run stopped there writes all it tracked. (A stop in
    the consumer, a sink or the live window's `q`, ends the stream where the outputs are.)
    The images of the frames it holds stay within a budget in bytes (`HeldImages`).
    """
    held = HeldImages(backfill.window if backfill is not None else 0)  # its images, bounded
    try:
        for f, image, dets, feats in steps:
            tracks = tracker.update(dets, features=feats, frame=image)
            if backfill is None:
                yield FrameResult(f, tracks, image)
            else:
                tentative = tracker.tentative  # type: ignore[attr-defined] (CropTrack's)
                yield from _results(backfill.push(f, held.hold(f, image), tracks, tentative), held)
    except GeneratorExit:
        raise
    except BaseException:
        if backfill is not None:
            yield from _results(backfill.flush(), held)
        raise
    if backfill is not None:
        yield from _results(backfill.flush(), held)


def _results(
    released: Iterable[tuple[int, np.ndarray | bytes | None, np.ndarray]], held: HeldImages
) -> Iterator[FrameResult]:
    """The frames a backfill releases, (frame, held image, tracks), as the loop's results."""
    return (FrameResult(f, tracks, held.release(image)) for f, image, tracks in released)


def _backfill(tracker: FrameTracker) -> Backfill[np.ndarray | bytes | None] | None:
    """The backfill of a tracker that has one (CropTrack: `backfill_window` frames and
    `tentative` rows), or None: another tracker, backfill off, or min_hits 1."""
    window = getattr(tracker, "backfill_window", 0)
    return Backfill(window) if window else None


def _embedder_ahead(tracker: FrameTracker) -> Embedder | None:
    """The embedder CropTrack's `update` would run on each frame (features are then computed
    before it, on a reader thread), or None: another tracker, no embedder, appearance off."""
    if isinstance(tracker, CropTrack) and tracker.config.appearance_metric != "none":
        return tracker.embedder
    return None


def _steps(
    inputs: Iterable[tuple[int, np.ndarray | None, np.ndarray]],
    features: Iterable[np.ndarray | None] | None,
    embedder: Embedder | None,
) -> Iterator[tuple[int, np.ndarray | None, np.ndarray, np.ndarray | None]]:
    """(frame, image, dets, features): the given features in step, else `embedder`'s.

    The embedder sees what `CropTrack.update` gives it (the boxes of well-formed dets as
    float64); malformed dets get no features, so that `update` reports them as it always did.
    """
    feat_iter = iter(features) if features is not None else None
    for f, image, dets in inputs:
        feats = next(feat_iter) if feat_iter is not None else None
        if feat_iter is None and embedder is not None and image is not None:
            try:
                d = np.asarray(dets, dtype=np.float64)
            except (TypeError, ValueError):
                d = np.empty(0)
            if d.ndim == 2 and d.shape[1] in (5, 6) and len(d):
                feats = embedder.embed(image, d[:, :4])
        yield f, image, dets, feats


def _with_frames(
    detections: Iterable[tuple[int, np.ndarray]], frames: Iterable[tuple[int, np.ndarray]] | None
) -> Iterator[tuple[int, np.ndarray | None, np.ndarray]]:
    """(frame number, image or None, dets): each detection frame with the image of its number
    (None for a gap: no image of that number), stopping at the end of either input. An image
    whose number no detection frame has is skipped."""
    if frames is None:
        yield from ((f, None, dets) for f, dets in detections)
        return
    frame_iter = iter(frames)
    item = next(frame_iter, None)
    for f, dets in detections:
        while item is not None and item[0] < f:
            item = next(frame_iter, None)
        if item is None:
            return
        image = item[1] if item[0] == f else None
        yield f, image, dets


def _detected(
    detector: Detector, frames: Iterable[tuple[int, np.ndarray]]
) -> Iterator[tuple[int, np.ndarray | None, np.ndarray]]:
    """(frame number, image, `detector`'s boxes) for each frame; a gap in the numbers (an image
    folder's missing image) is a frame without image and boxes, so that tracks age through it.
    A detector that found nothing in the whole source is said at its end."""
    expected, boxes = 1, 0
    for f, image in frames:
        for gap in range(expected, f):  # bounded: ImageFolderFrames limits the gaps
            yield gap, None, np.empty((0, 6))
        dets = detector(image)
        yield f, image, dets
        boxes += len(dets)  # after the tracker took them: it reports malformed output first
        expected = f + 1
    if not boxes and expected > 1:
        log.warning("the detector found no boxes in %d frames: nothing to track", expected - 1)


def detection_streams(
    per_frame: Iterable[tuple[int, np.ndarray, np.ndarray]], features: np.ndarray | None
) -> tuple[Iterator[tuple[int, np.ndarray]], Iterator[np.ndarray] | None]:
    """`frame_detections` as (frame, dets) and each frame's rows of det-aligned `features`:
    two lazy streams for `track_stream`, which takes them in step (no list of every frame)."""
    if features is None:
        return ((f, d) for f, d, _ in per_frame), None
    steps, rows = itertools.tee(per_frame)
    return ((f, d) for f, d, _ in steps), (features[r] for _, _, r in rows)


class _Embedding:
    """A `FrameTracker` that only embeds each frame's boxes (and tracks nothing), so that
    features pair frames with detections exactly as tracking does."""

    def __init__(self, embedder: Embedder) -> None:
        self.embedder = embedder
        self.part: np.ndarray | None = None  # the last frame's features (None: none)

    def update(
        self,
        dets: np.ndarray,
        features: np.ndarray | None = None,  # noqa: ARG002 (FrameTracker protocol)
        frame: np.ndarray | None = None,
    ) -> np.ndarray:
        self.part = None  # frames without boxes cost nothing; a gap has no image to embed
        if len(dets) and frame is not None:
            self.part = np.asarray(self.embedder.embed(frame, dets[:, :4]), np.float32)
        return NO_TRACKS

    def reset(self) -> None:
        self.part = None


def embed_detections(
    embedder: Embedder,
    det: np.ndarray,
    frames: Iterable[tuple[int, np.ndarray]],
    n_frames: int | None = None,
) -> np.ndarray:
    """(rows of det, D) float32 features, row i for det.txt row i, from the frames in step.

    Rows of frames without an image (a gap, or past the last image) stay zero; D is 0 when
    nothing was embedded.
    """
    steps, rows_of = itertools.tee(frame_detections(det, n_frames))
    recorder = _Embedding(embedder)
    stream = track_stream(recorder, ((f, d) for f, d, _ in steps), frames)
    out: np.ndarray | None = None
    for _, (_, _, rows) in zip(stream, rows_of, strict=False):  # in step: tee holds one frame
        if len(rows) and recorder.part is not None:
            if out is None:
                out = np.zeros((len(det), recorder.part.shape[1]), np.float32)
            out[rows] = recorder.part
    return out if out is not None else np.zeros((len(det), 0), np.float32)


def check_embeddable(src: Source, label: str | Path | None = None) -> None:
    """ConfigError (naming `label`, default the source's name) unless `src` has det.txt
    detections and images: what `source_features` needs (checked before loading an embedder)."""
    if src.det is None or not src.images:
        name = label if label is not None else src.name
        raise ConfigError(f"{name}: separate embedding needs det.txt detections and images")


def source_features(src: Source, embedder: Embedder) -> np.ndarray:
    """(det.txt rows, D) float32 features of an opened source's detections, row i for det row
    i (`embed_detections` over its frames; rows of frames past the images' end stay zero).

    What `croptrack batch` embeds on a GPU worker and the experiments cache per sequence.
    """
    check_embeddable(src)
    assert src.det is not None  # checked: for the type checker
    with src.frames as frames:
        return embed_detections(embedder, src.det, frames, src.n_frames)


def results_rows(results: Iterable[FrameResult]) -> np.ndarray:
    """MOTChallenge result rows (frame, id, x, y, w, h, score, -1, -1, -1) of a run."""
    rows = [mot_rows(r.frame, r.tracks) for r in results if len(r.tracks)]
    return np.concatenate(rows) if rows else np.empty((0, 10))


def track_sequence(
    seq_dir: str | Path,
    config: TrackerConfig | None = None,
    *,
    embedder: Embedder | None = None,
    features: np.ndarray | None = None,
    progress: bool = False,
) -> np.ndarray:
    """Track a MOTChallenge sequence folder's det/det.txt; returns its result rows.

    The tracker's frame rate comes from seqinfo.ini when the folder has one. Frames are read
    from the sequence's image folder when the tracker can use them: for the embedder (unless
    `features`, aligned with det.txt rows, are given) or for frame-based camera motion. Without
    images, camera motion from frames is off (as it is for every tracker the experiments compare).
    """
    seq = load_sequence(seq_dir)
    if seq.det is None:
        raise InputError(Path(seq_dir) / "det" / "det.txt", "detections not found")
    config = config if config is not None else TrackerConfig()
    if seq.info is not None:
        config = config.replace(frame_rate=float(seq.info.frame_rate))
    embed = embedder is not None and features is None
    tracker = CropTrack(config, embedder=embedder if embed else None)
    camera = tracker.camera
    use_frames = embed or (camera is not None and camera.uses_frames and has_images(seq_dir))
    if use_frames:  # the images bound the run
        n_frames = seq.info.seq_length if seq.info is not None else None
    else:
        det_file, ini = seq.path / "det" / "det.txt", seq.path / "seqinfo.ini"
        n_frames = frames_without_images(seq.det, det_file, seq.info, ini)
    dets, feats = detection_streams(frame_detections(seq.det, n_frames), features)
    with open_frames(seq_dir, seqinfo=seq.info) if use_frames else nullcontext() as frames:
        stream = track_stream(tracker, dets, frames, feats)
        if progress:
            total = n_frames if n_frames is not None else int(seq.det[:, 0].max(initial=0))
            stream = tqdm(stream, total=total, unit="frame", desc=Path(seq_dir).name)
        return results_rows(stream)


# --------------------------------------------------------------------------- sources and sinks


@dataclass(frozen=True)
class RunStats:
    """How a run through `run_sinks` went."""

    frames: int
    seconds: float

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def run_sinks(
    results: Iterable[FrameResult],
    sinks: Sequence[Sink],
    *,
    total: int | None = None,
    progress: bool = False,
    desc: str | None = None,
) -> RunStats:
    """Feed every frame's result to every sink, with an optional frames/s progress bar.

    The sinks are closed however the loop ends; after Ctrl-C or an error they are closed with
    `interrupted=True` (so what was tracked so far is written) and the exception propagates.
    After an error, sinks that have a `fail(reason)` method (the summary) are told why first.
    A sink whose `close` raises (the video's writer thread failed on a last frame) does not
    keep the later sinks from closing; the sinks after it are told, and its error is raised
    after all are closed (when the loop itself ended without one).
    """
    bar = tqdm(total=total, unit="frame", desc=desc, disable=not progress, dynamic_ncols=True)
    frames, interrupted, error = 0, True, None
    started = time.perf_counter()
    try:
        for r in results:
            feed(sinks, r.frame, r.image, r.tracks)
            frames += 1
            bar.update()
        interrupted = False
    except Exception as exc:  # not Ctrl-C: that one is "interrupted", not "failed"
        error = str(exc) or type(exc).__name__
        raise
    finally:
        bar.close()
        seconds = time.perf_counter() - started
        late: BaseException | None = None  # the first error of a sink's close
        for sink in sinks:
            try:
                if error is not None and callable(fail := getattr(sink, "fail", None)):
                    fail(error)
                sink.close(interrupted=interrupted)
            except BaseException as exc:
                late = late or exc
                if error is None and isinstance(exc, Exception):
                    error = str(exc) or type(exc).__name__
        if late is not None:
            if not interrupted:
                raise late
            log.warning("closing the outputs also failed: %s", late)
    return RunStats(frames, seconds)


def track_source(
    src: Source,
    tracker: FrameTracker,
    sinks: Sequence[Sink],
    *,
    detector: Detector | None = None,
    features: np.ndarray | None = None,
    progress: bool = False,
    read_ahead: bool = True,
) -> RunStats:
    """Track `src` into `sinks`; see `run_sinks`.

    Detections are its det.txt, or `detector` run on its frames. `features` (one row per det.txt
    row, e.g. computed on a GPU worker) replace the tracker's embedder. With `read_ahead`
    (and real images) decoding, detection and embedding run ahead of tracking on threads
    (see `track_stream`); False runs every stage in turn on this thread (same results).
    """
    feats = None
    if detector is not None:
        if not src.images:
            raise InputError(src.name, "a detector needs images, not --no-images")
        detections: Iterable[tuple[int, np.ndarray]] | Detector = detector
        total = src.frames.n_frames
    else:
        if src.det is None:
            raise ValueError("track_source needs det.txt detections or a detector")
        total = src.n_frames
        if features is not None and len(features) != len(src.det):
            raise InputError(src.det_path or src.name, "features do not match the det rows")
        detections, feats = detection_streams(frame_detections(src.det, total), features)
    ahead = read_ahead and src.images
    with src.frames as frames:
        stream = track_stream(tracker, detections, frames, feats, read_ahead=ahead)
        with closing(stream):  # its threads stop before the frame source is released
            return run_sinks(stream, sinks, total=total, progress=progress, desc=src.name)


@dataclass(frozen=True)
class TrackOptions:
    """What `croptrack track` and each source of `croptrack batch` are run with (plain data)."""

    config: TrackerConfig = TrackerConfig()
    config_name: str = "default"
    embedder: str = DEFAULT_EMBEDDER
    crop_size: str | None = None
    detector: str | None = None
    dets: Path | None = None
    images: bool = True
    width: int | None = None
    height: int | None = None
    fps: float | None = None
    min_track_length: int = 5
    video: bool = True
    video_width: int = 0  # --video-width: frames wider are shrunk for the video (0: as they are)
    classes: str | None = None  # --classes: detector classes to keep (ids or names)
    show: bool = False  # a live window (after sinks.show.display_problem found a display)
    timeout: float = STREAM_TIMEOUT  # --timeout: seconds a stream may take to open, each frame

    def __post_init__(self) -> None:
        check_video_width(self.video_width)  # before a batch starts, not at its first video
        if not (isinstance(self.timeout, int | float) and 0 < self.timeout <= 3600):
            raise ConfigError(f"--timeout must be > 0 and at most 3600 s, got {self.timeout!r}")


def _collects_warnings(func: Callable[..., T]) -> Callable[..., T]:
    """`func` run with a `Warnings` open: the summary.json it writes lists every croptrack
    warning from its start, those of opening the source included."""

    @functools.wraps(func)
    def collecting(*args: Any, **kwargs: Any) -> T:
        with Warnings():
            return func(*args, **kwargs)

    return collecting


def _check_frame_rate(options: TrackOptions, src: Source) -> None:
    """ConfigError where a config's own frame_rate is not the source's: the source (or --fps)
    decides, so the file's would be silently replaced (as `--set frame_rate` is refused)."""
    rate = options.config.frame_rate
    if rate != TrackerConfig().frame_rate and rate != src.fps:
        raise ConfigError(
            f"--config {options.config_name}: frame_rate {rate:g} is not the source's "
            f"{src.fps:g} fps (from {src.fps_from}); remove it from the file, or pass --fps "
            f"{rate:g} to run at it"
        )


@_collects_warnings
def track_to_folder(
    source: str | Path,
    out: str | Path,
    name: str | None,
    options: TrackOptions,
    *,
    embedder: Callable[[str, Source], Embedder | None] | None = None,
    features: np.ndarray | None = None,
    progress: bool = False,
    overwrite: bool = True,
    on_source: Callable[[Source], None] | None = None,
) -> tuple[dict, RunStats, Source]:
    """Track one source into `out` (<name>.txt, <name>.mp4, counts.csv, summary.json).

    `embedder(name, source)` builds the embedder (default: `get_embedder`); `features` replace it.
    Earlier results in `out` are replaced, or refused unless `overwrite` (see `output_sinks`).
    `on_source(src)` is told what was opened before the first frame (the CLI says the frame
    rate). Returns the summary, the run's statistics and the opened source.
    """
    if options.dets is not None and options.detector is not None:
        raise ConfigError("give --dets or --detector, not both")
    detect = load_detector(options.detector) if options.detector is not None else None
    if options.classes is not None:
        if detect is None:
            raise ConfigError("--classes keeps a --detector's classes; det.txt boxes have none")
        detect = keep_classes(detect, options.classes)
    src = open_source(
        source,
        dets=options.dets,
        need_dets=detect is None,
        images=options.images,
        width=options.width,
        height=options.height,
        fps=options.fps,
        timeout=options.timeout,
    )
    if on_source is not None:
        on_source(src)
    _check_frame_rate(options, src)
    cfg = options.config.replace(frame_rate=src.fps)
    emb, embedder_used = None, "none"
    if cfg.appearance_metric != "none" and features is None and not src.images:
        features = det_features(options.embedder, src.det_path)  # precomputed: no images needed
    if cfg.appearance_metric != "none" and (src.images or features is not None):
        if features is not None:
            embedder_used = options.embedder
        else:
            if embedder is not None:
                emb = embedder(options.embedder, src)
            else:
                emb = get_embedder(  # det: the context every embedder takes (None: none)
                    options.embedder,
                    crop_size=options.crop_size,
                    threads=EMBEDDER_THREADS,
                    det=src.det_path,
                )
            embedder_used = options.embedder if emb is not None else "none"
    summary = {
        "source": str(source),
        "detections": options.detector if detect is not None else str(src.det_path),
        "images": src.images,
        "config": options.config_name,
        "embedder": embedder_used,
        "frame_rate_from": src.fps_from,
        **({"classes": list(detect.classes)} if isinstance(detect, ClassFilter) else {}),
        "tracker": cfg.to_dict(),
    }
    sinks = output_sinks(
        out,
        name or src.name,
        fps=src.fps,
        min_track_length=options.min_track_length,
        video=options.video,
        video_width=options.video_width,
        summary=summary,
        overwrite=overwrite,
        class_names=detect.names if detect is not None else None,
        show=options.show,
        inputs=run_inputs(source, src, options),
    )
    if src.fps_from == NO_FRAME_RATE:
        log.warning("%s: no frame rate in the source, assuming %g fps", source, src.fps)
    stats = track_source(
        src,
        CropTrack(cfg, embedder=emb),
        sinks,
        detector=detect,
        features=features if cfg.appearance_metric != "none" else None,
        progress=progress,
    )
    return summary, stats, src
