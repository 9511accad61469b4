"""Detection-noise protocol: turn ground truth into detector-like boxes (paper, "noise levels").

The paper measures trackers on ground-truth boxes degraded in three ways: localisation noise
(a box is jittered with probability `ln_prob`: its centre moves by a Gaussian fraction of its
width/height and its width and height are scaled by log-normal factors), false negatives (a
fraction `fn_rate` of the boxes is dropped) and false positives (`fp_rate` times the number of
ground-truth boxes are added at random). Levels A-D are the paper's table.

Scores matter to the tracker (ByteTrack splits detections at tau = 0.6 and CropTrack's NSA
Kalman filter trusts a box by its score), so the protocol also gives scores: clean boxes score
high, jittered boxes lower and false boxes lowest, with ranges that straddle 0.6 so that
some noisy boxes reach the low-score association only.

Level R adds a real detector's correlated errors (croptrack.data.detector_errors: miss streaks,
duplicates, merged neighbours, persistent false boxes), with rates measured on public detections.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from croptrack.data.detector_errors import (
    DetectorErrors,
    ExtraBoxes,
    check_range,
    degrade,
    is_number,
    jitter_boxes,
    uniform,
)
from croptrack.errors import ConfigError
from croptrack.io.mot import read_gt, read_seqinfo, write_det, write_seqinfo

__all__ = [
    "DetectorErrors",
    "MAX_FP_RATE",
    "MAX_SIGMA",
    "NoiseParams",
    "NOISE_LEVELS",
    "noise_params",
    "override",
    "perturb",
    "perturb_sequence",
]


# Upper bounds, so that output grows with the gt rows and never with a number in an option:
# at most MAX_FP_RATE false boxes per gt box, so det.txt has <= (1 + MAX_FP_RATE) x gt rows
# (`--fp-rate 1e6` grew to 24 GB). Sigmas beyond 1 (a box moved by its own size, scaled by
# e^(+-2) at 2 sigma) are no longer detector-like, and large ones overflow exp().
MAX_FP_RATE = 10.0
MAX_SIGMA = 1.0


@dataclass(frozen=True)
class NoiseParams:
    """How ground-truth boxes are degraded into detections.

    ln_prob: probability that a kept box is jittered (localisation noise).
    fn_rate: fraction of ground-truth boxes dropped (false negatives).
    fp_rate: false boxes added, as a fraction of the number of ground-truth boxes (at most
        MAX_FP_RATE).
    centre_sigma: std of the centre shift as a fraction of the box width / height (0.1 moves
        a jittered box by a tenth of its size, about IoU 0.8 with the original on average).
    scale_sigma: sigma of the log-normal factors applied to width and height (0.1 is about
        +-10 %). Both sigmas are at most MAX_SIGMA.
    clean_score, jitter_score, false_score: uniform score ranges of untouched, jittered and
        false boxes.
    detector: a real detector's correlated errors (miss streaks, duplicates, merged
        neighbours, persistent false boxes), drawn before the independent ones; None for
        the paper's levels.
    """

    ln_prob: float = 0.0
    fn_rate: float = 0.0
    fp_rate: float = 0.0
    centre_sigma: float = 0.1
    scale_sigma: float = 0.1
    clean_score: tuple[float, float] = (0.75, 1.0)
    jitter_score: tuple[float, float] = (0.45, 0.9)
    false_score: tuple[float, float] = (0.1, 0.7)
    detector: DetectorErrors | None = None

    def __post_init__(self) -> None:
        for name in ("ln_prob", "fn_rate"):
            value = getattr(self, name)
            if not (is_number(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"{name} must be in [0, 1], got {value!r}")
        bounds = {"fp_rate": MAX_FP_RATE, "centre_sigma": MAX_SIGMA, "scale_sigma": MAX_SIGMA}
        for name, high in bounds.items():
            value = getattr(self, name)
            if not (is_number(value) and 0 <= value <= high):
                raise ConfigError(f"{name} must be in [0, {high:g}], got {value!r}")
        for name in ("clean_score", "jitter_score", "false_score"):
            check_range(name, getattr(self, name))
        if self.detector is not None and not isinstance(self.detector, DetectorErrors):
            raise ConfigError(f"detector must be DetectorErrors or None, got {self.detector!r}")


# Level R ("real detector"): measured on the public detections of two real detectors
# (../shared/data/public-detections: TexCot22, 13 cotton sequences; AgriSORT-Grapes, 4 vineyard
# sequences) against their own long tracks (the default tracker's tracks spanning >= 30 frames,
# filled over their span), each detector weighing one half (cotton, grapes in brackets);
# docs/noise.md has the definitions and the command. Frames are the videos' own.
_REAL_DETECTOR = NoiseParams(
    ln_prob=0.09,  # boxes beyond 3 core sigmas (0.05, 0.12)
    centre_sigma=0.15,  # their rms centre error / size (0.16, 0.14; y, x inflated by motion)
    scale_sigma=0.16,  # their rms log width / height error (0.15, 0.18)
    clean_score=(0.55, 0.95),  # matched boxes' 5-95 % scores (0.71-1.00, 0.40-0.91)
    false_score=(0.25, 0.95),  # unmatched boxes' 5-95 % scores (0.23-1.00, 0.32-0.89)
    detector=DetectorErrors(
        miss_rate=0.12,  # frames of a track without a box (0.037, 0.201)
        miss_single=0.50,  # share of one-frame streaks (0.55, 0.45)
        miss_run=6.6,  # mean of the longer streaks (5.8, 7.4): mean streak 3.8 (3.2, 4.5)
        dup_rate=0.013,  # second box at IoU > 0.3 with an object, per match (0.009, 0.017)
        dup_iou=(0.30, 0.49),  # its IoU with the matched box, 5-95 % (0.30-0.49, 0.29-0.48)
        dup_score=(0.25, 0.85),  # (0.21-0.91, 0.32-0.81)
        merge_rate=0.004,  # one box over two touching tracks, per pair and frame (0.005, 0.0025)
        merge_ratio=1.2,  # pairs whose union box <= 1.2 x their areas (90 % of merges: 1.18)
        merge_drop=0.45,  # parts missed too (8 of 154, 7 of 8: few grape merges)
        merge_score=(0.25, 0.65),  # (0.21-0.63, 0.34-0.63)
        false_rate=0.11,  # other boxes per object box (0.057, 0.167)
        false_single=0.57,  # share seen one frame (0.65, 0.49; linked at IoU > 0.3)
        false_run=6.2,  # mean of the longer runs (6.0, 6.4)
        core_sigma=0.025,  # robust sigma of every box's centre and log size (0.031, 0.021)
    ),
)

NOISE_LEVELS: dict[str, NoiseParams] = {
    "A": NoiseParams(ln_prob=0.4, fn_rate=0.2, fp_rate=0.2),
    "B": NoiseParams(ln_prob=0.4, fn_rate=0.0, fp_rate=0.0),
    "C": NoiseParams(ln_prob=0.2, fn_rate=0.0, fp_rate=0.0),
    "D": NoiseParams(ln_prob=0.0, fn_rate=0.0, fp_rate=0.0),
    "R": _REAL_DETECTOR,
}


def noise_params(level_or_params: str | NoiseParams) -> NoiseParams:
    """A level name (A-D or R, any case) or NoiseParams -> NoiseParams; ConfigError if unknown."""
    if isinstance(level_or_params, NoiseParams):
        return level_or_params
    key = str(level_or_params).strip().upper()
    if key not in NOISE_LEVELS:
        raise ConfigError(
            f"unknown noise level {level_or_params!r} (choose one of {', '.join(NOISE_LEVELS)})"
        )
    return NOISE_LEVELS[key]


def perturb(
    gt: np.ndarray, params: NoiseParams | str, *, width: int, height: int, seed: int
) -> np.ndarray:
    """Ground truth (N, 9) -> detections (M, 10) frame,-1,x,y,w,h,score,-1,-1,-1 by frame.

    Rows with conf == 0 (MOT's "ignore" boxes) are not used. Exactly round(fn_rate * N) boxes
    are dropped and round(fp_rate * N) false boxes added, N being the number of usable gt
    boxes; each false box copies the frame and size of a randomly chosen gt box (so false
    boxes follow the boxes-per-frame and size distributions) and is placed uniformly in the
    image. Boxes are clipped to the image, rounded to 0.01 px, and dropped when a side falls
    under one pixel; detections within a frame are shuffled so row order carries no identity.
    With `params.detector` (level R), its correlated errors are drawn first and N counts the
    boxes the detector kept.
    """
    p = noise_params(params)
    if int(width) < 1 or int(height) < 1:
        raise ConfigError(f"image size must be positive, got {width}x{height}")
    gt = np.asarray(gt, dtype=np.float64)
    if gt.ndim != 2 or gt.shape[1] < 7:
        raise ValueError(f"gt must be an (N, 9) array, got shape {gt.shape}")
    rng = np.random.default_rng(seed)
    gt = gt[gt[:, 6] != 0]
    extra = ExtraBoxes(np.empty(0), np.empty((0, 4)), np.empty(0))
    if p.detector is not None:
        gt, extra = degrade(
            gt, p.detector, rng, width=int(width), height=int(height), false_score=p.false_score
        )
    n = len(gt)

    keep = np.ones(n, dtype=bool)
    keep[rng.permutation(n)[: round(p.fn_rate * n)]] = False
    frames = gt[keep, 0]
    boxes = gt[keep, 2:6].copy()
    jitter = rng.random(len(boxes)) < p.ln_prob
    boxes[jitter] = jitter_boxes(boxes[jitter], p.centre_sigma, p.scale_sigma, rng)
    scores = np.where(
        jitter,
        uniform(rng, p.jitter_score, len(boxes)),
        uniform(rng, p.clean_score, len(boxes)),
    )

    n_fp = round(p.fp_rate * n) if n else 0
    source = rng.integers(0, max(n, 1), n_fp)
    fp_size = gt[source, 4:6]
    room = np.maximum(np.array([width, height]) - fp_size, 0.0)
    fp_boxes = np.hstack([rng.random((n_fp, 2)) * room, fp_size])
    frames = np.concatenate([frames, gt[source, 0], extra.frames])
    boxes = np.vstack([boxes, fp_boxes, extra.boxes])
    scores = np.concatenate([scores, uniform(rng, p.false_score, n_fp), extra.scores])

    lo = np.round(np.clip(boxes[:, 0:2], 0, [width, height]), 2)
    hi = np.round(np.clip(boxes[:, 0:2] + boxes[:, 2:4], 0, [width, height]), 2)
    wh = hi - lo
    ok = (wh >= 1.0).all(axis=1)
    order = np.lexsort((rng.random(int(ok.sum())), frames[ok]))
    out = np.full((len(order), 10), -1.0)
    out[:, 0] = frames[ok][order]
    out[:, 2:4] = lo[ok][order]
    out[:, 4:6] = wh[ok][order]
    out[:, 6] = np.round(scores[ok][order], 4)
    return out


def perturb_sequence(
    seq_dir: str | Path,
    level: str | NoiseParams,
    *,
    seed: int = 0,
    out: str | Path | None = None,
) -> Path:
    """Write `<out or seq_dir>/det/det.txt` from `<seq_dir>/gt/gt.txt`; returns the det path.

    When `out` is another folder without a seqinfo.ini, the sequence's seqinfo.ini is written
    there too, so that the output folder is a readable sequence.
    """
    seq_dir = Path(seq_dir)
    params = noise_params(level)
    info = read_seqinfo(seq_dir)
    gt = read_gt(seq_dir / "gt" / "gt.txt")
    det = perturb(gt, params, width=info.width, height=info.height, seed=seed)
    target = Path(out) if out is not None else seq_dir
    det_path = target / "det" / "det.txt"
    write_det(det_path, det)
    if not (target / "seqinfo.ini").is_file():
        write_seqinfo(target, info)
    return det_path


def override(params: NoiseParams, **changes: float | None) -> NoiseParams:
    """`params` with the given non-None fields replaced (validated again)."""
    return dataclasses.replace(params, **{k: v for k, v in changes.items() if v is not None})
