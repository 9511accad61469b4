"""Camera path and illumination: what changes from frame to frame besides the objects.

Three camera motions (`CAMERA_MODES`), because trackers fail on the motion per frame:

- row (the default, `camera_path`): the camera moves along the row (world x) at a speed that
  accelerates and decelerates, with lateral jitter (world y) and, for side views, a varying
  distance to the row and a yaw that makes the row recede (objects grow or shrink as they cross
  the frame).
- robot (`robot_path`): a field robot driving along the row: starts from rest, accelerates,
  cruises, brakes to a stop, waits, starts again; the body pitches when it accelerates or brakes,
  and the camera vibrates more the faster it drives.
- drone (`drone_path`): free flight over (or beside) the row: translation in both axes with
  speed changes, heading turns (in-plane rotation seen from above), altitude change (zoom seen
  from above), and wind shake of a few pixels per frame.

Points are projected with a pinhole model; the background plane is warped by the matching
homography, which is also the true camera motion a tracker's compensation should recover.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from croptrack.names import CAMERA_MODES as CAMERA_MODES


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
    """Pinhole camera moving along the row plane (world z = 0); arrays are per frame.

    `rot` (robot and drone paths) is a per-frame rotation of the camera about its own centre,
    applied after `yaw` in camera coordinates (x right, y down, z forward). None keeps the
    original arithmetic exactly, so row-mode sequences stay byte-identical.
    """

    width: int
    height: int
    focal: float  # pixels
    yaw: float  # radians; 0 looks straight at the row
    x: np.ndarray  # (T,) position along the row
    y: np.ndarray  # (T,) lateral / vertical offset
    dist: np.ndarray  # (T,) distance to the row plane
    rot: np.ndarray | None = None  # (T, 3, 3) extra rotation per frame, or None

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
        xc = rx * c - dd * s
        if self.rot is not None:
            r = self.rot[:, :, :, None]  # (T, 3, 3, 1) against (T, N) coordinates
            yc = np.broadcast_to(ry, zc.shape)
            xc, ry, zc = (r[:, k, 0] * xc + r[:, k, 1] * yc + r[:, k, 2] * zc for k in range(3))
        zs = np.where(zc > 1e-6, zc, np.inf)
        u = self.width / 2 + self.focal * xc / zs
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
        if self.rot is None:
            return shift @ plane
        # image = K R M p, so frame -> plane is (K M)^-1 (the matrix above) times K R^T K^-1
        k = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
        k_inv = np.array([[1 / f, 0.0, -cx / f], [0.0, 1 / f, -cy / f], [0.0, 0.0, 1.0]])
        return shift @ plane @ k @ self.rot[t].T @ k_inv

    def homographies(self, depth: float = 0.0) -> np.ndarray:
        """(T, 3, 3) frame pixels -> world plane coordinates at `depth`, every frame."""
        return np.stack([self.homography(t, (0.0, 0.0), depth) for t in range(len(self.x))])

    def motion(self, frames: np.ndarray, depth: float = 0.0) -> np.ndarray:
        """(K, 3, 3) true camera motion: pixels of frames[k-1] -> pixels of frames[k] (h33 = 1).

        Exact for points on the plane at `depth` (the background canvas at 0); entry 0 is the
        identity. For frames 0, K, 2K, ... it is the composition over the skipped frames.
        """
        g = self.homographies(depth)[np.asarray(frames, int)]
        out = np.tile(np.eye(3), (len(g), 1, 1))
        if len(g) > 1:
            m = np.linalg.solve(g[1:], g[:-1])  # inv(G_b) @ G_a: a -> plane -> b
            out[1:] = m / m[:, 2:3, 2:3]
        return out

    def image_angles(self) -> np.ndarray:
        """(T,) radians: image direction of the world x axis at the frame centre.

        Sprites are rotated by it so that objects turn with the view (a drone's heading); it is
        exactly 0 for cameras without `rot`.
        """
        n = len(self.x)
        if self.rot is None:
            return np.zeros(n)
        g = self.homographies()
        centre = np.array([self.width / 2, self.height / 2, 1.0])
        p = g @ centre
        p = p / p[:, 2:3] + np.array([1.0, 0.0, 0.0])  # one world unit along x
        q = np.linalg.solve(g, p[:, :, None])[:, :, 0]
        q = q[:, :2] / q[:, 2:3] - centre[:2]
        return np.arctan2(q[:, 1], q[:, 0])

    def centre_flow(self) -> np.ndarray:
        """(T, 2) image motion of the frame centre since the previous frame (row 0: zero)."""
        m = self.motion(np.arange(len(self.x)))
        centre = np.array([self.width / 2, self.height / 2, 1.0])
        p = m @ centre
        return p[:, :2] / p[:, 2:3] - centre[:2]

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
            self.rot is None
            and self.yaw == 0.0
            and bool(np.all(self.dist == self.focal))
            and bool(np.all(self.x == np.round(self.x)))
            and bool(np.all(self.y == np.round(self.y)))
        )


@dataclass(frozen=True)
class Shot:
    """What every camera path is drawn for: the frame size, the frames simulated at `fps`, the
    difficulty (0..1), `ref` (the image's linear size against 960x540) and the yaw."""

    width: int
    height: int
    n_frames: int
    fps: float
    difficulty: float
    ref: float
    yaw: float = 0.0

    @property
    def focal(self) -> float:
        """Focal length in pixels: at `distance`, a world unit on the row is a pixel at the
        frame centre, whatever the yaw."""
        return 1000.0 * self.ref / np.cos(self.yaw)

    @property
    def distance(self) -> float:
        """The camera's resting distance to the row plane (each path varies it)."""
        return self.focal * np.cos(self.yaw)

    def camera(
        self, x: np.ndarray, y: np.ndarray, dist: np.ndarray, rot: np.ndarray | None = None
    ) -> Camera:
        """The Camera of a path: positions `x`, `y`, distances `dist`, rotations `rot`."""
        return Camera(self.width, self.height, float(self.focal), float(self.yaw), x, y, dist, rot)


def camera_path(
    rng: np.random.Generator,
    shot: Shot,
    *,
    speed: float,
    zoom: float = 0.0,
    integer: bool = False,
) -> Camera:
    """A camera moving at `speed` world units per second on average, changing speed with difficulty.

    Speed changes are smooth between random levels every ~1.5 s (down to 20 % or up to 190 % at
    difficulty 1). Lateral jitter is a slow sway plus per-frame shake; `zoom` is the relative
    change of distance to the row. `integer` rounds positions (pure crops of the canvas).
    """
    n_frames, fps, ref, d = shot.n_frames, shot.fps, shot.ref, shot.difficulty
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
    dist = shot.distance * (1 + zoom * smooth_profile(rng, n_frames, 2.5 * fps, -1, 1))
    if integer:
        x, y = np.round(x), np.round(y)
    return shot.camera(x, y, dist)


def rotations(pan: np.ndarray, tilt: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(T, 3, 3) camera rotations Rz(roll) Rx(tilt) Ry(pan) from (T,) angles in radians.

    pan turns about the image's vertical axis, tilt about its horizontal axis, roll about the
    optical axis (seen from above, a vehicle's heading is the camera's roll).
    """
    n = len(pan)
    out = np.zeros((3, n, 3, 3))
    for k, (axis, a) in enumerate(((1, pan), (0, tilt), (2, roll))):
        c, s = np.cos(a), np.sin(a)
        i, j = [m for m in range(3) if m != axis]
        r = out[k]
        r[:, axis, axis] = 1.0
        r[:, i, i], r[:, j, j] = c, c
        sign = -1.0 if axis == 1 else 1.0  # Ry has +s above the diagonal, Rx and Rz below
        r[:, j, i], r[:, i, j] = sign * s, -sign * s
    return out[2] @ out[1] @ out[0]


def _ease(t: np.ndarray, knot_t: np.ndarray, knot_v: np.ndarray) -> np.ndarray:
    """Values at times t between (time, value) knots, smoothstep-eased: no jerk spikes."""
    i = np.clip(np.searchsorted(knot_t, t, side="right") - 1, 0, len(knot_t) - 2)
    w = np.clip((t - knot_t[i]) / np.maximum(knot_t[i + 1] - knot_t[i], 1e-9), 0, 1)
    w = w * w * (3 - 2 * w)
    return knot_v[i] * (1 - w) + knot_v[i + 1] * w


def _shake(rng: np.random.Generator, n: int, sigma: float, fps: float) -> np.ndarray:
    """(n,) vibration with std `sigma`: white noise smoothed over ~0.1 s (a few frames)."""
    k = np.hanning(max(1, round(0.1 * fps)) + 2)[1:-1]
    k = k / np.sqrt((k * k).sum())
    return np.convolve(rng.normal(0, sigma, n + len(k) - 1), k, "valid")


def robot_path(
    rng: np.random.Generator, shot: Shot, *, box: float, overhead: bool = True
) -> Camera:
    """A robot driving along the row: rest, accelerate, cruise, brake, stop, start again.

    Cruise speed is 6-9 (up to 12 at difficulty 1) object widths `box` per second, i.e. about
    0.2-0.4 box widths per frame at 30 fps, like a robot at 0.5-1 m/s near the canopy. Ramps
    take 0.6-2 s (shorter with difficulty), cruises 2-5 s, stops 0.5-2 s. The body pitches
    with acceleration (about 0.3 degrees at full braking) and vibrates in proportion to speed:
    small shake, as from a sprung chassis on a field track.
    """
    n_frames, fps, ref, d = shot.n_frames, shot.fps, shot.ref, shot.difficulty
    t = np.arange(n_frames) / fps
    knot_t, knot_v = [0.0, rng.uniform(0.0, 0.3)], [0.0, 0.0]
    while knot_t[-1] <= t[-1]:
        cruise = box * rng.uniform(6.0, 9.0 + 3.0 * d)
        for dur, v in (
            (rng.uniform(0.8, 2.0) * (1 - 0.4 * d), cruise),
            (rng.uniform(2.0, 5.0), cruise),
            (rng.uniform(0.6, 1.5) * (1 - 0.4 * d), 0.0),
            (rng.uniform(0.5, 2.0), 0.0),
        ):
            knot_t.append(knot_t[-1] + dur)
            knot_v.append(v)
    speed = _ease(t, np.array(knot_t), np.array(knot_v))
    speed *= 1 + 0.04 * smooth_profile(rng, n_frames, 0.8 * fps, -1, 1)  # throttle wobble
    direction = rng.choice([-1.0, 1.0])
    x = direction * np.concatenate([[0.0], np.cumsum(speed[:-1] / fps)])
    accel = np.gradient(speed) * fps if n_frames > 1 else np.zeros(1)
    activity = 0.15 + 0.85 * speed / max(float(speed.max()), 1e-9)  # vibration grows with speed
    y = (2 + 4 * d) * ref * smooth_profile(rng, n_frames, 4 * fps, -1, 1)  # steering
    y = y + activity * _shake(rng, n_frames, (0.3 + 0.5 * d) * ref, fps)
    x = x + activity * _shake(rng, n_frames, 0.2 * ref, fps)
    slow = (0.01 if overhead else 0.02) * smooth_profile(rng, n_frames, 3 * fps, -1, 1)
    bumps = activity * _shake(rng, n_frames, 0.002 * (0.5 + d), fps)
    dist = shot.distance * (1 + slow + bumps)
    lurch = -direction * 0.005 * accel / (5 * box)  # body pitch (rad), nose down on braking
    heading = np.radians(0.5 + d) * smooth_profile(rng, n_frames, 3 * fps, -1, 1)
    jitter = [activity * _shake(rng, n_frames, np.radians(0.04 + 0.08 * d), fps) for _ in "ptr"]
    if overhead:  # pitch of the body turns a down-looking camera about the image vertical
        pan, tilt, roll = lurch + jitter[0], jitter[1], heading + jitter[2]
    else:  # a sideways camera: body pitch is roll, heading is pan
        pan, tilt, roll = heading + jitter[0], jitter[1], lurch + jitter[2]
    return shot.camera(x, y, dist, rotations(pan, tilt, roll))


def drone_path(
    rng: np.random.Generator, shot: Shot, *, box: float, overhead: bool = True
) -> Camera:
    """A drone flying along the row: 2-D translation, turns, altitude change and wind shake.

    Ground speed is 8-11 (up to 14) box widths per second, varying 0.6-1.3x every ~2 s, plus a
    drift across the row of up to a quarter frame height (overhead) or an altitude change of an
    eighth (side view): 0.2-0.5 box widths per frame at 30 fps. Overhead, the heading turns by
    up to 8-20 degrees (in-plane rotation) and the altitude changes by -18 % .. +28 % (zoom);
    from the side the heading pans by a few degrees and the distance to the row changes by
    +-10 %. Wind shakes the camera by 0.1-0.25 degrees per frame (2-4 px at 960x540).
    """
    n_frames, fps, ref, d = shot.n_frames, shot.fps, shot.ref, shot.difficulty
    direction = rng.choice([-1.0, 1.0])
    cruise = box * rng.uniform(8.0, 11.0 + 3.0 * d)
    factor = smooth_profile(rng, n_frames, 2 * fps, 0.6, 1.3)
    x = direction * np.concatenate([[0.0], np.cumsum(cruise * factor[:-1] / fps)])
    drift = (
        (0.22 if overhead else 0.12) * shot.height * smooth_profile(rng, n_frames, 3.5 * fps, -1, 1)
    )
    shake = (0.1 + 0.15 * d) * (1 + 0.5 * smooth_profile(rng, n_frames, 1.5 * fps, -1, 1))  # gusts
    y = drift + _shake(rng, n_frames, 0.5 * ref, fps)
    x = x + _shake(rng, n_frames, 0.5 * ref, fps)
    low, high = (-0.2, 0.25) if overhead else (-0.1, 0.1)
    dist = shot.distance * np.exp(smooth_profile(rng, n_frames, 4 * fps, low, high))
    turn = np.radians(rng.uniform(8, 20) if overhead else rng.uniform(2, 4))
    heading = turn * smooth_profile(rng, n_frames, 4 * fps, -1, 1)
    jitter = [shake * _shake(rng, n_frames, np.radians(1.0), fps) for _ in "ptr"]
    if overhead:
        pan, tilt, roll = jitter[0], jitter[1], heading + jitter[2]
    else:
        sway = np.radians(1.0) * smooth_profile(rng, n_frames, 2.5 * fps, -1, 1)
        pan, tilt, roll = heading + jitter[0], jitter[1], sway + jitter[2]
    return shot.camera(x, y, dist, rotations(pan, tilt, roll))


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
        import cv2  # here, not at import: `croptrack synth --help` reads CAMERA_MODES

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
