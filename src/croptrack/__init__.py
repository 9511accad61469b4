"""CropTrack: tracking with re-identification for precision agriculture."""

__version__ = "0.1.0"
