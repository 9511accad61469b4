"""Camera path and illumination: what changes from frame to frame besides the objects.

The camera moves along the row (world x) at a speed that accelerates and decelerates, with
lateral jitter (world y) and, for side views, a varying distance to the row and a yaw that makes
the row recede (objects grow or shrink as they cross the frame). Points are projected with a
pinhole model; the background plane is warped by the matching homography.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


def smooth_profile(
    rng: np.random.Generator, n: int, period: float, low: float, high: float
) -> np.ndarray:
    """(n,) values wandering smoothly between random levels in [low, high] every `period` steps."""
    period = max(period, 1.0)
    knots = rng.uniform(low, high, int(n / period) + 3)
    pos = np.arange(n) / period + rng.uniform(0, 1)
    i = pos.astype(int)
    w = pos - i
    w = w * w * (3 - 2 * w)  # smoothstep: no speed jumps at knots
    return knots[i] * (1 - w) + knots[i + 1] * w


@dataclass(frozen=True)
class Camera:
    """Pinhole camera moving along the row plane (world z = 0); arrays are per frame."""

    width: int
    height: int
    focal: float  # pixels
    yaw: float  # radians; 0 looks straight at the row
    x: np.ndarray  # (T,) position along the row
    y: np.ndarray  # (T,) lateral / vertical offset
    dist: np.ndarray  # (T,) distance to the row plane

    def project(
        self, px: np.ndarray, py: np.ndarray, depth: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points (T, N) or (N,) at `depth` in front of the plane -> image u, v, scale (T, N).

        Negative depth is nearer the camera. `scale` is image pixels per world unit (<= 0 means
        behind the camera).
        """
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rx = px - self.x[:, None]
        ry = py - self.y[:, None]
        dd = self.dist[:, None] + depth
        zc = rx * s + dd * c
        zs = np.where(zc > 1e-6, zc, np.inf)
        u = self.width / 2 + self.focal * (rx * c - dd * s) / zs
        v = self.height / 2 + self.focal * ry / zs
        return u, v, np.where(zc > 1e-6, self.focal / zs, 0.0)

    def homography(self, t: int, origin: tuple[float, float], depth: float = 0.0) -> np.ndarray:
        """3x3 map from frame pixels to canvas pixels of the plane at `depth` (for warping)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        f, cx, cy = self.focal, self.width / 2, self.height / 2
        dd = self.dist[t] + depth
        plane = np.array(
            [[dd * c, 0.0, dd * (f * s - cx * c)], [0.0, dd, -dd * cy], [-s, 0.0, f * c + cx * s]]
        )
        shift = np.array(
            [[1.0, 0, self.x[t] - origin[0]], [0, 1.0, self.y[t] - origin[1]], [0, 0, 1]]
        )
        return shift @ plane

    def footprint(self, depth: float = 0.0) -> tuple[float, float, float, float]:
        """World (x0, y0, x1, y1) seen over the whole path on the plane at `depth`."""
        corners = np.array(
            [[0, 0, 1], [self.width, 0, 1], [0, self.height, 1], [self.width, self.height, 1]],
            np.float64,
        ).T
        pts = np.stack(
            [self.homography(t, (0.0, 0.0), depth) @ corners for t in range(len(self.x))]
        )
        xy = pts[:, :2] / pts[:, 2:3]
        return (
            float(xy[:, 0].min()),
            float(xy[:, 1].min()),
            float(xy[:, 0].max()),
            float(xy[:, 1].max()),
        )

    def is_translation(self) -> bool:
        """True when every frame is an integer crop of the canvas (overhead, fixed height)."""
        return (
            self.yaw == 0.0
            and bool(np.all(self.dist == self.focal))
            and bool(np.all(self.x == np.round(self.x)))
            and bool(np.all(self.y == np.round(self.y)))
        )


def camera_path(
    rng: np.random.Generator,
    *,
    width: int,
    height: int,
    n_frames: int,
    fps: float,
    speed: float,
    difficulty: float,
    ref: float,
    yaw: float = 0.0,
    zoom: float = 0.0,
    integer: bool = False,
) -> Camera:
    """A camera moving at `speed` world units per second on average, changing speed with difficulty.

    Speed changes are smooth between random levels every ~1.5 s (down to 20 % or up to 190 % at
    difficulty 1). Lateral jitter is a slow sway plus per-frame shake; `zoom` is the relative
    change of distance to the row. `integer` rounds positions (pure crops of the canvas).
    """
    d = difficulty
    factor = smooth_profile(rng, n_frames, 1.5 * fps, 1 - 0.8 * d, 1 + 0.9 * d)
    direction = rng.choice([-1.0, 1.0])
    step = direction * speed / fps * np.maximum(factor, 0.05)
    x = np.concatenate([[0.0], np.cumsum(step[:-1])])
    sway = (
        10
        * ref
        * d
        * np.sin(
            2 * np.pi * np.arange(n_frames) / (rng.uniform(2, 4) * fps) + rng.uniform(0, 2 * np.pi)
        )
    )
    shake = np.convolve(rng.normal(0, 1.2 * ref * d, n_frames + 2), [0.25, 0.5, 0.25], "valid")
    y = sway + shake
    focal = 1000.0 * ref / np.cos(yaw)
    base = focal * np.cos(yaw)
    dist = base * (1 + zoom * smooth_profile(rng, n_frames, 2.5 * fps, -1, 1))
    if integer:
        x, y = np.round(x), np.round(y)
    return Camera(width, height, float(focal), float(yaw), x, y, dist)


@dataclass(frozen=True)
class Lighting:
    """Per-frame illumination: global gain and colour drift, one passing shadow, vignetting."""

    gain: np.ndarray  # (T, 3) BGR gain
    shadow_lead: np.ndarray  # (T,) shadow front position along `shadow_dir` (-2: none)
    shadow_trail: np.ndarray  # (T,) shadow back position
    shadow_dir: tuple[float, float]
    shadow_depth: float  # darkening inside the shadow, 0..1
    softness: float

    def gain_map(self, t: int, width: int, height: int) -> np.ndarray:
        """(H, W, 3) float32 multiplicative gain of frame t (computed at 1/8 size, upsampled)."""
        h, w = max(2, height // 8), max(2, width // 8)
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        nx, ny = xs / (w - 1) * 2 - 1, ys / (h - 1) * 2 - 1
        vignette = 1 - 0.18 * (nx * nx + ny * ny) / 2
        s = nx * self.shadow_dir[0] + ny * self.shadow_dir[1]
        inside = _sigmoid((self.shadow_lead[t] - s) / self.softness) * _sigmoid(
            (s - self.shadow_trail[t]) / self.softness
        )
        tint = np.array([0.8, 1.0, 1.1], np.float32)  # shade is bluish
        dark = 1 - self.shadow_depth * inside[..., None] * tint
        small = (vignette[..., None] * dark * self.gain[t][None, None, :]).astype(np.float32)
        return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1 / (1 + np.exp(-np.clip(x, -30, 30)))


def lighting(rng: np.random.Generator, n_frames: int, fps: float, difficulty: float) -> Lighting:
    """Illumination drift (+-20 % at difficulty 1) and a sudden shadow that passes once.

    The shadow's front sweeps over the frame in a few frames, covers 40-100 % of it for 1-3 s,
    then leaves the same way (a cloud or the rig's shadow); its darkness grows with difficulty.
    """
    d = difficulty
    level = smooth_profile(rng, n_frames, 3 * fps, 1 - 0.2 * d, 1 + 0.15 * d)
    colour = np.stack(
        [smooth_profile(rng, n_frames, 4 * fps, 1 - 0.05 * d, 1 + 0.05 * d) for _ in range(3)], 1
    )
    gain = (level[:, None] * colour).astype(np.float32)
    t = np.arange(n_frames)
    start = rng.uniform(0.2, 0.55) * n_frames
    hold = rng.uniform(1, 3) * fps
    sweep = rng.uniform(3, 8)
    reach = rng.uniform(-0.2, 1.6)
    lead = np.clip((t - start) / sweep, 0, 1) * (reach + 1.6) - 1.6
    trail = np.clip((t - start - hold) / sweep, 0, 1) * (reach + 2.2) - 1.6  # ends past lead
    trail = np.where(t < start + hold, -9.0, trail)
    angle = rng.uniform(0, 2 * np.pi)
    return Lighting(
        gain=gain,
        shadow_lead=lead,
        shadow_trail=trail,
        shadow_dir=(float(np.cos(angle)), float(np.sin(angle))),
        shadow_depth=0.5 * d,
        softness=float(rng.uniform(0.02, 0.12)),
    )
