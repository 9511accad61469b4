"""Detectors for `croptrack track --detector`: frame in, (N, 6) detections out.

A detector is any callable `frame (H, W, 3) BGR uint8 -> (N, 6) x1, y1, x2, y2, score, cls`
(an (N, 5) array means class 0), given a read-only view of the frame (the tracker, the embedder
and the video read the same pixels after it); it may declare its classes as a `names` dict
({id: name}) so that `--classes` can be checked before the first frame. `--detector` names one:

- `onnx:MODEL.onnx[?opts]`: a YOLO export run by onnxruntime, offline, no torch (`.onnx`);
- `yolo:WEIGHTS`: an ultralytics model, where the user has ultralytics installed (`.yolo`);
- `module:callable`: a plug-in, imported from sys.path or the current folder (`.plugin`).

The built-in kinds are the registry `DETECTORS` (prefix -> factory of the text after the
prefix, one line each below, imported on first use: onnx needs OpenCV and onnxruntime); a spec
whose prefix is not registered is a plug-in. Every detector's output passes the same checks
(`.checks`) and, with `--classes`, the same class filter (`.classes`).
"""

from __future__ import annotations

from collections.abc import Callable

from croptrack.detectors.checks import (
    CheckedDetector,
    Detector,
    DetectorError,
    as_detections,
    checked,
)
from croptrack.detectors.classes import ClassFilter, keep_classes, parse_classes
from croptrack.detectors.plugin import plugin
from croptrack.detectors.yolo import YoloDetector, yolo_from_weights
from croptrack.errors import ConfigError
from croptrack.registry import Registry

__all__ = [
    "DETECTORS",
    "CheckedDetector",
    "ClassFilter",
    "Detector",
    "DetectorError",
    "DetectorFactory",
    "YoloDetector",
    "as_detections",
    "checked",
    "keep_classes",
    "load_detector",
    "parse_classes",
    "yolo_from_weights",
]

DetectorFactory = Callable[[str], Detector]  # the spec's text after "PREFIX:" -> a detector

DETECTORS: Registry[DetectorFactory] = Registry("detector kind")
DETECTORS.register("onnx", "croptrack.detectors.onnx:from_spec")
DETECTORS.register("yolo", "croptrack.detectors.yolo:yolo_from_weights")


def load_detector(spec: str) -> CheckedDetector:
    """`onnx:MODEL.onnx[?opts]`, `yolo:WEIGHTS` or a `module:callable` plug-in, output-checked."""
    prefix, sep, rest = spec.partition(":")
    if not sep or not prefix or not rest:
        raise ConfigError(
            f"--detector {spec!r}: expected module:callable, onnx:MODEL.onnx or yolo:WEIGHTS"
        )
    if prefix not in DETECTORS:  # a plug-in: `module:callable` is the detector itself
        return checked(plugin(spec), spec)
    return checked(DETECTORS[prefix](rest), spec)
