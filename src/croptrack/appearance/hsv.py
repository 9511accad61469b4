"""`hsv`: weight-free colour histograms over horizontal stripes (optionally with texture).

Needs only OpenCV and numpy, so it runs where onnxruntime does not, and it is the baseline the
learned embedders must beat. Stripes keep a coarse layout (top of a grape bunch vs its tip);
the square root of each normalised histogram (Hellinger) keeps one dominant colour bin from
swamping the cosine similarity.
"""

from __future__ import annotations

import cv2
import numpy as np

from croptrack.appearance.base import CropEmbedder, parse_size
from croptrack.errors import ConfigError

DEFAULT_CROP = (64, 64)
TEXTURE_BINS = 8


class HSVEmbedder(CropEmbedder):
    """Per stripe: a joint hue x saturation histogram, a value histogram and, with `texture`,
    a histogram of gradient orientations weighted by gradient magnitude."""

    def __init__(
        self,
        *,
        stripes: int = 4,
        hue_bins: int = 8,
        sat_bins: int = 4,
        val_bins: int = 4,
        texture: bool = False,
        crop_size: tuple[int, int] | str | None = None,
    ) -> None:
        for name, value in (
            ("stripes", stripes),
            ("hue_bins", hue_bins),
            ("sat_bins", sat_bins),
            ("val_bins", val_bins),
        ):
            if not (isinstance(value, int) and 1 <= value <= 64):
                raise ConfigError(f"hsv embedder: {name} must be an integer 1..64, got {value!r}")
        self.crop_size = parse_size(crop_size, DEFAULT_CROP)
        if stripes > self.crop_size[0]:
            raise ConfigError(
                f"hsv embedder: {stripes} stripes need a crop at least {stripes} pixels high"
            )
        self.stripes, self.texture = stripes, bool(texture)
        self.hue_bins, self.sat_bins, self.val_bins = hue_bins, sat_bins, val_bins
        per_stripe = hue_bins * sat_bins + val_bins + (TEXTURE_BINS if self.texture else 0)
        self.dim = stripes * per_stripe

    def embed_crops(self, crops: np.ndarray) -> np.ndarray:
        """(M, dim) Hellinger-normalised stripe histograms of (M, h, w, 3) BGR crops."""
        m, h, w, _ = crops.shape
        stripe = ((np.arange(h) * self.stripes) // h)[:, None]  # stripe of each pixel row
        hsv = cv2.cvtColor(crops.reshape(m * h, w, 3), cv2.COLOR_BGR2HSV).reshape(m, h, w, 3)
        hue = (hsv[..., 0].astype(np.intp) * self.hue_bins) // 180
        sat = (hsv[..., 1].astype(np.intp) * self.sat_bins) >> 8
        val = (hsv[..., 2].astype(np.intp) * self.val_bins) >> 8
        parts = [
            self._histogram(hue * self.sat_bins + sat, stripe, None, self.hue_bins * self.sat_bins),
            self._histogram(val, stripe, None, self.val_bins),
        ]
        if self.texture:
            # Central differences inside each crop (never across crops: batch-independent).
            v = hsv[..., 2].astype(np.float32)
            gx, gy = np.zeros_like(v), np.zeros_like(v)
            gx[:, :, 1:-1] = v[:, :, 2:] - v[:, :, :-2]
            gy[:, 1:-1] = v[:, 2:] - v[:, :-2]
            # Unsigned orientation: a leaf edge reads the same whichever side is lighter.
            angle = np.mod(np.arctan2(gy, gx), np.pi)
            bins = np.minimum((angle * (TEXTURE_BINS / np.pi)).astype(np.intp), TEXTURE_BINS - 1)
            parts.append(self._histogram(bins, stripe, np.hypot(gx, gy), TEXTURE_BINS))
        feats = np.concatenate(parts, axis=2)  # (m, stripes, per_stripe)
        return np.sqrt(feats).reshape(m, self.dim)

    def _histogram(
        self, bins: np.ndarray, stripe: np.ndarray, weights: np.ndarray | None, n_bins: int
    ) -> np.ndarray:
        """(m, stripes, n_bins) per-stripe histograms of (m, h, w) per-pixel bin indices, each
        summing to 1 (or 0 where a stripe has no weight)."""
        m = bins.shape[0]
        flat = (np.arange(m)[:, None, None] * self.stripes + stripe) * n_bins + bins
        hist = np.bincount(
            flat.ravel(),
            weights=None if weights is None else weights.ravel(),
            minlength=m * self.stripes * n_bins,
        ).reshape(m, self.stripes, n_bins)
        total = hist.sum(axis=2, keepdims=True)
        return np.divide(hist, total, out=np.zeros(hist.shape), where=total > 0)
