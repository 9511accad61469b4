"""`--detector yolo:WEIGHTS`: an ultralytics model as a detector, where the user has
ultralytics installed (CropTrack itself does not depend on it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from croptrack.errors import ConfigError, InputError


class YoloDetector:
    """An ultralytics model (anything called as `model(frame, conf=, verbose=False)` that returns
    results with `.boxes.xyxy`, `.boxes.conf`, `.boxes.cls`) as a CropTrack detector.

    `conf` is kept low (0.1, ByteTrack's floor) because the tracker uses low-score boxes too.
    """

    def __init__(self, model: Any, *, conf: float = 0.1) -> None:
        self.model = model
        self.conf = conf

    @classmethod
    def from_weights(cls, weights: str | Path, **kwargs: Any) -> YoloDetector:
        """Load `ultralytics.YOLO(weights)`; ConfigError when ultralytics is missing."""
        try:
            from ultralytics import YOLO
        except ImportError:
            raise ConfigError(
                "--detector yolo:WEIGHTS needs the ultralytics package (pip install ultralytics)"
            ) from None
        weights = Path(weights)
        if weights.suffix in (".pt", ".onnx") and not weights.is_file():
            raise InputError(weights, "YOLO weights file not found")
        return cls(YOLO(str(weights)), **kwargs)

    @property
    def names(self) -> dict[int, str] | None:
        """The model's {class id: name} (ultralytics models carry them), else None."""
        names = getattr(self.model, "names", None)
        return dict(names) if isinstance(names, dict) else None

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        result = self.model(frame, conf=self.conf, verbose=False)[0]
        boxes = result.boxes
        columns = [_numpy(boxes.xyxy).reshape(-1, 4), _numpy(boxes.conf), _numpy(boxes.cls)]
        return np.column_stack(columns) if len(columns[0]) else np.empty((0, 6))


def _numpy(x: Any) -> np.ndarray:
    """A torch tensor (on any device) or array-like as a float64 numpy array."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def yolo_from_weights(weights: str) -> YoloDetector:
    """The `yolo:WEIGHTS` factory (YoloDetector.from_weights)."""
    return YoloDetector.from_weights(weights)
