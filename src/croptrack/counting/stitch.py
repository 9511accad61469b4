"""The counting stage: one id per object over a whole sequence, from its track rows (and the
detections they left, where there are some).

A tracker decides frame by frame; a count has the whole video. The stage weighs the tracker's
links across its losses, joins the tracklets that are one object (`linking`: hidden by a
leaf, missed by the detector, and found again under a new id) and drops the tracks whose
evidence says false (`evidence`); `tracklets` holds what each tracklet's ends and the camera's
path say, and `looks`, where there are frames, how each detection looks.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from croptrack.counting.config import CountingConfig
from croptrack.counting.evidence import counts_by_evidence, strongest, track_looks, unexplained
from croptrack.counting.linking import (
    bridged,
    drawn_parts,
    gap_frames,
    link_tracklets,
    relink_losses,
    split_at_losses,
)
from croptrack.counting.tracklets import FrameEdges, box_centres, box_sides, camera_path
from croptrack.errors import ConfigError
from croptrack.io.mot import find_duplicate_ids

__all__ = ["count_objects", "drawn_rows"]

_RUN_GAP = 2  # frames between two detections the tracks left that may still be one run
_RUN_GATE = 1.0  # box sides such a run may stray from the camera's path (parallax at 10 fps)
_LEAVING_REACH = 1.0  # box sides from a track's last box for a run begun there to continue it


def _leaving(runs: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per row of `runs` (detections no track holds, one id per run, in any order), whether it
    is the first of a run of two or more that begins in the frame where a track of `rows` ends,
    within `_LEAVING_REACH` of its last box's side: the object's own box as it leaves the view
    or goes behind another (the tracker took a neighbour's box, or the frame's edge cut its
    own), and the run its next boxes. Left out of the links, the rest of the run may continue
    the track (the two share that frame); a run that continues none keeps it."""
    first, length = _firsts(runs)
    ended, _ = _firsts(rows, last=True)
    first = first[length >= 2]
    aside = np.zeros(len(runs), dtype=bool)
    if len(first) == 0 or len(ended) == 0:
        return aside
    ends = rows[ended[np.argsort(rows[ended, 0], kind="stable")]]  # by frame
    lo = np.searchsorted(ends[:, 0], runs[first, 0], side="left")
    many = np.searchsorted(ends[:, 0], runs[first, 0], side="right") - lo
    # each run's first box against every track end of its frame
    run = np.repeat(np.arange(len(first)), many)
    end = np.repeat(lo - np.cumsum(many) + many, many) + np.arange(many.sum())
    away = np.hypot(*(box_centres(ends[end]) - box_centres(runs[first[run]])).T)
    aside[first[run[away <= _LEAVING_REACH * box_sides(ends[end])]]] = True
    return aside


