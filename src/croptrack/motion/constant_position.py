"""AgriSORT's motion model: crops stand still, only the camera's motion (the warp) moves them.

Today the constant-velocity filter with every velocity zeroed before each prediction: the
means stay put, but the covariance still grows as the constant-velocity filter's does (its
velocity variance feeds the position variance), and `motion.lost_motion` is not read. Kept so that
the `agrisort` preset's outputs stay as measured; a covariance of its own (position noise only)
is the next change, and a change of outputs.
"""

from __future__ import annotations

import numpy as np

from croptrack.motion.constant_velocity import ConstantVelocity
from croptrack.track import Tracks


class ConstantPosition(ConstantVelocity):
    """Every track keeps its box from frame to frame (before the camera's warp)."""

    def moving(self, tracks: Tracks) -> np.ndarray:
        mean = tracks.mean.copy()
        mean[:, 4:] = 0.0
        return mean
