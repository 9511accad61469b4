"""DenseFlow (NTrack-style per-track shifts from Farneback flow) recovers known translations.

Frames are 640 x 360 crops of a larger seeded texture (smoothed noise at two scales: no black
borders come into view), the second crop taken so that the content moves by a known integer
shift. Tolerances, decided by hand: 0.5 px for one translation of the whole frame (measured:
within 0.08 px at the default downscale 4), 1 px for two regions moving apart (the flow is
smoothed over the seam between them, so boxes keep >= 60 px from it).
"""

from __future__ import annotations

import numpy as np
import pytest

from croptrack.cmc.flow import DenseFlow
from croptrack.errors import ConfigError
from scenes import smooth_noise

W, H = 640, 360
PAD = 40  # canvas margin around the first frame


def texture(h: int, w: int, seed: int) -> np.ndarray:
    """Seeded grey uint8 texture: smoothed noise at two scales."""
    rng = np.random.default_rng(seed)
    grey = smooth_noise(rng, h, w)
    return np.clip(grey + 128.0, 0, 255).astype(np.uint8)


CANVAS = texture(H + 2 * PAD, W + 2 * PAD, seed=3)


def moved(dx: int, dy: int) -> np.ndarray:
    """The frame whose content is the first frame's moved by (dx, dy) px."""
    return CANVAS[PAD - dy : PAD - dy + H, PAD - dx : PAD - dx + W]


FIRST = moved(0, 0)
INTERIOR = np.array(
    [[100, 80, 180, 160], [280, 140, 380, 240], [460, 200, 560, 300], [60, 230, 140, 330]],
    dtype=np.float64,
)


def bgr(grey: np.ndarray) -> np.ndarray:
    return np.repeat(grey[:, :, None], 3, axis=2)


def split(seam: int, left: int, right: int) -> np.ndarray:
    """Content left of `seam` moved by `left` px in x, the rest by `right` px."""
    out = moved(left, 0).copy()
    out[:, seam:] = moved(right, 0)[:, seam:]
    return out


def test_uniform_translation_bgr():
    flow = DenseFlow()
    assert flow.shifts(bgr(FIRST), INTERIOR) is None  # first frame
    got = flow.shifts(bgr(moved(6, -4)), INTERIOR)
    assert got is not None and got.shape == (4, 2) and got.dtype == np.float64
    np.testing.assert_allclose(got, np.tile([6.0, -4.0], (4, 1)), atol=0.5)


@pytest.mark.parametrize("downscale", [2.0, 3.0])
def test_uniform_translation_grey_other_downscales(downscale):
    flow = DenseFlow(downscale=downscale)
    flow.shifts(FIRST, INTERIOR)
    got = flow.shifts(moved(6, -4), INTERIOR)
    np.testing.assert_allclose(got, np.tile([6.0, -4.0], (4, 1)), atol=0.5)


def test_two_halves_moving_apart():
    flow = DenseFlow()
    flow.shifts(FIRST, INTERIOR)
    boxes = np.array(
        [[40, 60, 240, 160], [60, 200, 220, 320], [400, 60, 600, 160], [420, 200, 580, 320]],
        dtype=np.float64,
    )
    got = flow.shifts(split(W // 2, 8, -8), boxes)
    want = np.array([[8.0, 0.0], [8.0, 0.0], [-8.0, 0.0], [-8.0, 0.0]])
    np.testing.assert_allclose(got, want, atol=1.0)


def test_outside_tiny_and_bad_boxes_get_the_frame_median():
    """Three quarters of the frame move +8 px: the frame's median is +8, while a box in the
    last quarter has its own -8."""
    flow = DenseFlow()
    flow.shifts(FIRST, INTERIOR)
    boxes = np.array(
        [
            [700, 100, 800, 200],  # right of the frame
            [-300, -200, -100, -50],  # above and left
            [300, 150, 302, 152],  # 2 px: half a downscaled pixel
            [np.nan, 0, 10, 10],
            [545, 100, 615, 260],  # inside the -8 quarter
            [-200, 120, 200, 240],  # partly outside: clipped to x 0..200
        ],
        dtype=np.float64,
    )
    got = flow.shifts(split(480, 8, -8), boxes)
    want = np.array([[8.0, 0.0]] * 4 + [[-8.0, 0.0], [8.0, 0.0]])
    np.testing.assert_allclose(got, want, atol=1.0)


def test_unknown_cases_return_none_and_reset():
    flow = DenseFlow()
    assert flow.shifts(FIRST, INTERIOR) is None
    assert flow.shifts(None, INTERIOR) is None  # forgets the previous frame
    assert flow.shifts(moved(6, -4), INTERIOR) is None
    np.testing.assert_allclose(flow.shifts(moved(12, -8), INTERIOR)[0], [6.0, -4.0], atol=0.5)
    small = FIRST[:240, :320]
    assert flow.shifts(small, INTERIOR) is None  # another size: resets
    got = flow.shifts(moved(6, -4)[:240, :320], INTERIOR[:2])
    np.testing.assert_allclose(got, np.tile([6.0, -4.0], (2, 1)), atol=0.5)
    flow.reset()
    assert flow.shifts(FIRST[:240, :320], INTERIOR) is None


def test_zero_boxes_still_remember_the_frame():
    flow = DenseFlow()
    assert flow.shifts(FIRST, np.empty((0, 4))) is None
    got = flow.shifts(moved(6, -4), np.empty((0, 4)))
    assert got is not None and got.shape == (0, 2)
    got = flow.shifts(moved(12, -8), INTERIOR)
    np.testing.assert_allclose(got, np.tile([6.0, -4.0], (4, 1)), atol=0.5)


@pytest.mark.parametrize(
    "frame",
    [
        FIRST.astype(np.float32),
        FIRST.astype(np.uint16),
        np.zeros((H, W, 4), np.uint8),
        np.zeros((H, W, 1, 1), np.uint8),
    ],
    ids=["float32", "uint16", "4-channel", "4-d"],
)
def test_bad_frame_raises_value_error(frame):
    with pytest.raises(ValueError, match=r"frame must be .*got \("):
        DenseFlow().shifts(frame, INTERIOR)


def test_bad_boxes_raise_value_error():
    with pytest.raises(ValueError, match="boxes must be"):
        DenseFlow().shifts(FIRST, np.zeros((3, 3)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"downscale": 0.5}, "downscale"),
        ({"min_side": -1}, "min_side"),
        ({"pyr_scale": 1.0}, "pyr_scale"),
        ({"levels": 0}, "levels"),
        ({"winsize": 0}, "winsize"),
        ({"iterations": 0}, "iterations"),
        ({"poly_n": 3}, "poly_n"),
        ({"poly_sigma": 0.0}, "poly_sigma"),
        ({"inner": 0.0}, "inner"),
        ({"inner": 1.5}, "inner"),
    ],
)
def test_bad_arguments_raise_config_error(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        DenseFlow(**kwargs)
