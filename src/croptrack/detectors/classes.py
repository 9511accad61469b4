"""`--classes`: keep some classes' boxes, checked against the classes the detector declares."""

from __future__ import annotations

import logging

import numpy as np

from croptrack.detectors.checks import CheckedDetector
from croptrack.errors import ConfigError

log = logging.getLogger(__name__)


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