def _firsts(rows: np.ndarray, last: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(index, length): per id of `rows`, the row of its first frame (its last with `last`)
    and its number of rows."""
    order = np.lexsort((-rows[:, 0] if last else rows[:, 0], rows[:, 1]))
    _, start, length = np.unique(rows[order, 1], return_index=True, return_counts=True)
    return order[start], length


def _relabel(rows: np.ndarray, merged: dict[float, float]) -> None:
    """Each id of `rows` that `merged` maps, replaced in place by its chain's id."""
    ids, label = np.unique(rows[:, 1], return_inverse=True)
    rows[:, 1] = np.array([merged.get(i, i) for i in ids.tolist()])[label]


def count_objects(
    rows: np.ndarray,
    *,
    frame_rate: float,
    detections: np.ndarray | None = None,
    config: CountingConfig | None = None,
    last_frame: int | None = None,
    drawn: np.ndarray | None = None,
    looks: np.ndarray | None = None,
    det_index: np.ndarray | None = None,
) -> np.ndarray:
    """The rows of the objects a count should hold, one id each (MOT rows in, MOT rows out).

    The tracker's links across its losses are weighed first (`relink_after`: a track cut
    there whose parts the links that fit best join), then tracklets of one object are merged
    (`link_tracklets`; the merged track keeps its first tracklet's id) and tracks whose
    evidence says false are dropped (`CountingConfig`): every id of the result counts as one
    object. `detections` (det.txt rows), where given, add the
    objects the tracker never confirmed: the detections no track covers join the association
    as one-row tracklets, and those that end up in no track count by the short tracks' rule,
    from two frames on (from one in the video's `last_frame`, at least the last frame of
    `rows` and `detections`: an object that came into view there had no second); those that
    joined a track link it and are its boxes in their frames where the detector is clean
    (judged by its lone boxes), or where they score as its objects do (a noisy detector's
    other boxes leave the track its own filtered boxes); a run that begins beside a track's
    last box, in its frame, may continue it (`_leaving`).
    Rows are sorted by frame, then id. `drawn` marks rows no detection is behind (a track
    drawn across a detector's miss, croptrack.gaps): they weigh nothing here and follow their
    track's id. `looks`, one row per detection (an appearance feature from its frame; NaN where
    there is none), weigh each link by how its two ends look (`looks.link_evidence`) and let a
    noisy detector's false boxes be told from its objects by how they look as well
    (`evidence._scored_as_false`).
    `det_index`, one per row, is the row's detection among its frame's `detections` (in their
    order; -1: none, a drawn row), as the tracker's update names it: a detection the tracker
    matched is its track's, whatever the written box (filtered, smoothed) overlaps; it also
    gives `drawn` where that is not given (`drawn_rows`).
    """
    config = config if config is not None else CountingConfig()
    if not (np.isfinite(frame_rate) and frame_rate > 0):
        raise ConfigError(f"frame_rate must be > 0, got {frame_rate!r}")
    rows = np.array(rows, dtype=np.float64)
    if len(rows) == 0:
        return rows.reshape(0, max(rows.shape[-1] if rows.ndim == 2 else 10, 7))
    twice = find_duplicate_ids(rows[:, 0], rows[:, 1])
    if twice is not None:
        frame, track = rows[twice[0], :2]
        raise ValueError(f"rows: id {track:g} appears twice in frame {frame:g}")
    dets = None if detections is None or len(detections) == 0 else np.asarray(detections)
    drawn, matched = _tracker_marks(rows, dets, drawn, det_index)
    rows, kept = split_at_losses(rows, config.relink_after)
    extra, rows = rows[drawn], rows[~drawn]
    if len(rows) == 0:  # nothing the tracker matched: nothing to count
        return rows.reshape(0, rows.shape[1])
    ids = rows[:, 1].copy()  # the tracker's, of the rows kept in order below
    edges = FrameEdges.learn(rows, dets)
    written = rows.copy()  # the boxes as written: what a detection overlaps, what is returned
    rows[:, 2:6] = edges.whole(rows[:, 2:6])  # those the frame cuts, measured whole
    video_end = max(float(rows[:, 0].max()), float(last_frame or 0))  # never before a row
    if dets is not None:
        video_end = max(video_end, float(dets[:, 0].max()))
    tracked = np.ones(len(rows), dtype=bool)
    path = camera_path(rows)
    _relabel(extra, drawn_parts(kept, rows[:, 1]))  # a part of drawn rows alone: its track's
    kept = kept[np.isin(kept, rows[:, 1]).all(axis=1)]
    row_looks = track_looks(written, dets, looks)  # each row's, by the detection it overlaps most
    if len(kept):  # (by their geometry alone: the looks there lost, see docs/counting.md)
        _relabel(rows, relink_losses(rows, kept, frame_rate=frame_rate, config=config, path=path))
    if dets is not None:
        strong = strongest(dets, config.max_per_frame)
        theirs = None if matched is None else matched[strong]
        left, index = unexplained(written, dets[strong], theirs)
        written = np.vstack([written[:, :10], left])
        left[:, 2:6] = edges.whole(left[:, 2:6])
        if row_looks is not None:  # a detection no track covers: its own look
            row_looks = np.vstack([row_looks, np.asarray(looks, np.float32)[strong[index]]])
        end = int(left[:, 0].max(initial=0)) + 2  # the camera holds still past the tracks
        path = np.vstack([path, np.repeat(path[-1:], max(end - len(path), 0), axis=0)])
        # runs of them first (a detection missed now and then), then with the tracks
        runs = replace(config, max_gap=_RUN_GAP / frame_rate, position_gate=_RUN_GATE)
        _relabel(left, link_tracklets(left, frame_rate=frame_rate, config=runs, path=path))
        aside = np.r_[np.zeros(len(rows), dtype=bool), _leaving(left, rows)]
        rows = np.vstack([rows[:, :10], left])
        tracked = np.r_[tracked, np.zeros(len(left), dtype=bool)]
    else:
        aside = np.zeros(len(rows), dtype=bool)
    window = gap_frames(config, frame_rate)
    # the first box of a run beside a track's last one is left out of the links (below)
    judged, judged_looks = rows[~aside], None if row_looks is None else row_looks[~aside]
    merged = link_tracklets(
        judged, frame_rate=frame_rate, config=config, path=path, looks=judged_looks
    )
    _relabel(rows, bridged(judged, tracked[~aside], merged, window))
    gone = aside & np.isin(rows[:, 1], rows[tracked, 1])  # the run continued that track
    rows, tracked, written = rows[~gone], tracked[~gone], written[~gone]
    row_looks = None if row_looks is None else row_looks[~gone]
    at_edge = edges.cut(written[:, 2:6])  # the boxes as detected
    counts, likely = counts_by_evidence(
        rows, tracked, path, config, video_end, frame_rate, row_looks, at_edge
    )
    _, label = np.unique(rows[:, 1], return_inverse=True)
    # a detection that joined a track linked it, and is the object's box in a frame the tracker
    # did not give it one (before it confirmed the object, after it lost it) where its evidence
    # says so: a clean detector's, or a noisy one's that scores as its objects do (else mostly
    # a false box beside the object, and the track's own rows, filtered, are its boxes). An
    # object only detections saw keeps theirs
    kept = counts[label] & (tracked | likely | (np.bincount(label, weights=tracked) == 0)[label])
    own = kept[: len(ids)]  # the tracker's rows, in their order: its id -> its object's
    objects = dict(zip(ids[own].tolist(), rows[: len(ids)][own, 1].tolist(), strict=True))
    rows[:, 2:6] = written[:, 2:6]
    return _with_drawn(rows[kept], extra, objects)


def _tracker_marks(
    rows: np.ndarray,
    detections: np.ndarray | None,
    drawn: np.ndarray | None,
    det_index: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """(drawn, matched): per row whether it is drawn (given, else from `det_index`), and per
    detection whether the tracker matched it (None: not known)."""
    if det_index is not None:
        det_index = np.asarray(det_index, dtype=np.float64)
        if det_index.shape != (len(rows),) or not np.array_equal(det_index, np.round(det_index)):
            raise ValueError(
                f"det_index: {det_index.shape} whole values wanted for {len(rows)} rows"
            )
        told = drawn_rows(det_index)
        if told is None:  # a tracker that never tells
            det_index = None
        elif drawn is None:
            drawn = told
    drawn = np.zeros(len(rows), bool) if drawn is None else np.asarray(drawn, dtype=bool)
    if drawn.shape != (len(rows),):
        raise ValueError(f"drawn: {drawn.shape} values for {len(rows)} rows")
    known = detections is not None and det_index is not None
    return drawn, _matched(rows, detections, det_index) if known else None


def drawn_rows(det_index: np.ndarray) -> np.ndarray | None:
    """Which rows no detection is behind, from their det_index column (-1: drawn across a gap,
    coasted); None when no row names its detection (a tracker that never tells)."""
    drawn = np.asarray(det_index) < 0
    return None if drawn.all() else drawn


def _matched(rows: np.ndarray, detections: np.ndarray, det_index: np.ndarray) -> np.ndarray:
    """Per detection, whether a row names it (`det_index`, checked: among its frame's
    detections)."""
    order = np.argsort(detections[:, 0], kind="stable")  # each frame's rows in their order
    frames = detections[order, 0]
    named = np.flatnonzero(det_index >= 0)
    start = np.searchsorted(frames, rows[named, 0], side="left")
    end = np.searchsorted(frames, rows[named, 0], side="right")
    at = start + det_index[named].astype(np.int64)
    beyond = np.flatnonzero(at >= end)
    if len(beyond):
        k = beyond[0]
        raise ValueError(
            f"det_index: row {named[k]} names detection {det_index[named[k]]:g} of frame "
            f"{rows[named[k], 0]:g}, which has {end[k] - start[k]}"
        )
    matched = np.zeros(len(detections), bool)
    matched[order[at]] = True
    return matched


def _with_drawn(rows: np.ndarray, extra: np.ndarray, objects: dict[float, float]) -> np.ndarray:
    """`rows` with each drawn row of `extra` whose track counts (`objects`: each counted track's
    tracker id -> its object's id) under its object's id, sorted by frame, then id. A drawn row
    where its object has a matched row (a coasted end of one tracklet under the start of the
    next), or another drawn one, gives way: one row an id a frame."""
    extra = extra[np.isin(extra[:, 1], list(objects))]
    _relabel(extra, objects)
    extra = extra[:, : rows.shape[1]]
    extra = extra[~np.isin(_frame_id_keys(extra), _frame_id_keys(rows))]
    extra = extra[np.sort(np.unique(_frame_id_keys(extra), return_index=True)[1])]
    rows = np.vstack([rows, extra])
    return rows[np.lexsort((rows[:, 1], rows[:, 0]))]


def _frame_id_keys(rows: np.ndarray) -> np.ndarray:
    """One complex number per row, frame + 1j * id: a key for `np.isin`."""
    return rows[:, 0] + 1j * rows[:, 1]
