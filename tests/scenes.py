"""Shared pieces of the synthetic test scenes (imported by the test modules beside it)."""

from __future__ import annotations

import cv2
import numpy as np


def smooth_noise(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """(h, w) float32 texture around 0: Gaussian noise smoothed at two scales (2 and 8 px), so
    that optical flow and feature detectors find structure at every pyramid level."""
    grey = np.zeros((h, w), np.float32)
    for sigma, amp in ((2.0, 35.0), (8.0, 50.0)):
        noise = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), sigma)
        grey += amp * noise / noise.std()
    return grey
