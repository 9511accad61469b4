"""The one frame loop: detections (+ frames, + features) through the tracker to MOT rows.

Every front door (CLI commands, experiments, the streaming API) drives these functions, so
there is exactly one place where frames, detections, features and the tracker meet.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from croptrack.config import TrackerConfig
from croptrack.errors import InputError
from croptrack.io.frames import open_frames
from croptrack.io.mot import frame_index, load_sequence, tlwh_to_xyxy, xyxy_to_tlwh
from croptrack.tracker import CropTrack, Embedder


@dataclass(frozen=True)
class FrameResult:
    """One frame's tracks: `tracks` is CropTrack's (M, 8) output."""

    frame: int
    tracks: np.ndarray


def frame_detections(
    det: np.ndarray, n_frames: int | None = None
) -> Iterator[tuple[int, np.ndarray]]:
    """(frame number, (N, 6) x1y1x2y2 score cls, row indices into det) for frames 1..n_frames.

    Frames without detections yield empty arrays, so the tracker sees every frame (lost tracks
    age correctly).
    """
    index = frame_index(det[:, 0]) if len(det) else {}
    last = n_frames if n_frames is not None else (int(det[:, 0].max()) if len(det) else 0)
    empty = np.empty(0, dtype=np.intp)
    for f in range(1, last + 1):
        rows = index.get(f, empty)
        d = det[rows]
        yield f, np.column_stack([tlwh_to_xyxy(d[:, 2:6]), d[:, 6], np.zeros(len(d))]), rows


def track_stream(
    tracker: CropTrack,
    detections: Iterable[tuple[int, np.ndarray]],
    frames: Iterable[tuple[int, np.ndarray]] | None = None,
    features: Iterable[np.ndarray | None] | None = None,
) -> Iterator[FrameResult]:
    """Streaming tracking for a robot's loop: (frame, dets) in, that frame's tracks out.

    `frames` (frame number, BGR image) feeds the tracker's embedder; `features` gives
    precomputed per-detection features instead. Both are consumed in step with `detections`.
    """
    frame_iter = iter(frames) if frames is not None else None
    feat_iter = iter(features) if features is not None else None
    for f, dets in detections:
        image = next(frame_iter)[1] if frame_iter is not None else None
        feats = next(feat_iter) if feat_iter is not None else None
        yield FrameResult(f, tracker.update(dets, features=feats, frame=image))


def results_rows(results: Iterable[FrameResult]) -> np.ndarray:
    """MOTChallenge result rows (frame, id, x, y, w, h, score, -1, -1, -1) of a run."""
    rows = [
        np.column_stack(
            [
                np.full(len(r.tracks), r.frame),
                r.tracks[:, 4],
                xyxy_to_tlwh(r.tracks[:, :4]),
                r.tracks[:, 5],
                -np.ones((len(r.tracks), 3)),
            ]
        )
        for r in results
        if len(r.tracks)
    ]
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

    The tracker's frame rate comes from seqinfo.ini when the folder has one. With an embedder,
    frames are read from the sequence's image folder; `features` (aligned with det.txt rows)
    are used instead when given.
    """
    seq = load_sequence(seq_dir)
    if seq.det is None:
        raise InputError(Path(seq_dir) / "det" / "det.txt", "detections not found")
    config = config if config is not None else TrackerConfig()
    if seq.info is not None:
        config = config.replace(frame_rate=float(seq.info.frame_rate))
    n_frames = seq.info.seq_length if seq.info is not None else None
    per_frame = list(frame_detections(seq.det, n_frames))
    feats = [features[rows] for _, _, rows in per_frame] if features is not None else None
    use_frames = embedder is not None and features is None
    tracker = CropTrack(config, embedder=embedder if use_frames else None)
    with open_frames(seq_dir) if use_frames else nullcontext() as frames:
        stream = track_stream(tracker, ((f, d) for f, d, _ in per_frame), frames, feats)
        if progress:
            stream = tqdm(stream, total=len(per_frame), unit="frame", desc=Path(seq_dir).name)
        return results_rows(stream)
