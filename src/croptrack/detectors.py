"""Detector plug-ins for `croptrack track --detector`: frame in, (N, 6) detections out.

A plug-in is any callable `frame (H, W, 3) BGR uint8 -> (N, 6) x1, y1, x2, y2, score, cls`
(an (N, 5) array means class 0), named `module:callable` and imported from sys.path. An
ultralytics YOLO model is adapted by `YoloDetector` (`--detector yolo:weights.pt`) when the
user has ultralytics installed; CropTrack itself does not depend on it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from croptrack.errors import ConfigError, InputError

__all__ = ["Detector", "YoloDetector", "as_detections", "checked", "load_detector"]

Detector = Callable[[np.ndarray], np.ndarray]


def as_detections(out: Any, source: str = "detector") -> np.ndarray:
    """A detector's output as a finite float64 (N, 6) array; ConfigError naming `source` if not."""
    try:
        dets = np.asarray(out, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{source} returned {type(out).__name__}, not an array") from None
    if dets.size == 0:
        return np.empty((0, 6))
    if dets.ndim != 2 or dets.shape[1] not in (5, 6):
        raise ConfigError(f"{source} must return (N, 6) x1,y1,x2,y2,score,cls; got {dets.shape}")
    if not np.isfinite(dets).all():
        raise ConfigError(f"{source} returned NaN or inf")
    if dets.shape[1] == 5:
        dets = np.column_stack([dets, np.zeros(len(dets))])
    return dets


def checked(detector: Detector, source: str = "detector") -> Detector:
    """`detector` with its output checked and normalised by `as_detections` on every frame."""

    def detect(frame: np.ndarray) -> np.ndarray:
        return as_detections(detector(frame), source)

    return detect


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


def load_detector(spec: str) -> Detector:
    """`module:callable` (imported from sys.path) or `yolo:WEIGHTS`, output-checked."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"--detector {spec!r}: expected module:callable or yolo:WEIGHTS")
    if module_name == "yolo":
        return checked(YoloDetector.from_weights(attr), spec)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"--detector {spec!r}: cannot import {module_name!r} ({exc})") from None
    detector = getattr(module, attr, None)
    if not callable(detector):
        raise ConfigError(f"--detector {spec!r}: {module_name} has no callable {attr!r}")
    return checked(detector, spec)
