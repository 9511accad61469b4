"""What every embedder shares: input checks, clipped crops, unit rows, the cache folder.

Boxes that keep no pixel inside the frame (zero area, fully outside, NaN) get an all-zero row:
the tracker reads a zero feature as "no appearance" (cosine similarity 0 with everything), which
is a defined result that never pulls a match either way.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from croptrack.errors import ConfigError
from croptrack.prototypes import unit_features


def check_frame(frame: np.ndarray) -> np.ndarray:
    """The frame as a contiguous (H, W, 3) uint8 BGR image; a clear ValueError otherwise."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.shape[0] < 1 or frame.shape[1] < 1:
        raise ValueError(f"frame must be an (H, W, 3) BGR image, got shape {frame.shape}")
    if frame.dtype != np.uint8:
        raise ValueError(f"frame must be uint8 (as cv2.imread gives), got dtype {frame.dtype}")
    return np.ascontiguousarray(frame)


def check_boxes(boxes: np.ndarray) -> np.ndarray:
    """Boxes as (N, 4) float64 x1, y1, x2, y2; an empty input becomes (0, 4)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.size == 0:
        return np.empty((0, 4))
    if boxes.ndim != 2 or boxes.shape[1] < 4:
        raise ValueError(f"boxes must be (N, 4) x1, y1, x2, y2; got shape {boxes.shape}")
    return boxes[:, :4]


def pixel_boxes(boxes: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer pixel ranges (N, 4) x1, y1, x2, y2 (end exclusive) clipped to the frame, and
    a mask of the boxes that keep at least one pixel.

    A box thinner than a pixel but inside the frame still covers the pixel it lies in, so tiny
    detections get a (coarse) crop instead of nothing.
    """
    b = np.array(boxes, dtype=np.float64)
    finite = np.isfinite(b).all(axis=1)
    b[~finite] = 0.0
    area = (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
    x1 = np.clip(np.floor(b[:, 0]), 0, width)
    y1 = np.clip(np.floor(b[:, 1]), 0, height)
    x2 = np.clip(np.ceil(b[:, 2]), 0, width)
    y2 = np.clip(np.ceil(b[:, 3]), 0, height)
    valid = finite & area & (x2 > x1) & (y2 > y1)
    return np.stack([x1, y1, x2, y2], axis=1).astype(np.intp), valid


def crop_batch(
    frame: np.ndarray, boxes: np.ndarray, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Crops (M, h, w, 3) uint8 of the M boxes that keep pixels, resized to `size` = (h, w),
    and the (N,) mask saying which input boxes they are."""
    h, w = size
    pix, valid = pixel_boxes(boxes, frame.shape[1], frame.shape[0])
    rows = np.flatnonzero(valid)
    crops = np.empty((len(rows), h, w, 3), dtype=np.uint8)
    for out, (x1, y1, x2, y2) in zip(crops, pix[rows], strict=True):
        cv2.resize(frame[y1:y2, x1:x2], (w, h), dst=out, interpolation=cv2.INTER_LINEAR)
    return crops, valid


def l2_normalise(x: np.ndarray) -> np.ndarray:
    """Unit rows as float32; all-zero rows stay zero (the tracker's own normaliser, so that an
    embedder's rows are already what the tracker would make of them)."""
    return unit_features(np.asarray(x, dtype=np.float32))[0]


def parse_size(size: tuple[int, int] | str | None, default: tuple[int, int]) -> tuple[int, int]:
    """Crop size (height, width) from a pair or "HxW" text (e.g. "128x64"); ConfigError if bad."""
    if size is None:
        return default
    try:
        if isinstance(size, str):
            h_text, w_text = size.lower().split("x")
            h, w = int(h_text), int(w_text)
        else:
            h, w = (int(v) for v in size)
    except (ValueError, TypeError):
        raise ConfigError(
            f"crop size must be HEIGHTxWIDTH such as 128x64 or (128, 64), got {size!r}"
        ) from None
    if not (8 <= h <= 1024 and 8 <= w <= 1024):
        raise ConfigError(f"crop size must be 8..1024 pixels each way, got {h}x{w}")
    return h, w


def cache_dir() -> Path:
    """Where built models are kept: $CROPTRACK_CACHE, else the user cache folder."""
    if os.environ.get("CROPTRACK_CACHE"):
        return Path(os.environ["CROPTRACK_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "croptrack"


class CropEmbedder:
    """Base of the image embedders: crop every box once, run one batch, unit rows out.

    Subclasses set `dim` and `crop_size` (h, w) and implement `embed_crops`.
    """

    dim: int
    crop_size: tuple[int, int]

    def embed(self, frame: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """(N, dim) float32 unit features for the N boxes; boxes without pixels give zeros."""
        frame = check_frame(frame)
        boxes = check_boxes(boxes)
        out = np.zeros((len(boxes), self.dim), dtype=np.float32)
        crops, valid = crop_batch(frame, boxes, self.crop_size)
        if len(crops):
            out[valid] = l2_normalise(self._finite(self.embed_crops(crops)))
        return out

    def _finite(self, features: np.ndarray) -> np.ndarray:
        """The model's (M, dim) features as float32; ConfigError naming this embedder where one
        is NaN or inf (a broken model or input normalisation), not numpy's error mid-run."""
        with np.errstate(over="ignore", invalid="ignore"):
            features = np.asarray(features, dtype=np.float32)
        bad = ~np.isfinite(features).reshape(len(features), -1).all(axis=1)
        if bad.any():
            raise ConfigError(
                f"embedder {type(self).__name__} gave NaN or inf features for {int(bad.sum())} "
                f"of {len(features)} crops (a broken model, or its input normalisation)"
            )
        return features

    def embed_crops(self, crops: np.ndarray) -> np.ndarray:
        """(M, dim) features of (M, h, w, 3) uint8 BGR crops of size `crop_size`."""
        raise NotImplementedError
