"""A run: one source through the frame loop into output writers, and what it is run with.

`track_to_folder` is `croptrack track` (and each source of `croptrack batch`): it opens the
source (`croptrack.io.source.open_source`), builds the detector, embedder and sinks a
`TrackOptions` names, and runs `track_source`, which feeds `croptrack.loop.track_stream` to
`run_sinks`. `track_sequence` is the same loop over a MOTChallenge sequence folder, its rows
collected (the experiments, `croptrack tune`), and `source_features` the features a run would
compute, for a cache or another worker. Every source is opened by `open_source` once.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import closing, nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm.auto import tqdm

from croptrack.appearance import Embedder, get_embedder
from croptrack.appearance.precomputed import det_features
from croptrack.cmc import get_camera_motion
from croptrack.config import TrackerConfig
from croptrack.config_files import parse_yaml, read_config_text
from croptrack.counting.config import DEFAULT_COUNTING, CountingConfig
from croptrack.counting.tables import resolve_class_names
from croptrack.counting.zones import ZoneSpec
from croptrack.detectors import ClassFilter, Detector, keep_classes, load_detector
from croptrack.errors import ConfigError, InputError
from croptrack.io.frames import STREAM_TIMEOUT
from croptrack.io.source import NO_FRAME_RATE, Source, has_images, open_source
from croptrack.loop import (
    FrameResult,
    FrameTracker,
    detection_streams,
    embed_detections,
    frame_detections,
    results_rows,
    track_stream,
)
from croptrack.names import DEFAULT_EMBEDDER, DEFAULT_MIN_TRACK_LENGTH, PRESETS
from croptrack.outputs import run_inputs
from croptrack.report import write_or_warn, write_run_report
from croptrack.sinks import Sink, feed, output_sinks
from croptrack.sinks.summary import Warnings
from croptrack.sinks.video import check_video_width
from croptrack.tracker import CropTrack

log = logging.getLogger(__name__)

T = TypeVar("T")

# onnxruntime threads of the embedder `track_to_folder` builds. It has a pipeline thread of its
# own (see track_stream) beside decoding, tracking and video writing: on two cores one thread
# per stage does more than two threads in one stage, which spend half their time waiting
# (measured: the same features, half the CPU time per frame).
EMBEDDER_THREADS = 1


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


def _det_streams(
    src: Source, features: np.ndarray | None
) -> tuple[Iterator[tuple[int, np.ndarray]], Iterator[np.ndarray] | None]:
    """The source's det.txt as (frame, dets) for its `n_frames`, with `features` (one row per
    det.txt row) in step: what `track_stream` takes."""
    if src.det is None:
        raise ValueError("track_source needs det.txt detections or a detector")
    if features is not None and len(features) != len(src.det):
        raise InputError(src.det_path or src.name, "features do not match the det rows")
    return detection_streams(frame_detections(src.det, src.n_frames), features)


def _reads_frames(config: TrackerConfig) -> bool:
    """Whether a CropTrack of `config` reads frames without an embedder (its camera motion)."""
    camera = get_camera_motion(config.motion.camera, config.frame_rate)
    return camera is not None and camera.uses_frames


def track_sequence(
    seq_dir: str | Path,
    config: TrackerConfig | None = None,
    *,
    embedder: Embedder | None = None,
    features: np.ndarray | None = None,
    progress: bool = False,
) -> np.ndarray:
    """Track a MOTChallenge sequence folder's det/det.txt; returns its result rows.

    The tracker's frame rate is the source's (seqinfo.ini's) when it has one. Frames are read
    from the sequence's image folder when the tracker can use them: for the embedder (unless
    `features`, aligned with det.txt rows, are given) or for frame-based camera motion. Without
    images, camera motion from frames is off (as it is for every tracker the experiments compare).
    """
    config = config if config is not None else TrackerConfig()
    embed = embedder is not None and features is None
    images = embed or (_reads_frames(config) and has_images(seq_dir))
    src = open_source(seq_dir, images=images)
    if src.fps_from != NO_FRAME_RATE:
        config = config.replace(frame_rate=src.fps)
    tracker = CropTrack(config, embedder=embedder if embed else None)
    dets, feats = _det_streams(src, features)
    with src.frames if images else nullcontext() as frames:  # the images bound the run
        stream = track_stream(tracker, dets, frames, feats)
        if progress:
            stream = tqdm(stream, total=src.n_frames, unit="frame", desc=src.name)
        return results_rows(stream)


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
            feed(sinks, r.frame, r.image, r.tracks, r.detections)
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
        detections, feats = _det_streams(src, features)
        total = src.n_frames
    ahead = read_ahead and src.images
    with src.frames as frames:
        # Blank frames hold nothing to see: the tracker and the backfill get none (a 16k x 16k
        # blank frame guessed from one far box would be 800 MB a frame); the video draws its
        # own black canvas (`VideoSink(blank=...)`).
        shown = frames if src.images else None
        stream = track_stream(tracker, detections, shown, feats, read_ahead=ahead)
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
    min_track_length: int = DEFAULT_MIN_TRACK_LENGTH
    video: bool = True
    video_width: int = 0  # --video-width: frames wider are shrunk for the video (0: as they are)
    classes: str | None = None  # --classes: detector classes to keep (ids or names)
    show: bool = False  # a live window (after sinks.show.display_problem found a display)
    timeout: float = STREAM_TIMEOUT  # --timeout: seconds a stream may take to open, each frame
    class_names: dict[int, str] | None = None  # --class-names (else the detector's, classes.json)
    zones: tuple[ZoneSpec, ...] = ()  # --line, --zone: zones.csv
    # the counting stage's thresholds (NAME.counted.txt; --set counting.KEY=VALUE), None with
    # --no-counting
    counting: CountingConfig | None = DEFAULT_COUNTING

    def __post_init__(self) -> None:
        check_video_width(self.video_width)  # before a batch starts, not at its first video
        if not (isinstance(self.timeout, int | float) and 0 < self.timeout <= 3600):
            raise ConfigError(f"--timeout must be > 0 and at most 3600 s, got {self.timeout!r}")

    def open(self, source: str | Path, *, need_dets: bool = True) -> Source:
        """`source` opened as these options say (`open_source`: --dets, --no-images and the
        blank frames' size, --fps, --timeout); `need_dets=False` where a detector gives boxes."""
        return open_source(
            source,
            dets=self.dets,
            need_dets=need_dets,
            images=self.images,
            width=self.width,
            height=self.height,
            fps=self.fps,
            timeout=self.timeout,
        )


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
    decides, so the file's would be silently replaced (as `--set frame_rate` is refused). A
    file's `frame_rate: 30` counts too, though 30 is the default."""
    rate = options.config.frame_rate
    own = rate != TrackerConfig().frame_rate or _file_sets_frame_rate(options.config_name)
    if own and rate != src.fps:
        raise ConfigError(
            f"--config {options.config_name}: frame_rate {rate:g} is not the source's "
            f"{src.fps:g} fps (from {src.fps_from}); remove it from the file, or pass --fps "
            f"{rate:g} to run at it"
        )


def _file_sets_frame_rate(config_name: str) -> bool:
    """Whether `--config` is a YAML file with a top-level `frame_rate` key (a preset has none)."""
    path = Path(config_name)
    if config_name in PRESETS or not path.is_file():
        return False
    data, _ = parse_yaml(read_config_text(path), str(path))
    return isinstance(data, dict) and "frame_rate" in data


def _detector(options: TrackOptions) -> Detector | None:
    """The run's detector (--detector, keeping the --classes), or None: det.txt boxes."""
    if options.dets is not None and options.detector is not None:
        raise ConfigError("give --dets or --detector, not both")
    detect = load_detector(options.detector) if options.detector is not None else None
    if options.classes is not None:
        if detect is None:
            raise ConfigError("--classes keeps a --detector's classes; det.txt boxes have none")
        detect = keep_classes(detect, options.classes)
    return detect


def _appearance(
    options: TrackOptions,
    cfg: TrackerConfig,
    src: Source,
    embedder: Callable[[str, Source], Embedder | None] | None,
    features: np.ndarray | None,
) -> tuple[Embedder | None, np.ndarray | None, str]:
    """(embedder, features, the embedder's name for the summary) of a run: given features, or
    precomputed ones beside det.txt (no images needed), else an embedder built for the images
    (`embedder(name, src)`, default `get_embedder`); nothing with appearance off or no images."""
    if cfg.appearance.metric == "none":
        return None, None, "none"
    if features is None and not src.images:
        features = det_features(options.embedder, src.det_path)
    if features is not None:
        return None, features, options.embedder
    if not src.images:
        return None, None, "none"
    if embedder is not None:
        emb = embedder(options.embedder, src)
    else:
        emb = get_embedder(  # det: the context every embedder takes (None: none)
            options.embedder,
            crop_size=options.crop_size,
            threads=EMBEDDER_THREADS,
            det=src.det_path,
        )
    return emb, None, options.embedder if emb is not None else "none"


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
    detect = _detector(options)
    src = options.open(source, need_dets=detect is None)
    if on_source is not None:
        on_source(src)
    _check_frame_rate(options, src)
    cfg = options.config.replace(frame_rate=src.fps)
    emb, features, embedder_used = _appearance(options, cfg, src, embedder, features)
    summary = {
        "source": str(source),
        "detections": options.detector if detect is not None else str(src.det_path),
        "images": src.images,
        "config": options.config_name,
        "embedder": embedder_used,
        "frame_rate_from": src.fps_from,
        **({"classes": list(detect.classes)} if isinstance(detect, ClassFilter) else {}),
        "tracker": cfg.to_dict(),
        **({"counting": asdict(options.counting)} if options.counting is not None else {}),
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
        class_names=resolve_class_names(
            options.class_names,
            detect.names if detect is not None else None,
            src.seqinfo_path.parent if src.seqinfo_path is not None else source,  # classes.json
        ),
        show=options.show,
        inputs=run_inputs(source, src, options),
        blank=None if src.images else src.size,
        zones=options.zones,
        counting=options.counting,
    )
    if src.fps_from == NO_FRAME_RATE:
        log.warning("%s: no frame rate in the source, assuming %g fps", source, src.fps)
    stats = track_source(
        src,
        CropTrack(cfg, embedder=emb),
        sinks,
        detector=detect,
        features=features,
        progress=progress,
    )
    write_or_warn(write_run_report, out, name or src.name)  # last: it reads every output
    return summary, stats, src
