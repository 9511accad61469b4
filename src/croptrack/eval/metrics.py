"""HOTA, CLEAR and Identity metrics computed by TrackEval on class-agnostic boxes.

TrackEval's MotChallenge2DBox dataset is not used: its pedestrian class and distractor logic
would drop agricultural classes. Instead the per-sequence data dict that TrackEval's metrics
expect is built here, with MOTChallenge's preprocessing for ignored regions (gt rows whose
conf flag is 0 are removed, and so are tracker boxes that they match at IoU >= 0.5), and
TrackEval's own IoU, per-sequence metrics and combination over sequences do the rest.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from trackeval.datasets._base_dataset import _BaseDataset
from trackeval.metrics import CLEAR, HOTA, Identity

from croptrack.errors import InputError
from croptrack.eval.keys import COMBINED, COUNTED, METRIC_KEYS
from croptrack.io.mot import (
    check_frames,
    find_duplicate_ids,
    frame_index,
    read_gt,
    read_results,
    read_seqinfo,
)

__all__ = ["METRIC_KEYS", "COMBINED", "evaluate", "evaluate_arrays"]

log = logging.getLogger(__name__)

_MATCH_IOU = 0.5  # MOTChallenge's threshold, for CLEAR, Identity and ignored regions

Metrics = dict[str, float | int]


def _metric_objects() -> tuple[HOTA, CLEAR, Identity]:
    quiet = {"THRESHOLD": _MATCH_IOU, "PRINT_CONFIG": False}
    return HOTA(), CLEAR(dict(quiet)), Identity(dict(quiet))


def _as_table(a: np.ndarray, min_cols: int, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.size == 0:
        return np.empty((0, max(min_cols, a.shape[-1] if a.ndim == 2 else 0)))
    if a.ndim != 2 or a.shape[1] < min_cols:
        raise ValueError(f"{what} must be (N, >={min_cols}), got shape {a.shape}")
    return a


def _sequence_data(gt: np.ndarray, res: np.ndarray, num_timesteps: int, name: str) -> dict:
    """TrackEval's per-sequence data dict (see _BaseDataset.get_preprocessed_seq_data).

    Only frames with gt or result rows become timesteps: a frame with neither changes no
    metric (TrackEval skips it), and so work scales with the rows, not with seqLength or the
    largest frame number. `num_timesteps` is still reported (CLEAR's CLR_Frames).
    """
    gt_by_frame, res_by_frame = frame_index(gt[:, 0]), frame_index(res[:, 0])
    none = np.empty(0, dtype=np.int64)
    gt_rows: list[np.ndarray] = []
    res_rows: list[np.ndarray] = []
    similarity: list[np.ndarray] = []
    frames = sorted(t for t in gt_by_frame.keys() | res_by_frame.keys() if 1 <= t <= num_timesteps)
    for t in frames:
        g, r = gt_by_frame.get(t, none), res_by_frame.get(t, none)
        ious = _BaseDataset._calculate_box_ious(gt[g, 2:6], res[r, 2:6], box_format="xywh")
        ignored = gt[g, 6] == 0
        keep_r = np.ones(len(r), dtype=bool)
        if ignored.any() and len(r):
            scores = np.where(ious >= _MATCH_IOU - np.finfo(float).eps, ious, 0.0)
            rows, cols = linear_sum_assignment(-scores)
            matched = scores[rows, cols] > np.finfo(float).eps
            keep_r[cols[matched & ignored[rows]]] = False
        gt_rows.append(g[~ignored])
        res_rows.append(r[keep_r])
        similarity.append(ious[~ignored][:, keep_r])
    gt_ids, num_gt_ids = _relabel([gt[rows, 1] for rows in gt_rows])
    res_ids, num_res_ids = _relabel([res[rows, 1] for rows in res_rows])
    return {
        "seq": name,
        "num_timesteps": num_timesteps,
        "num_gt_ids": num_gt_ids,
        "num_tracker_ids": num_res_ids,
        "num_gt_dets": sum(len(ids) for ids in gt_ids),
        "num_tracker_dets": sum(len(ids) for ids in res_ids),
        "gt_ids": gt_ids,
        "tracker_ids": res_ids,
        "similarity_scores": similarity,
    }


def _relabel(ids_per_frame: list[np.ndarray]) -> tuple[list[np.ndarray], int]:
    """Ids -> contiguous 0..n-1 over the whole sequence (TrackEval's metrics index by id), n."""
    if not ids_per_frame:
        return [], 0
    sizes = [len(ids) for ids in ids_per_frame]
    unique, labels = np.unique(np.concatenate(ids_per_frame), return_inverse=True)
    return np.split(labels.astype(np.int64).reshape(-1), np.cumsum(sizes)[:-1]), len(unique)


def _summary(raw: dict[str, dict[str, Any]]) -> Metrics:
    """TrackEval's raw fields -> our METRIC_KEYS (HOTA family averaged over the 19 alphas)."""
    hota, clear, ident = raw["HOTA"], raw["CLEAR"], raw["Identity"]
    return {
        "HOTA": float(np.mean(hota["HOTA"]) * 100),
        "DetA": float(np.mean(hota["DetA"]) * 100),
        "AssA": float(np.mean(hota["AssA"]) * 100),
        "MOTA": float(clear["MOTA"] * 100),
        "IDF1": float(ident["IDF1"] * 100),
        "IDP": float(ident["IDP"] * 100),
        "IDR": float(ident["IDR"] * 100),
        "IDsw": int(clear["IDSW"]),
        "Frag": int(clear["Frag"]),
    }


def _evaluate_data(data: dict[str, dict]) -> dict[str, Metrics]:
    """Per-sequence data dicts -> {seq: metrics, ..., COMBINED: metrics}."""
    metrics = _metric_objects()
    raw = {seq: {m.get_name(): m.eval_sequence(d) for m in metrics} for seq, d in data.items()}
    combined = {
        m.get_name(): m.combine_sequences({seq: r[m.get_name()] for seq, r in raw.items()})
        for m in metrics
    }
    out = {seq: _summary(r) for seq, r in raw.items()}
    out[COMBINED] = _summary(combined)
    return out


def _prepare(gt: np.ndarray, results: np.ndarray, name: str, num_frames: int | None) -> dict:
    gt = _as_table(gt, 7, "gt")
    results = _as_table(results, 6, "results")
    for what, rows in (("gt", gt), ("results", results)):
        dup = find_duplicate_ids(rows[:, 0], rows[:, 1])
        if dup is not None:
            f, i = rows[dup[1], 0], rows[dup[1], 1]
            raise ValueError(f"{name}: {what} has id {i:g} twice in frame {f:g}")
    last = int(max(gt[:, 0].max(initial=0), results[:, 0].max(initial=0)))
    if num_frames is not None and last > num_frames:
        raise ValueError(f"{name}: frame {last} is beyond num_frames={num_frames}")
    return _sequence_data(gt, results, num_frames or last, name)


def evaluate_arrays(
    gt: np.ndarray, results: np.ndarray, name: str = "seq", *, num_frames: int | None = None
) -> dict[str, Metrics]:
    """Score in-memory arrays: gt (N, 9) as from read_gt, results (M, >=6) as from read_results.

    Returns `{name: metrics, "COMBINED": metrics}` like `evaluate`. Frames run from 1 to
    `num_frames` (default: the largest frame in either array).
    """
    return _evaluate_data({name: _prepare(gt, results, name, num_frames)})


def _natural_key(name: str) -> list[int | str]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def _listed(names: list[str], most: int = 5) -> str:
    """At most `most` names, comma-separated, then how many more (for a one-line message)."""
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def _check_matches(gt_dir: Path, results_dir: Path, seqs: list[str], suffix: str) -> None:
    """InputError when no sequence has a result file (a wrong folder, or files named after
    something else), naming the files found and the ones expected; a warning naming result
    files that match no ground-truth sequence when some do match (a counted file of one does)."""
    found = sorted(p.name for p in results_dir.glob("*.txt") if p.is_file())
    if not any(f"{seq}{suffix}" in found for seq in seqs):
        files = f"its files: {_listed(found)}" if found else "it has no .txt files"
        raise InputError(
            results_dir,
            f"no result file matches a ground-truth sequence ({files}); "
            f"expected <seq>{suffix} for {_listed(seqs)}",
        )
    known = {p.name for p in gt_dir.iterdir() if (p / "gt" / "gt.txt").is_file()} | set(seqs)
    stray = [n for n in found if n.removesuffix(COUNTED).removesuffix(".txt") not in known]
    if stray:
        log.warning(
            "%s: %d result files match no ground-truth sequence and are not scored: %s",
            results_dir,
            len(stray),
            _listed(stray),
        )


def _run_status(res_file: Path) -> str | None:
    """The status of the croptrack run that wrote `res_file` when it did not finish
    ("interrupted", "failed"), read from the summary.json beside it; None when the run was
    done or the folder has no such summary (another tool's results)."""
    summary = res_file.parent / "summary.json"
    try:
        meta = json.loads(summary.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(meta, dict) or res_file.name not in (meta.get("outputs") or []):
        return None
    status = meta.get("status")
    return str(status) if status not in (None, "done") else None


def _read_results(res_file: Path, seq: str) -> np.ndarray:
    """The rows of `res_file`: empty if it is missing, with a warning, as when it is from a
    croptrack run that did not finish."""
    if not res_file.is_file():
        log.warning("%s: no result file, sequence %s scored as an empty result", res_file, seq)
        return np.empty((0, 10))
    status = _run_status(res_file)
    if status is not None:
        run = {"interrupted": "an interrupted", "failed": "a failed"}.get(status, "an unfinished")
        log.warning(
            "%s is from %s run (summary.json status %s): partial results, scored as they are",
            res_file,
            run,
            status,
        )
    return read_results(res_file)


def evaluate(
    gt_dir: str | Path,
    results_dir: str | Path,
    seqs: list[str] | None = None,
    *,
    suffix: str = ".txt",
) -> dict[str, Metrics]:
    """Score `results_dir/<seq><suffix>` against `gt_dir/<seq>/gt/gt.txt` for every sequence
    (suffix COUNTED: the counting stage's files).

    `seqs` defaults to every folder of gt_dir holding gt/gt.txt. A missing result file counts as
    an empty result (with a warning), but none at all is an InputError naming what the folder
    holds: scoring only empty results is a wrong folder, not a tracker that found nothing.
    Result files that match no sequence are named in a warning (and not scored), and a file
    from a croptrack run that was interrupted or failed (its summary.json says so) is scored
    with a warning. Missing ground truth is an InputError. The number of frames comes from
    `<seq>/seqinfo.ini` when present, else from the largest frame number.
    """
    gt_dir, results_dir = Path(gt_dir), Path(results_dir)
    for folder, what in ((gt_dir, "ground-truth"), (results_dir, "results")):
        if not folder.is_dir():
            raise InputError(folder, f"{what} folder not found")
    if seqs is None:
        seqs = sorted(
            (p.name for p in gt_dir.iterdir() if (p / "gt" / "gt.txt").is_file()),
            key=_natural_key,
        )
        if not seqs:
            raise InputError(gt_dir, "no sequences found (expected <seq>/gt/gt.txt)")
    for seq in seqs:
        gt_file = gt_dir / seq / "gt" / "gt.txt"
        if not gt_file.is_file():
            raise InputError(gt_file, f"ground truth of sequence {seq!r} not found")
    _check_matches(gt_dir, results_dir, seqs, suffix)
    data: dict[str, dict] = {}
    for seq in seqs:
        gt_file = gt_dir / seq / "gt" / "gt.txt"
        gt = read_gt(gt_file)
        res_file = results_dir / f"{seq}{suffix}"
        results = _read_results(res_file, seq)
        ini = gt_dir / seq / "seqinfo.ini"
        num_frames = None
        if ini.is_file():
            num_frames = read_seqinfo(ini).seq_length
            check_frames(gt_file, gt[:, 0], num_frames, ini)
            check_frames(res_file, results[:, 0], num_frames, ini)
        data[seq] = _prepare(gt, results, seq, num_frames)
    return _evaluate_data(data)
