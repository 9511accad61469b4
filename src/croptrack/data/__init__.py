"""Data for experiments: the paper's detection-noise protocol and the rendered benchmark."""

from croptrack.data.perturb import (
    NOISE_LEVELS,
    NoiseParams,
    noise_params,
    perturb,
    perturb_sequence,
)

__all__ = ["NOISE_LEVELS", "NoiseParams", "noise_params", "perturb", "perturb_sequence"]
