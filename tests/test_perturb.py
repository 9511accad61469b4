"""Detection-noise protocol: rates, scores, determinism, validation."""

from __future__ import annotations

import numpy as np
import pytest

from croptrack.data.perturb import NOISE_LEVELS, NoiseParams, noise_params, perturb
from croptrack.errors import ConfigError

W, H = 1920, 1080


def _gt(n: int = 20_000, frames: int = 500, seed: int = 1) -> np.ndarray:
    """n boxes well inside a W x H image, unevenly spread over frames, unique ids per frame."""
    rng = np.random.default_rng(seed)
    frame = np.sort(rng.integers(1, frames + 1, n))
    wh = rng.uniform(20, 80, (n, 2)).round()
    xy = rng.uniform(100, [W - 200, H - 200], (n, 2)).round()
    out = np.column_stack([frame, np.arange(1, n + 1), xy, wh, np.ones(n), np.ones(n), np.ones(n)])
    return out


def _matches(det: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per det row, whether it equals a gt box of its frame exactly."""
    keys = {(f, *b) for f, b in zip(gt[:, 0], map(tuple, gt[:, 2:6]), strict=True)}
    return np.array(
        [(f, *b) in keys for f, b in zip(det[:, 0], map(tuple, det[:, 2:6]), strict=True)]
    )


def test_levels_are_the_papers_table() -> None:
    table = {k: (p.ln_prob, p.fn_rate, p.fp_rate) for k, p in NOISE_LEVELS.items() if k in "ABCD"}
    assert table == {"A": (0.4, 0.2, 0.2), "B": (0.4, 0, 0), "C": (0.2, 0, 0), "D": (0, 0, 0)}
    assert all(NOISE_LEVELS[k].detector is None for k in "ABCD")
    assert noise_params("b") is NOISE_LEVELS["B"]


def test_level_d_returns_the_ground_truth() -> None:
    gt = _gt(2000)
    det = perturb(gt, "D", width=W, height=H, seed=0)
    assert det.shape == (2000, 10)
    key = np.lexsort((det[:, 3], det[:, 2], det[:, 0]))
    key_gt = np.lexsort((gt[:, 3], gt[:, 2], gt[:, 0]))
    np.testing.assert_array_equal(det[key][:, [0, 2, 3, 4, 5]], gt[key_gt][:, [0, 2, 3, 4, 5]])
    assert (det[:, 1] == -1).all() and (det[:, 7:] == -1).all()
    assert np.all(np.diff(det[:, 0]) >= 0)


def test_rates_match_level_a() -> None:
    gt = _gt()
    n = len(gt)
    p = NOISE_LEVELS["A"]
    det = perturb(gt, p, width=W, height=H, seed=3)
    exact = _matches(det, gt)
    # false boxes are the low-scoring rows that are not gt boxes; count them by construction:
    n_fp = round(p.fp_rate * n)
    n_kept = n - round(p.fn_rate * n)
    assert abs(len(det) - (n_kept + n_fp)) <= 0.01 * n  # a few boxes may fall off the image
    assert abs((n - n_kept) / n - p.fn_rate) <= 0.01
    # of the kept boxes, the ones left exactly as in gt are the unjittered ones
    jittered_fraction = 1 - exact.sum() / n_kept
    assert abs(jittered_fraction - p.ln_prob) <= 0.02
    assert np.all(np.diff(det[:, 0]) >= 0)
    assert (det[:, 2] >= 0).all() and (det[:, 3] >= 0).all()
    assert (det[:, 2] + det[:, 4] <= W + 1e-9).all() and (det[:, 3] + det[:, 5] <= H + 1e-9).all()


def test_false_positive_count_and_frames() -> None:
    gt = _gt()
    n = len(gt)
    params = NoiseParams(fp_rate=0.2)
    det = perturb(gt, params, width=W, height=H, seed=5)
    assert abs((len(det) - n) - 0.2 * n) <= 0.01 * n
    fp = det[~_matches(det, gt)]
    # false boxes follow the gt boxes-per-frame distribution (frames with boxes only)
    frames = np.unique(gt[:, 0])
    assert np.isin(fp[:, 0], frames).all()
    per_frame_gt = np.bincount(gt[:, 0].astype(int))
    per_frame_fp = np.bincount(fp[:, 0].astype(int), minlength=len(per_frame_gt))
    assert np.corrcoef(per_frame_gt, per_frame_fp)[0, 1] > 0.3
    # and its size distribution
    assert abs(np.median(fp[:, 4]) - np.median(gt[:, 4])) < 5


def test_fn_only_drops_exact_fraction() -> None:
    gt = _gt()
    det = perturb(gt, NoiseParams(fn_rate=0.3), width=W, height=H, seed=2)
    assert abs(1 - len(det) / len(gt) - 0.3) <= 0.01
    assert _matches(det, gt).all()


def test_noisy_boxes_score_lower() -> None:
    gt = _gt()
    det = perturb(gt, "A", width=W, height=H, seed=7)
    exact = _matches(det, gt)
    clean, other = det[exact, 6], det[~exact, 6]
    assert clean.mean() > other.mean() + 0.15
    assert (clean >= 0.75).all()
    assert (other < 0.6).mean() > 0.2  # some noisy boxes land in ByteTrack's low-score set
    assert ((det[:, 6] >= 0) & (det[:, 6] <= 1)).all()


def test_deterministic_by_seed() -> None:
    gt = _gt(3000)
    a = perturb(gt, "A", width=W, height=H, seed=11)
    b = perturb(gt, "A", width=W, height=H, seed=11)
    c = perturb(gt, "A", width=W, height=H, seed=12)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_ignored_gt_rows_are_not_used() -> None:
    gt = _gt(1000)
    gt[::2, 6] = 0
    det = perturb(gt, "D", width=W, height=H, seed=0)
    assert len(det) == 500
    assert _matches(det, gt[gt[:, 6] != 0]).all()
    assert not _matches(det, gt[gt[:, 6] == 0]).any()


def test_boxes_are_clipped_and_empty_ones_dropped() -> None:
    gt = np.array(
        [
            [1, 1, -10, -10, 30, 30, 1, 1, 1],  # partly outside: clipped
            [1, 2, W + 5, 10, 20, 20, 1, 1, 1],  # fully outside: dropped
            [2, 3, 10, 10, 20, 20, 1, 1, 1],
        ],
        np.float64,
    )
    det = perturb(gt, "D", width=W, height=H, seed=0)
    np.testing.assert_array_equal(det[:, [0, 2, 3, 4, 5]], [[1, 0, 0, 20, 20], [2, 10, 10, 20, 20]])


def test_empty_gt() -> None:
    det = perturb(np.empty((0, 9)), "A", width=W, height=H, seed=0)
    assert det.shape == (0, 10)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"ln_prob": 1.5},
        {"fn_rate": -0.1},
        {"fp_rate": float("nan")},
        {"centre_sigma": -1},
        {"clean_score": (0.9, 0.5)},
        {"false_score": (0.1, 1.2)},
        {"ln_prob": True},
    ],
)
def test_bad_params_raise_config_error(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        NoiseParams(**kwargs)


def test_unknown_level_and_bad_size() -> None:
    with pytest.raises(ConfigError, match="unknown noise level"):
        noise_params("E")
    with pytest.raises(ConfigError):
        perturb(_gt(10), "A", width=0, height=H, seed=0)
