"""`precomputed`: features read from a .npy whose row i belongs to row i of det.txt.

For features made elsewhere (the paper's PHA model on a GPU machine, say). A pipeline that
knows the frame number asks `features_for(frame)`; `embed(frame, boxes)` serves the tracker's
embedder protocol by matching the boxes against the det.txt rows of the current frame (frames
are taken in order from 1), so filtered or reordered detections still
get their own rows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from croptrack.appearance.base import check_boxes, l2_normalise
from croptrack.errors import ConfigError, InputError
from croptrack.io.mot import frame_index, read_det, read_features, tlwh_to_xyxy

BOX_TOLERANCE = 1e-3  # pixels; boxes pass through float formatting on their way


def features_file(det: str | Path) -> Path:
    """The .npy `precomputed` reads for a det.txt by default: its name with .npy."""
    return Path(det).with_suffix(".npy")


class PrecomputedEmbedder:
    """Unit features of the detections of a det.txt, by frame."""

    def __init__(self, det: str | Path, features: str | Path | None = None) -> None:
        self.det_path = Path(det)
        self.features_path = Path(features) if features else features_file(self.det_path)
        rows = read_det(self.det_path)
        self.features = l2_normalise(read_features(self.features_path, len(rows), self.det_path))
        self.dim = self.features.shape[1]
        self._frames = frame_index(rows[:, 0])
        self._boxes = tlwh_to_xyxy(rows[:, 2:6])
        self.next_frame = 1

    def features_for(self, frame: int) -> np.ndarray:
        """(n, dim) features of frame `frame`'s det.txt rows, in file order."""
        return self.features[self._rows(frame)]

    def _rows(self, frame: int) -> np.ndarray:
        return self._frames.get(int(frame), np.empty(0, dtype=np.intp))

    def embed(self, frame: np.ndarray | None, boxes: np.ndarray) -> np.ndarray:  # noqa: ARG002 (Embedder protocol; reads det.txt rows, not images)
        """(N, dim) features of `boxes`, each matched to a det.txt row of the current frame;
        then moves on to the next frame. The image is not looked at."""
        boxes = check_boxes(boxes)
        current = self.next_frame
        self.next_frame += 1
        rows = self._rows(current)
        free = np.ones(len(rows), dtype=bool)
        out = np.zeros((len(boxes), self.dim), dtype=np.float32)
        for i, box in enumerate(boxes):
            same = free & np.all(np.abs(self._boxes[rows] - box) <= BOX_TOLERANCE, axis=1)
            if not same.any():
                raise InputError(
                    self.det_path,
                    f"frame {current}: box {np.round(box, 3).tolist()} is not a detection of "
                    f"this frame, so {self.features_path.name} has no feature for it "
                    "(pass features to the tracker, or embed every frame in order)",
                )
            j = int(np.argmax(same))
            free[j] = False
            out[i] = self.features[rows[j]]
        return out


def det_features(embedder: str, det: str | Path | None) -> np.ndarray | None:
    """Unit features of every det.txt row when `embedder` is `precomputed`, else None: they
    are read from the .npy, not computed from images, so a run without images keeps them."""
    if embedder.strip() != "precomputed" or det is None:
        return None
    return PrecomputedEmbedder(det).features


def from_det(
    *, det: str | Path | None = None, features: str | Path | None = None
) -> PrecomputedEmbedder:
    """The `precomputed` factory: needs `det`, the det.txt of the source being tracked."""
    if det is None:
        raise ConfigError("embedder 'precomputed' needs det= (the det.txt its .npy belongs to)")
    return PrecomputedEmbedder(det, features)
