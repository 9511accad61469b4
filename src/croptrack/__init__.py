"""CropTrack: tracking with re-identification for precision agriculture."""

from croptrack.config import PRESETS, TrackerConfig
from croptrack.tracker import CropTrack

__version__ = "0.1.0"
__all__ = ["PRESETS", "CropTrack", "TrackerConfig", "__version__"]
