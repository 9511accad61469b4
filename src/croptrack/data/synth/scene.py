"""The two presets as scenes: background canvas, camera path, lighting, objects and occluders.

cotton: overhead along a cotton row (TexCot22-like). Dense look-alike bolls on the canopy plane,
foreground leaves nearer the camera that move faster (parallax) and flap in the wind, so bolls
are partly or fully hidden for tens of frames; integer-pixel camera path.

grapes: side view along a vine row (AgriSORT-Grapes-like). Bunches of one variety (purple or
green) hang at different depths below the cordon; the camera is yawed so the row recedes and
its distance to the row changes, so bunch sizes vary with depth, image position and time.

Both presets take any camera motion (`SynthConfig.camera`). With the robot and drone cameras
the cotton field has neighbouring rows (a drone drifting across the row sees the next one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from croptrack.data.synth.camera import (
    Camera,
    Lighting,
    Shot,
    camera_path,
    drone_path,
    lighting,
    robot_path,
)
from croptrack.data.synth.config import SynthConfig
from croptrack.data.synth.sprites import Sprite, cotton_boll, grape_bunch, grape_palette, leaf
from croptrack.data.synth.textures import cotton_canvas, jitter_colors, vineyard_canvas


@dataclass(frozen=True)
class Scene:
    """Everything a frame is rendered from. Sprites 0..n_objects-1 are objects, the rest leaves."""

    canvas: np.ndarray  # (Hc, Wc, 3) uint8 background plane
    origin: tuple[float, float]  # world coordinates of canvas pixel (0, 0)
    camera: Camera
    lighting: Lighting
    sprites: list[Sprite]
    n_objects: int
    pos: np.ndarray  # (n, 3) world x, y and depth (negative: nearer the camera)
    drawn_scale: np.ndarray  # (n,) image pixels per world unit each sprite was drawn at
    sway_amp: np.ndarray  # (n, 2) world units
    sway_freq: np.ndarray  # (n,) radians per frame
    sway_phase: np.ndarray  # (n, 2)
    sensor_noise: float  # std of per-frame pixel noise

    def positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image u, v and scale (T, n) of every sprite's anchor in every frame."""
        t = np.arange(len(self.camera.x), dtype=np.float64)[:, None]
        px = self.pos[:, 0] + self.sway_amp[:, 0] * np.sin(
            self.sway_freq * t + self.sway_phase[:, 0]
        )
        py = self.pos[:, 1] + self.sway_amp[:, 1] * np.sin(
            self.sway_freq * t + self.sway_phase[:, 1]
        )
        return self.camera.project(px, py, self.pos[:, 2])


def _canvas_box(camera: Camera, margin: float) -> tuple[tuple[float, float], tuple[int, int]]:
    """Canvas origin (world) and (height, width) covering the camera's whole footprint."""
    x0, y0, x1, y1 = camera.footprint(0.0)
    ox, oy = np.floor(x0 - margin), np.floor(y0 - margin)
    return (float(ox), float(oy)), (int(np.ceil(y1 + margin - oy)), int(np.ceil(x1 + margin - ox)))


def _jittered_grid(
    rng: np.random.Generator, box: tuple[float, float, float, float], n: int
) -> np.ndarray:
    """About n points in box, one per grid cell with jitter: even spacing without a visible grid."""
    x0, y0, x1, y1 = box
    cell = np.sqrt(max((x1 - x0) * (y1 - y0), 1e-9) / max(n, 1))
    nx, ny = max(1, round((x1 - x0) / cell)), max(1, round((y1 - y0) / cell))
    gx, gy = np.meshgrid(
        (np.arange(nx) + 0.5) * (x1 - x0) / nx, (np.arange(ny) + 0.5) * (y1 - y0) / ny
    )
    pts = np.column_stack([gx.ravel() + x0, gy.ravel() + y0])
    return pts + rng.uniform(-0.42, 0.42, pts.shape) * [(x1 - x0) / nx, (y1 - y0) / ny]


