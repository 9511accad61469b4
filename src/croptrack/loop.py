"""The one frame loop: detections (+ frames, + features) through a tracker to each frame's tracks.

Every front door (the CLI commands, the experiments, the streaming API) drives `track_stream`,
so there is exactly one place where frames, detections, features and the tracker meet. The
tracker is anything with `FrameTracker`'s two methods; a tracker that holds results back
(`HoldsBack`) or embeds its own boxes (`EmbedsAhead`) says so by having the attributes those
protocols name, and the loop asks `isinstance`, never the tracker's class. What a run reads
and writes around the loop (sources, options, sinks) is `croptrack.runs`.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Protocol, cast, runtime_checkable

import numpy as np

from croptrack.appearance import Embedder
from croptrack.backfill import Backfill, HeldImages
from croptrack.crossings import HeldHistory
from croptrack.detectors import Detector
from croptrack.gaps import GapFill
from croptrack.inputs import checked_dets
from croptrack.io.mot import frame_index, mot_rows, tlwh_to_xyxy
from croptrack.smoothing import NO_STATES, FilterStates, Smoother
from croptrack.threads import ReadAhead

log = logging.getLogger(__name__)

NO_TRACKS = np.empty((0, 8))

# (frame number, image or None, detections, features or None): what the tracker gets each frame
Step = tuple[int, np.ndarray | None, np.ndarray, np.ndarray | None]


class FrameTracker(Protocol):
    """What the frame loop drives: CropTrack, or an adapter around another package's tracker.

    `update` takes one frame's (N, 6) x1, y1, x2, y2, score, cls detections, optional (N, D)
    features and the optional BGR frame, and returns that frame's tracks as (M, 8) x1, y1, x2,
    y2, id, score, cls, det_index (ids from 1; det_index -1 where the tracker does not say).
    `reset` forgets every track, so one instance can run video after video.

    Three optional parts, each a protocol the loop checks with `isinstance`: `HoldsBack` (the
    tracker confirms tracks late and offers their earlier rows: the loop then holds results
    back, `croptrack.backfill`), `RefinesHeld` (the held rows are refined: short gaps, smoothing)
    and `EmbedsAhead` (the tracker embeds its boxes itself: with `read_ahead` the loop runs
    that embedder a frame early, on a thread). CropTrack has all three; a tracker with none
    gets each frame's result at once and no read-ahead embedding.
    """

    def update(
        self,
        dets: np.ndarray,
        features: np.ndarray | None = None,
        frame: np.ndarray | None = None,
    ) -> np.ndarray: ...

    def reset(self) -> None: ...


@runtime_checkable
class HoldsBack(Protocol):
    """A tracker whose tracks are confirmed after their first match (ByteTrack's `min_hits`).

    `hold_back(on)`: told once before the first frame whether the loop holds results back (a
    run that writes files: `on`; a live loop: not), the tracker confirms as that loop needs and
    returns the frames within which a track is confirmed or never is (0: nothing held back);
    `tentative`: the last update's (M, 8) rows of tracks matched but not confirmed yet, as
    `update` returns rows. A run that can wait holds each frame back that many frames and
    writes the tentative rows of the tracks confirmed meanwhile.
    """

    def hold_back(self, on: bool) -> int: ...

    @property
    def tentative(self) -> np.ndarray: ...


@runtime_checkable
class EmbedsAhead(Protocol):
    """A tracker that computes its detections' features from the frame when given none.

    `frame_embedder`: the embedder its `update` would run on the frame's boxes (None: it runs
    none). The loop may run it itself, on a thread ahead of `update`, and pass the features in:
    the same features, off the tracking thread.
    """

    @property
    def frame_embedder(self) -> Embedder | None: ...


@runtime_checkable
class RefinesHeld(Protocol):
    """A `HoldsBack` tracker whose held rows are refined before they are written: `gap_fill()`,
    `smoother()` and `id_repairs()` give a new run's parts (croptrack.gaps.GapFill: short gaps
    drawn across; croptrack.smoothing.Smoother: boxes smoothed with the frames after them; None:
    that part is off; croptrack.crossings: ids two crossing tracks swapped given back, a track
    found again on another object given a new id), and `filter_states` the last update's Kalman
    states, which the smoother reads."""

    def gap_fill(self) -> GapFill | None: ...

    def smoother(self) -> Smoother | None: ...

    def id_repairs(self) -> tuple[HeldHistory, ...]: ...

    @property
    def filter_states(self) -> FilterStates: ...


@dataclass(frozen=True)
class FrameResult:
    """One frame's tracks: `tracks` the tracker's (M, 8) output; `image` the frame, if any;
    `detections` the boxes `update` was given for it, which the tracks' det_index name (what
    the counting stage weighs beside the tracks)."""

    frame: int
    tracks: np.ndarray
    image: np.ndarray | None = None
    detections: np.ndarray | None = None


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


def detection_streams(
    per_frame: Iterable[tuple[int, np.ndarray, np.ndarray]], features: np.ndarray | None
) -> tuple[Iterator[tuple[int, np.ndarray]], Iterator[np.ndarray] | None]:
    """`frame_detections` as (frame, dets) and each frame's rows of det-aligned `features`:
    two lazy streams for `track_stream`, which takes them in step (no list of every frame)."""
    if features is None:
        return ((f, d) for f, d, _ in per_frame), None
    steps, rows = itertools.tee(per_frame)
    return ((f, d) for f, d, _ in steps), (features[r] for _, _, r in rows)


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
    loop (`croptrack.threads.ReadAhead`): one decodes `frames`, the other pairs them with
    the detections (or runs the detector) and, for an `EmbedsAhead` tracker, computes the
    features its `update` would have; tracking stays here, frame by frame, in order, with the
    same results. Errors from those threads are raised here, at their frame. Close the stream
    (`contextlib.closing`) before closing the frame source: closing stops and joins the threads.

    With `hold_back` and a `HoldsBack` tracker (CropTrack with `backfill`), each frame's result
    comes the tracker's window late, with the rows of the tracks confirmed since
    (`croptrack.backfill`); the last frames come when the input ends. False: each frame's
    result as `update` returns it, at once (a live loop; CropTrack confirms at its
    `lifecycle.live_min_hits` there, later where more births die short).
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
        yield from _tracked(tracker, steps, _backfill(tracker, hold_back))
    finally:
        for stage in reversed(stages):  # the pairing thread reads the decoding one: stop it first
            stage.close()


def _tracked(
    tracker: FrameTracker,
    steps: Iterable[Step],
    backfill: Backfill[np.ndarray | bytes | None] | None,
) -> Iterator[FrameResult]:
    """The loop itself: each step through `tracker.update`, through `backfill` if any.

    The frames `backfill` holds come out at the end, and also before an error or Ctrl-C
    raised in the loop goes on, so that a run stopped there writes all it tracked. (A stop in
    the consumer, a sink or the live window's `q`, ends the stream where the outputs are.)
    The images of the frames it holds stay within a budget in bytes (`HeldImages`).
    """
    if backfill is None:
        for f, image, dets, feats in steps:
            tracks = tracker.update(dets, features=feats, frame=image)
            yield FrameResult(f, tracks, image, np.asarray(dets))
        return
    holder = cast(HoldsBack, tracker)  # `_backfill` makes one for a HoldsBack tracker only
    smoothed = cast(RefinesHeld, tracker) if backfill.smoother is not None else None
    held = HeldImages(backfill.window)  # its images, bounded
    boxes: dict[int, np.ndarray] = {}  # the detections of the frames it holds
    try:
        for f, image, dets, feats in steps:
            tracks = tracker.update(dets, features=feats, frame=image)
            boxes[f] = np.asarray(dets)
            states = smoothed.filter_states if smoothed is not None else NO_STATES
            released = backfill.push(f, held.hold(f, image), tracks, holder.tentative, states)
            yield from _results(released, held, boxes)
    except GeneratorExit:
        raise
    except BaseException:
        yield from _results(backfill.flush(), held, boxes)
        raise
    yield from _results(backfill.flush(), held, boxes)


def _results(
    released: Iterable[tuple[int, np.ndarray | bytes | None, np.ndarray]],
    held: HeldImages,
    boxes: dict[int, np.ndarray],
) -> Iterator[FrameResult]:
    """The frames a backfill releases, (frame, held image, tracks), as the loop's results, with
    the detections of each (`boxes`, let go as it is released)."""
    return (
        FrameResult(f, tracks, held.release(image), boxes.pop(f, None))
        for f, image, tracks in released
    )


def _backfill(tracker: FrameTracker, on: bool) -> Backfill[np.ndarray | bytes | None] | None:
    """The backfill of a `HoldsBack` tracker told to hold back (`on`) with a window (and a
    `RefinesHeld` tracker's gap fill and smoother), or None: a tracker that does not hold back,
    one told not to (it confirms as a live loop needs), or one whose window is 0 (CropTrack
    with backfill, gaps and smoothing off, or min_hits 1 without them)."""
    window = tracker.hold_back(on) if isinstance(tracker, HoldsBack) else 0
    if not window:
        return None
    if not isinstance(tracker, RefinesHeld):
        return Backfill(window)
    return Backfill(window, tracker.gap_fill(), tracker.smoother(), tracker.id_repairs())


def _embedder_ahead(tracker: FrameTracker) -> Embedder | None:
    """The embedder an `EmbedsAhead` tracker's `update` would run on each frame (features are
    then computed before it, on a reader thread), or None: it runs none, or cannot say."""
    return tracker.frame_embedder if isinstance(tracker, EmbedsAhead) else None


def _steps(
    inputs: Iterable[tuple[int, np.ndarray | None, np.ndarray]],
    features: Iterable[np.ndarray | None] | None,
    embedder: Embedder | None,
) -> Iterator[Step]:
    """(frame, image, dets, features): the given features in step, else `embedder`'s.

    The embedder sees what `CropTrack.update` gives it (the boxes of `inputs.checked_dets`);
    malformed dets get no features, so that `update` reports them as it always did.
    """
    feat_iter = iter(features) if features is not None else None
    for f, image, dets in inputs:
        feats = next(feat_iter) if feat_iter is not None else None
        if feat_iter is None and embedder is not None and image is not None:
            try:
                d = checked_dets(dets)
            except (TypeError, ValueError):
                d = np.empty((0, 6))
            if len(d):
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


def embed_detections(
    embedder: Embedder,
    det: np.ndarray,
    frames: Iterable[tuple[int, np.ndarray]],
    n_frames: int | None = None,
) -> np.ndarray:
    """(rows of det, D) float32 features, row i for det.txt row i, from the frames in step.

    Frames pair with detections and the embedder runs on them exactly as in a tracking run
    with read-ahead (`track_stream`'s own steps). Rows of frames without an image (a gap, or
    past the last image) stay zero; D is 0 when nothing was embedded.
    """
    per_frame, rows_of = itertools.tee(frame_detections(det, n_frames))
    steps = _steps(_with_frames(((f, d) for f, d, _ in per_frame), frames), None, embedder)
    out: np.ndarray | None = None
    for (_, _, _, feats), (_, _, rows) in zip(steps, rows_of, strict=False):  # tee: one frame
        if feats is not None:
            if out is None:
                out = np.zeros((len(det), feats.shape[1]), np.float32)
            out[rows] = feats
    return out if out is not None else np.zeros((len(det), 0), np.float32)


def results_rows(results: Iterable[FrameResult]) -> np.ndarray:
    """MOTChallenge result rows (frame, id, x, y, w, h, score, -1, -1, -1) of a run."""
    rows = [mot_rows(r.frame, r.tracks) for r in results if len(r.tracks)]
    return np.concatenate(rows) if rows else np.empty((0, 10))
