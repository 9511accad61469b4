"""FastTracker's occlusion-aware restoration, an optional part of the track life.

An unmatched track whose predicted box is mostly covered by a track matched this frame is
occluded: its velocity goes back to that of `occlusion.rollback` updates ago (before the
occluder pulled at it), is damped, and its box is enlarged once, so that it coasts to where the
object will reappear and still overlaps it there. It then stays tracked `occlusion.frames`, and
a lost track occluded within `occlusion.window` frames is not removed.
"""

from __future__ import annotations

import numpy as np

from croptrack.association import coverage
from croptrack.config import TrackerConfig
from croptrack.kalman import xyah_to_xyxy
from croptrack.tracks import Tracks


class OcclusionRestoration:
    """Occlusion's marks on `Tracks` (occluded_at, last_occluded, velocities) and their use."""

    def __init__(self, config: TrackerConfig) -> None:
        self.cover = config.occlusion.cover
        self.frames = config.frames(config.occlusion.frames)
        self.window = config.frames(config.occlusion.window)
        self.history = config.occlusion.rollback  # velocities kept per track for the roll-back
        self.damping = config.occlusion.damping
        self.enlarge = config.occlusion.enlarge

    @classmethod
    def from_config(cls, config: TrackerConfig) -> OcclusionRestoration | None:
        """The policy, or None where the `occlusion` section is None (off)."""
        return cls(config) if config.occlusion is not None else None

    def matched(self, t: Tracks, rows: np.ndarray) -> None:
        """Matched tracks are no longer occluded; their new velocity joins their history."""
        t.occluded_at[rows] = 0
        if self.history:
            t.velocities[rows] = np.roll(t.velocities[rows], -1, axis=1)
            t.velocities[rows, -1] = t.mean[rows, 4:]

    def occlude(
        self, t: Tracks, candidates: np.ndarray, matched: np.ndarray, frame_id: int
    ) -> None:
        """Mark the `candidates` (tracked, just unmatched) that a matched track covers, and
        roll back, damp and enlarge their predictions."""
        occluders = matched[t.activated[matched] & (t.occluded_at[matched] == 0)]
        if len(candidates) == 0 or len(occluders) == 0:
            return
        cover = coverage(xyah_to_xyxy(t.mean[candidates]), xyah_to_xyxy(t.mean[occluders]))
        hidden = candidates[cover.max(axis=1) > self.cover]
        if len(hidden) == 0:
            return
        t.occluded_at[hidden] = t.last_occluded[hidden] = frame_id
        if self.history:
            old = hidden[t.length[hidden] >= self.history]  # enough updates to roll back
            t.mean[old, 4:] = t.velocities[old, 0]
        t.mean[hidden, 4:] *= self.damping
        t.mean[hidden, 3] *= self.enlarge

    def keeps_tracked(self, t: Tracks, frame_id: int) -> np.ndarray:
        """(T,) bool: occluded tracks that stay tracked though unmatched."""
        return (t.occluded_at > 0) & (frame_id - t.occluded_at < self.frames)

    def keeps_lost(self, t: Tracks, frame_id: int) -> np.ndarray:
        """(T,) bool: lost tracks occluded recently enough not to be removed."""
        return (t.last_occluded > 0) & (frame_id - t.last_occluded <= self.window)
