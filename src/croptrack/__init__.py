"""CropTrack: tracking with re-identification for precision agriculture."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"
__all__ = ["PRESETS", "CropTrack", "TrackerConfig", "__version__"]

if TYPE_CHECKING:
    from croptrack.config import PRESETS, TrackerConfig
    from croptrack.tracker import CropTrack

# Imported on first use, not with the package: `croptrack --help` and modules that need only
# a constant do not pay for scipy, OpenCV and the tracker (see tests/test_startup.py).
_LAZY = {
    "PRESETS": "croptrack.config",
    "TrackerConfig": "croptrack.config",
    "CropTrack": "croptrack.tracker",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'croptrack' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
