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

__all__ = [
    "Detector",
    "DetectorError",
    "YoloDetector",
    "as_detections",
    "checked",
    "load_detector",
]

Detector = Callable[[np.ndarray], np.ndarray]


class DetectorError(ConfigError):
    """A detector plug-in raised or returned something that is not detections: one line that
    names the plug-in, not a traceback through the frame loop. A ConfigError, as the output
    checks always raised, so that callers catching that still do."""


def as_detections(out: Any, source: str = "detector") -> np.ndarray:
    """A detector's output as a finite float64 (N, 6) array; DetectorError naming `source`
    if it is not one (wrong shape, strings or objects, NaN)."""
    what = f"{type(out).__name__} of {out.dtype}" if isinstance(out, np.ndarray) else None
    try:
        raw = np.asarray(out)
        if raw.dtype.kind not in "biuf":  # strings, objects, complex: not box coordinates
            raise TypeError(raw.dtype)
        dets = raw.astype(np.float64)
    except (TypeError, ValueError):
        what = what or type(out).__name__
        raise DetectorError(f"{source} returned {what}, not a numeric (N, 6) array") from None
    if dets.size == 0:
        return np.empty((0, 6))
    if dets.ndim != 2 or dets.shape[1] not in (5, 6):
        raise DetectorError(f"{source} must return (N, 6) x1,y1,x2,y2,score,cls; got {dets.shape}")
    if not np.isfinite(dets).all():
        raise DetectorError(f"{source} returned NaN or inf")
    if dets.shape[1] == 5:
        dets = np.column_stack([dets, np.zeros(len(dets))])
    return dets


def checked(detector: Detector, source: str = "detector") -> Detector:
    """`detector` with its output checked and normalised by `as_detections` on every frame.

    An exception inside the plug-in becomes a DetectorError naming it and the frame (its calls
    counted from 1); Ctrl-C (KeyboardInterrupt) passes through, so a run still stops cleanly.
    """
    calls = 0

    def detect(frame: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        try:
            out = detector(frame)
        except Exception as exc:
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            where = f"{source} failed on frame {calls}"
            raise DetectorError(f"{where}: {reason.splitlines()[0]}") from exc
        return as_detections(out, f"{source} on frame {calls}")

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