def _sway(
    rng: np.random.Generator, n: int, amp: np.ndarray, period: tuple[float, float], fps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wind sway: per-sprite amplitude (n, 2), angular frequency per frame and phases."""
    freq = 2 * np.pi / (rng.uniform(*period, n) * fps)
    return amp, freq, rng.uniform(0, 2 * np.pi, (n, 2))


class _Layer(NamedTuple):
    """Sprites at world positions, each swaying in the wind: a scene's objects or its leaves."""

    sprites: list[Sprite]
    pos: np.ndarray  # (n, 3) world x, y and depth
    scale: np.ndarray  # (n,) image pixels per world unit each sprite was drawn at
    sway: tuple[np.ndarray, np.ndarray, np.ndarray]  # amplitude (n, 2), frequency, phase (n, 2)


@dataclass(frozen=True)
class _LeafSpec:
    """A preset's occluding leaves (sizes in units of `SynthConfig.ref`)."""

    kind: str  # the leaf shape (`sprites.leaf`)
    base: tuple[float, float, float]  # BGR colour
    depth: tuple[float, float]  # relative to the camera distance (-0.35: a third nearer)
    radius: tuple[float, float]
    coverage: tuple[float, float]  # share of the frame: at difficulty 0, added at difficulty 1
    y_range: tuple[float, float] | None  # world y band, in units of 540 ref (None: the frame)
    oversample: float  # drawn this much larger than their centre scale
    flap: tuple[float, float]  # sway amplitude range, in leaf radii at difficulty 0.7
    period: tuple[float, float]  # sway period range, seconds


COTTON_LEAVES = _LeafSpec(
    kind="cotton",
    base=(50, 145, 85),
    depth=(-0.35, -0.12),
    radius=(24, 48),
    coverage=(0.04, 0.3),
    y_range=None,
    oversample=1.0,
    flap=(0.1, 0.6),
    period=(0.8, 2.5),
)
VINE_LEAVES = _LeafSpec(
    kind="vine",
    base=(45, 135, 85),
    depth=(-0.5, -0.25),
    radius=(35, 75),
    coverage=(0.05, 0.25),
    y_range=(-0.7, 0.35),
    oversample=1.25,
    flap=(0.05, 0.35),
    period=(1.0, 3.0),
)


def _scene(
    cfg: SynthConfig,
    canvas: np.ndarray,
    origin: tuple[float, float],
    camera: Camera,
    light_rng: np.random.Generator,
    objects: _Layer,
    leaves: _Layer,
    sensor_noise: float,
) -> Scene:
    """The Scene of a background, its camera, its objects and its leaves."""
    layers = (objects, leaves)
    return Scene(
        canvas=canvas,
        origin=origin,
        camera=camera,
        lighting=lighting(light_rng, cfg.n_base_frames, cfg.fps, cfg.difficulty),
        sprites=objects.sprites + leaves.sprites,
        n_objects=len(objects.sprites),
        pos=np.vstack([layer.pos for layer in layers]),
        drawn_scale=np.concatenate([layer.scale for layer in layers]),
        sway_amp=np.vstack([layer.sway[0] for layer in layers]),
        sway_freq=np.concatenate([layer.sway[1] for layer in layers]),
        sway_phase=np.vstack([layer.sway[2] for layer in layers]),
        sensor_noise=sensor_noise,
    )


def _leaves(rng: np.random.Generator, camera: Camera, cfg: SynthConfig, spec: _LeafSpec) -> _Layer:
    """`spec`'s leaves in front of `camera`, covering about their share of the frame, swaying.

    With the robot and drone cameras at most 32 distinct leaves are drawn and the rest are
    resized, re-tinted copies of them (`_leaf_sprites`).
    """
    ref, d = cfg.ref, cfg.difficulty
    radius = (spec.radius[0] * ref, spec.radius[1] * ref)
    d0 = float(camera.dist[0])
    x0, y0, x1, y1 = camera.footprint(spec.depth[1] * d0)
    if spec.y_range is not None:
        unit = 540 * ref
        y0, y1 = max(y0, spec.y_range[0] * unit), min(y1, spec.y_range[1] * unit)
    area = (x1 - x0) * (y1 - y0)
    coverage = spec.coverage[0] + spec.coverage[1] * d
    n = int(round(coverage * area / (0.8 * np.pi * np.mean(radius) ** 2)))
    r_world = rng.uniform(*radius, n)
    pts = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    dep = rng.uniform(*spec.depth, n) * d0
    scale = _centre_scale(camera, dep) * spec.oversample
    colors = jitter_colors(rng, spec.base, n, 0.08, (0.8, 1.15))
    dry = rng.random(n) < 0.1
    colors[dry] = jitter_colors(rng, (60, 150, 160), int(dry.sum()), 0.1, (0.8, 1.1))
    pool = None if cfg.camera == "row" else 32
    sprites = _leaf_sprites(rng, r_world * scale, colors, spec.kind, pool)
    amp = r_world[:, None] * rng.uniform(*spec.flap, (n, 2)) * (0.3 + d)
    return _Layer(
        sprites, np.column_stack([pts, dep]), scale, _sway(rng, n, amp, spec.period, cfg.fps)
    )


def _leaf_sprites(
    rng: np.random.Generator, size: np.ndarray, colors: np.ndarray, kind: str, pool: int | None
) -> list[Sprite]:
    """Leaves of image radii `size` and `colors`: each drawn, or with `pool`, only that many
    drawn and the rest resized, re-tinted copies of them. A long robot or drone path needs
    hundreds of leaves and drawing one costs up to 0.1 s; as occluders their coverage matters,
    not their individuality."""
    if pool is None or len(size) <= pool:
        return [leaf(rng, float(r), kind, c) for r, c in zip(size, colors, strict=True)]
    drawn = float(np.percentile(size, 75))  # mostly shrink copies (sharper than growing)
    templates = [leaf(rng, drawn, kind, colors[j]) for j in range(pool)]
    pick = np.concatenate([np.arange(pool), rng.integers(0, pool, len(size) - pool)])
    return [  # leaf i: template k at leaf i's size and colour (k = i for the first)
        templates[k].scaled(float(size[i] / drawn)).tinted(colors[i] / colors[k])
        for i, k in enumerate(pick)
    ]


def _centre_scale(camera: Camera, depth: np.ndarray) -> np.ndarray:
    """Image scale at the frame centre of points at `depth`, at the starting camera distance."""
    c = np.cos(camera.yaw)
    return camera.focal * c / (float(camera.dist[0]) + np.asarray(depth, np.float64))


def _camera(
    cfg: SynthConfig,
    rng: np.random.Generator,
    *,
    speed: float,
    box: float,
    overhead: bool,
    yaw: float = 0.0,
    zoom: float = 0.0,
    integer: bool = False,
) -> Camera:
    """The camera path of `cfg.camera` over all simulated frames.

    `speed` (world units per second) and `zoom` drive the row mode; `box`, a typical object
    box width at the frame centre, sets the robot and drone speeds in box widths per frame.
    """
    shot = Shot(cfg.width, cfg.height, cfg.n_base_frames, cfg.fps, cfg.difficulty, cfg.ref, yaw)
    if cfg.camera == "row":
        return camera_path(rng, shot, speed=speed, zoom=zoom, integer=integer)
    path = robot_path if cfg.camera == "robot" else drone_path
    return path(rng, shot, box=box, overhead=overhead)


def build_cotton(cfg: SynthConfig, rngs: list[np.random.Generator]) -> Scene:
    """Overhead cotton row scene (see module docstring)."""
    cam_rng, bg_rng, obj_rng, occ_rng, light_rng = rngs
    ref, d = cfg.ref, cfg.difficulty
    camera = _camera(cfg, cam_rng, speed=150 * ref, box=37 * ref, overhead=True, integer=True)
    origin, shape = _canvas_box(camera, 4)
    x0, fy0, x1, fy1 = camera.footprint(0.0)
    band = 0.42 * cfg.height
    if cfg.camera == "row":  # one row filling the canvas height (the original scene)
        rows, canopy = [0.0], None
        canvas = cotton_canvas(bg_rng, shape, origin, ref)
    else:  # rows ~1.3 frame heights apart: furrows between them, the next row in a wide view
        pitch, canopy = 1.3 * cfg.height, 0.46 * cfg.height
        k0, k1 = int(np.ceil((fy0 - canopy) / pitch)), int(np.floor((fy1 + canopy) / pitch))
        rows = [k * pitch for k in range(k0, k1 + 1)] or [0.0]
        canvas = cotton_canvas(bg_rng, shape, origin, ref, rows=rows, band=canopy)

    r_max = 26 * ref
    n = max(1, round(cfg.density * (x1 - x0 + 2 * r_max) / cfg.width))
    pts = np.vstack(
        [_jittered_grid(obj_rng, (x0 - r_max, yc - band, x1 + r_max, yc + band), n) for yc in rows]
    )
    radii = obj_rng.uniform(14, 26, len(pts)) * ref
    bolls = [cotton_boll(obj_rng, float(r)) for r in radii]
    flat = np.zeros(len(pts))  # on the canopy plane
    sway = _sway(obj_rng, len(pts), np.full((len(pts), 2), 1.0 * ref * d), (2, 4), cfg.fps)
    objects = _Layer(bolls, np.column_stack([pts, flat]), _centre_scale(camera, flat), sway)
    leaves = _leaves(occ_rng, camera, cfg, COTTON_LEAVES)
    return _scene(cfg, canvas, origin, camera, light_rng, objects, leaves, 2.5 + 2.5 * d)


def build_grapes(cfg: SynthConfig, rngs: list[np.random.Generator]) -> Scene:
    """Side-view vineyard scene (see module docstring)."""
    cam_rng, bg_rng, obj_rng, occ_rng, light_rng = rngs
    ref, d = cfg.ref, cfg.difficulty
    yaw = float(cam_rng.choice([-1.0, 1.0]) * cam_rng.uniform(0.1, 0.28))
    camera = _camera(
        cfg, cam_rng, speed=170 * ref, box=70 * ref, overhead=False, yaw=yaw, zoom=0.04 + 0.1 * d
    )
    origin, shape = _canvas_box(camera, 8)
    canvas = vineyard_canvas(bg_rng, shape, origin, ref)

    purple = bool(obj_rng.random() < 0.5)  # the row's variety
    unit = 540 * ref
    d0 = float(camera.dist[0])
    depth = (-0.18 * d0, 0.06 * d0)
    x0, _, x1, _ = camera.footprint(depth[1])
    frame_w = _frame_width(camera)
    h_max = 130 * ref
    n = max(1, round(cfg.density * (x1 - x0 + 2 * h_max) / frame_w))
    xs = np.sort(obj_rng.uniform(x0 - h_max, x1 + h_max, n))
    ys = obj_rng.uniform(-0.1, 0.28, n) * unit
    dep = obj_rng.uniform(*depth, n)
    heights = obj_rng.uniform(70, 130, n) * ref
    widths = heights * obj_rng.uniform(0.5, 0.75, n)
    scale = _centre_scale(camera, dep) * 1.25
    bunches = [
        grape_bunch(obj_rng, float(h * s), float(w * s), grape_palette(obj_rng, purple))
        for h, w, s in zip(heights, widths, scale, strict=True)
    ]
    amp = np.column_stack([obj_rng.uniform(1, 4, n), obj_rng.uniform(0, 1, n)]) * ref * (0.2 + d)
    pos = np.column_stack([xs, ys, dep])
    objects = _Layer(bunches, pos, scale, _sway(obj_rng, n, amp, (1.5, 3), cfg.fps))
    leaves = _leaves(occ_rng, camera, cfg, VINE_LEAVES)
    return _scene(cfg, canvas, origin, camera, light_rng, objects, leaves, 2.0 + 2.5 * d)


def _frame_width(camera: Camera) -> float:
    """World width one frame shows on the row plane (first frame)."""
    h = camera.homography(0, (0.0, 0.0))
    ends = h @ np.array([[0.0, camera.width], [camera.height / 2] * 2, [1.0, 1.0]])
    xs = ends[0] / ends[2]
    return float(abs(xs[1] - xs[0]))


BUILDERS = {"cotton": build_cotton, "grapes": build_grapes}
