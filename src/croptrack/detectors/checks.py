"""The checks every detector's output passes: shape, numbers, bounds, and one-line errors that
name the detector and the frame instead of a traceback through the frame loop."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from croptrack.errors import ConfigError
from croptrack.io.mot import MAX_COORD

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
