"""Rendering parameters of a synthetic sequence, validated once with ConfigError."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

from croptrack.data.perturb import noise_params
from croptrack.errors import ConfigError

PRESETS = ("cotton", "grapes")

# objects per screen: TexCot22 has ~24 bolls per frame; the grape rows fewer, larger bunches
DEFAULT_DENSITY = {"cotton": 25.0, "grapes": 12.0}


@dataclass(frozen=True)
class SynthConfig:
    """One sequence: preset, image size, length, density, difficulty, frame rate, noise level.

    density: mean number of objects in a frame (None: the preset's default).
    difficulty: 0..1, scales occluding leaves, camera speed changes and jitter, illumination
        drift and the passing shadow's darkness.
    noise: detection-noise level (A-D) used for det/det.txt.
    min_visibility: objects less visible than this (occlusion or image border) have no gt row.
    """

    preset: str
    width: int = 960
    height: int = 540
    n_frames: int = 300
    density: float | None = None
    difficulty: float = 0.5
    fps: float = 30.0
    noise: str = "B"
    min_visibility: float = 0.25
    jpeg_quality: int = 92

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ConfigError(
                f"unknown preset {self.preset!r} (choose one of {', '.join(PRESETS)})"
            )
        if self.density is None:
            object.__setattr__(self, "density", DEFAULT_DENSITY[self.preset])
        for name, low, high in (
            ("width", 32, 8192),
            ("height", 32, 8192),
            ("n_frames", 1, 100_000),
            ("jpeg_quality", 1, 100),
        ):
            value = getattr(self, name)
            if not (
                isinstance(value, int) and not isinstance(value, bool) and low <= value <= high
            ):
                raise ConfigError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
        for name, low, high in (("density", 0.0, 500.0), ("fps", 0.0, 240.0)):
            value = getattr(self, name)
            if not (_number(value) and low < value <= high):
                raise ConfigError(f"{name} must be in ({low:g}, {high:g}], got {value!r}")
        for name in ("difficulty", "min_visibility"):
            value = getattr(self, name)
            if not (_number(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"{name} must be in [0, 1], got {value!r}")
        noise_params(self.noise)

    @property
    def ref(self) -> float:
        """Linear size of this image relative to the 960x540 reference (object sizes follow)."""
        return math.sqrt(self.width * self.height / (960 * 540))


def _number(value: object) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
