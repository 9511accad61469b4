"""Detector plug-ins for `croptrack track --detector`: frame in, (N, 6) detections out.

A plug-in is any callable `frame (H, W, 3) BGR uint8 -> (N, 6) x1, y1, x2, y2, score, cls`
(an (N, 5) array means class 0), named `module:callable` and imported from sys.path or the
current folder. It is given a read-only view of the frame (the tracker, the embedder and the
video read the same pixels after it), and may declare its classes as a `names` dict
({id: name}) so that `--classes` can be checked before the first frame. Built-in kinds are
looked up by prefix in DETECTORS (prefix -> "module:factory", imported on first use):
`onnx:MODEL.onnx[?opts]` runs a YOLO export with onnxruntime (croptrack.onnx_detector,
offline, no torch), and `yolo:weights.pt` adapts an ultralytics model
(`YoloDetector`) when the user has ultralytics installed; CropTrack itself does not depend on it.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from croptrack.errors import ConfigError, InputError
from croptrack.io.mot import MAX_COORD

__all__ = [
    "DETECTORS",
    "CheckedDetector",
    "ClassFilter",
    "Detector",
    "DetectorError",
    "YoloDetector",
    "as_detections",
    "checked",
    "keep_classes",
    "load_detector",
    "yolo_from_weights",
    "parse_classes",
]

Detector = Callable[[np.ndarray], np.ndarray]

log = logging.getLogger(__name__)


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
    if np.abs(dets[:, :4]).max() > MAX_COORD:  # the tracker's bound on coordinates
        raise DetectorError(f"{source} returned a box coordinate beyond +-{MAX_COORD:g} px")
    if dets.shape[1] == 5:
        dets = np.column_stack([dets, np.zeros(len(dets))])
    return dets


class CheckedDetector:
    """`detector` with its output checked and normalised by `as_detections` on every frame.

    An exception inside the plug-in becomes a DetectorError naming it and the frame (its calls
    counted from 1); Ctrl-C (KeyboardInterrupt) passes through, so a run still stops cleanly.
    A class, not a closure, so that the plug-in's class `names` stay reachable.
    """

    def __init__(self, detector: Detector, source: str = "detector") -> None:
        self.detector = detector
        self.source = source
        self.calls = 0

    @property
    def names(self) -> dict[int, str] | None:
        """{class id: name} where the detector has them (e.g. an ONNX model's metadata)."""
        names = getattr(self.detector, "names", None)
        return names if isinstance(names, dict) else None

    @property
    def class_ids(self) -> tuple[int, ...] | None:
        """The class ids the detector can give: its names' ids, else `range(n_classes)` where
        it says how many (an ONNX model's output), else None (a plug-in that does not say)."""
        if self.names:
            return tuple(sorted(self.names))
        n = getattr(self.detector, "n_classes", None)
        return tuple(range(n)) if isinstance(n, int) and n > 0 else None

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        self.calls += 1
        try:
            out = self.detector(_read_only(frame))
        except Exception as exc:
            where = f"{self.source} failed on frame {self.calls}"
            if _wrote_read_only(exc):
                raise DetectorError(
                    f"{where}: it wrote into the frame it was given, which is read-only "
                    "(the tracker and the video use it after the detector); draw on frame.copy()"
                ) from exc
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise DetectorError(f"{where}: {reason.splitlines()[0]}") from exc
        return as_detections(out, f"{self.source} on frame {self.calls}")


def _read_only(frame: np.ndarray) -> np.ndarray:
    """A read-only view of `frame` (no copy): a detector that draws on it raises."""
    if not isinstance(frame, np.ndarray):
        return frame
    view = frame.view()
    view.flags.writeable = False
    return view


def _wrote_read_only(exc: Exception) -> bool:
    """Whether `exc` is NumPy's ("assignment destination is read-only", a ValueError) or
    OpenCV's ("... marked as readonly") refusal to write into a read-only array."""
    text = str(exc)
    numpy = isinstance(exc, ValueError) and "is read-only" in text
    return numpy or (type(exc).__module__.startswith("cv2") and "readonly" in text)


def checked(detector: Detector, source: str = "detector") -> CheckedDetector:
    """`detector` wrapped in a CheckedDetector (one-line errors naming `source`)."""
    return CheckedDetector(detector, source)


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


# Built-in detector kinds: `PREFIX:REST` -> "module:factory", the factory that builds the
# detector from REST, imported only when its kind is asked for (onnx: needs cv2 + onnxruntime,
# yolo: ultralytics). A spec whose prefix is not here is a `module:callable` plug-in. Adding a
# kind: write its factory `(rest: str) -> Detector` and add one line here.
DETECTORS: dict[str, str] = {
    "onnx": "croptrack.onnx_detector:from_spec",
    "yolo": "croptrack.detectors:yolo_from_weights",
}


def _import_plugin(name: str) -> Any:
    """Import plug-in module `name` from sys.path, else from the current folder.

    The `croptrack` script's sys.path holds its own bin folder, not the folder it is run in
    (unlike `python -m`), so `detect.py` beside the user's video was not found without
    PYTHONPATH. The folder is put first only for this import and taken away after, so that a
    stray file there (`cv2.py`) cannot shadow a library imported later; installed modules win
    because sys.path is tried first.
    """
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        if exc.name != name.partition(".")[0] or cwd in sys.path:
            raise
    sys.path.insert(0, cwd)
    try:
        importlib.invalidate_caches()  # a file written since the last import is seen
        return importlib.import_module(name)
    finally:
        if cwd in sys.path:
            sys.path.remove(cwd)


def _plugin(spec: str, module_name: str, attr: str) -> Detector:
    """Callable `attr` of plug-in module `module_name`; ConfigError naming `spec` if the names
    are not Python names (`.mydet`, a relative import, has no package to be relative to), the
    module does not import (or fails while importing), has no such callable, or it is a
    built-in function (`os:system`, `builtins:print`: never a detector, only a typo's harm)."""
    if not (attr.isidentifier() and all(p.isidentifier() for p in module_name.split("."))):
        raise ConfigError(
            f"--detector {spec!r}: expected module:callable with Python names "
            "(e.g. mydet:detect or pkg.mydet:detect, no leading dot or path)"
        )
    try:
        module = _import_plugin(module_name)
    except ImportError as exc:
        raise ConfigError(f"--detector {spec!r}: cannot import {module_name!r} ({exc})") from None
    except Exception as exc:  # the plug-in's own code failed while importing
        reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise ConfigError(f"--detector {spec!r}: importing it failed ({reason})") from None
    detector = getattr(module, attr, None)
    if not callable(detector):
        raise ConfigError(f"--detector {spec!r}: {module_name} has no callable {attr!r}")
    if isinstance(detector, types.BuiltinFunctionType):  # os:system, builtins:print
        raise ConfigError(
            f"--detector {spec!r}: {module_name}.{attr} is a built-in function, not a detector "
            "(a function of yours: frame -> (N, 6) boxes)"
        )
    return detector


def load_detector(spec: str) -> CheckedDetector:
    """`onnx:MODEL.onnx[?opts]`, `yolo:WEIGHTS` or a `module:callable` plug-in, output-checked."""
    prefix, sep, rest = spec.partition(":")
    if not sep or not prefix or not rest:
        raise ConfigError(
            f"--detector {spec!r}: expected module:callable, onnx:MODEL.onnx or yolo:WEIGHTS"
        )
    if prefix not in DETECTORS:  # a plug-in: `module:callable` is the detector itself
        return checked(_plugin(spec, prefix, rest), spec)
    module, _, factory = DETECTORS[prefix].partition(":")
    return checked(getattr(importlib.import_module(module), factory)(rest), spec)


def parse_classes(text: str, names: dict[int, str] | None = None) -> tuple[int, ...]:
    """`--classes 0,2` (or names the detector has, `--classes cotton,weed`) as class ids."""
    by_name = {v: k for k, v in (names or {}).items()}
    ids = []
    for token in (t.strip() for t in text.split(",")):
        if token.lstrip("-").isdigit() and int(token) >= 0:
            ids.append(int(token))
        elif token in by_name:
            ids.append(by_name[token])
        else:
            known = f"; the detector's: {', '.join(by_name)}" if by_name else ""
            raise ConfigError(f"--classes {text!r}: {token!r} is not a class id{known}")
    return tuple(dict.fromkeys(ids))


class ClassFilter(CheckedDetector):
    """A checked detector that keeps only some classes' boxes, before the tracker sees them.

    A detector that does not declare its classes is checked on its output instead: the
    first frame whose boxes are all of other classes is said, once, in a warning naming the
    classes it found (the run goes on: that frame may only lack the kept objects).
    """

    def __init__(self, detector: CheckedDetector, keep: tuple[int, ...]) -> None:
        super().__init__(detector.detector, detector.source)
        self.classes = keep
        self._keep = np.asarray(keep, dtype=np.float64)
        self._warned = detector.class_ids is not None  # checked in keep_classes

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        dets = super().__call__(frame)
        kept = np.isin(dets[:, 5], self._keep)
        if not self._warned and len(dets) and not kept.any():
            self._warned = True
            found = ", ".join(f"{c:g}" for c in np.unique(dets[:, 5]))
            log.warning(
                "--classes %s: frame %d's %d boxes from %s are all of other classes (%s); "
                "the detector does not declare its classes (a `names` dict), check --classes",
                ",".join(map(str, self.classes)),
                self.calls,
                len(dets),
                self.source,
                found,
            )
        return dets[kept]


def keep_classes(detector: CheckedDetector, classes: str) -> ClassFilter:
    """`detector` keeping only the `--classes` it names (ids, or its class names).

    ConfigError listing the detector's classes for an id it cannot give; a detector that does
    not say which it gives (a plug-in without `names`) is checked on its output (ClassFilter).
    """
    keep = parse_classes(classes, detector.names)
    known = detector.class_ids
    if known is not None:
        missing = [c for c in keep if c not in known]
        if missing:
            names = detector.names or {}
            listed = ", ".join(f"{c} ({names[c]})" if c in names else str(c) for c in known)
            raise ConfigError(
                f"--classes {classes!r}: {detector.source} has no class "
                f"{', '.join(map(str, missing))}; its classes: {listed}"
            )
    return ClassFilter(detector, keep)
