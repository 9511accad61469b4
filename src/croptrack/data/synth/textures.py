"""Procedural textures: value noise, leaf outlines and the two presets' background canvases.

A canvas is drawn once per sequence in world units (the row plane, one unit = one pixel at the
image centre), large enough for the whole camera path, and cropped or warped per frame.
"""

from __future__ import annotations

import cv2
import numpy as np

Color = tuple[float, float, float]  # BGR


def value_noise(
    rng: np.random.Generator, shape: tuple[int, int], cell: float, octaves: int = 3
) -> np.ndarray:
    """Smooth noise in [0, 1] of `shape` with features about `cell` pixels wide (fractal sum)."""
    h, w = shape
    out = np.zeros((h, w), np.float32)
    total = 0.0
    for k in range(octaves):
        c = max(cell / 2**k, 1.0)
        grid = rng.random((int(h / c) + 3, int(w / c) + 3)).astype(np.float32)
        size = (int(grid.shape[1] * c), int(grid.shape[0] * c))
        big = cv2.resize(grid, size, interpolation=cv2.INTER_CUBIC)
        out += big[:h, :w] * 0.5**k
        total += 0.5**k
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def leaf_outlines(
    rng: np.random.Generator,
    centres: np.ndarray,
    sizes: np.ndarray,
    kind: str,
    n_points: int = 56,
) -> np.ndarray:
    """(N, n_points, 2) float polygons of leaves centred at `centres` with radius `sizes`.

    `kind` "cotton": palmate 3 or 5 lobes with a stem notch; "vine": 5 serrated lobes with a
    deeper notch. Shapes are vectorised over all leaves.
    """
    n = len(centres)
    theta = np.linspace(0, 2 * np.pi, n_points, endpoint=False)[None, :]
    rot = rng.uniform(0, 2 * np.pi, (n, 1))
    if kind == "cotton":
        lobes = rng.choice([3, 5], n)[:, None]
        r = 0.58 + 0.42 * np.abs(np.cos(lobes * theta / 2)) ** 1.1
        r = r * (1 - 0.3 * np.exp(-(((theta - np.pi) / 0.22) ** 2)))
    else:
        r = 0.66 + 0.34 * np.abs(np.cos(5 * theta / 2)) ** 0.8
        r = (
            r
            * (1 + 0.05 * np.sin(34 * theta))
            * (1 - 0.4 * np.exp(-(((theta - np.pi) / 0.3) ** 2)))
        )
    x = r * np.cos(theta)
    y = r * np.sin(theta) * rng.uniform(0.85, 1.1, (n, 1))
    s = sizes[:, None]
    px = centres[:, :1] + s * (x * np.cos(rot) - y * np.sin(rot))
    py = centres[:, 1:2] + s * (x * np.sin(rot) + y * np.cos(rot))
    return np.stack([px, py], axis=-1)


def leaf_veins(centres: np.ndarray, polys: np.ndarray, n_veins: int = 5) -> np.ndarray:
    """(N, n_veins, 2, 2) segments from each leaf centre to its outermost outline points."""
    d = np.linalg.norm(polys - centres[:, None, :], axis=-1)
    k = polys.shape[1]
    step = k // n_veins
    # the farthest point in each of n_veins angular sectors is a lobe tip
    sector = d[:, : step * n_veins].reshape(len(d), n_veins, step)
    tip = np.argmax(sector, axis=-1) + np.arange(n_veins) * step
    tips = np.take_along_axis(polys, tip[..., None], axis=1)
    base = np.broadcast_to(centres[:, None, :], tips.shape)
    return np.stack([base, tips], axis=2)


def draw_leaves(
    img: np.ndarray,
    rng: np.random.Generator,
    centres: np.ndarray,
    sizes: np.ndarray,
    colors: np.ndarray,
    kind: str,
    shadow: float = 0.35,
    vein_gain: float = 1.12,
) -> None:
    """Draw leaves onto `img` in order, each with a drop shadow, an outline and light veins."""
    polys = leaf_outlines(rng, centres, sizes, kind)
    veins = leaf_veins(centres, polys)
    offset = np.array([0.18, 0.25]) * sizes[:, None]
    shadow_polys = np.round(polys + offset[:, None, :]).astype(np.int32)
    polys_i = np.round(polys).astype(np.int32)
    veins_i = np.round(veins).astype(np.int32)
    widths = np.maximum(1, np.round(sizes / 45)).astype(int)
    for i in range(len(centres)):
        col = colors[i]
        cv2.fillPoly(img, [shadow_polys[i]], tuple(float(c) * shadow for c in col))
        cv2.fillPoly(img, [polys_i[i]], tuple(float(c) for c in col))
        cv2.polylines(img, [polys_i[i]], True, tuple(float(c) * 0.7 for c in col), 1, cv2.LINE_AA)
        vein = tuple(min(255.0, float(c) * vein_gain) for c in col)
        cv2.polylines(img, list(veins_i[i]), False, vein, int(widths[i]), cv2.LINE_AA)


def jitter_colors(
    rng: np.random.Generator, base: Color, n: int, spread: float, bright: tuple[float, float]
) -> np.ndarray:
    """(n, 3) colours around `base`: per-channel relative spread and an overall brightness."""
    b = np.asarray(base, np.float64)[None, :]
    c = b * (1 + rng.normal(0, spread, (n, 3))) * rng.uniform(*bright, (n, 1))
    return np.clip(c, 0, 255)


def scatter(rng: np.random.Generator, box: tuple[float, float, float, float], n: int) -> np.ndarray:
    """(n, 2) uniform points in box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box
    return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])


def finish(img: np.ndarray, rng: np.random.Generator, grain: float, cell: float) -> np.ndarray:
    """Mottling (low-frequency brightness), fine grain and a slight blur: printed-texture look."""
    h, w = img.shape[:2]
    mottle = 0.82 + 0.36 * value_noise(rng, (h, w), cell, octaves=3)
    out = img.astype(np.float32) * mottle[..., None]
    out += rng.normal(0, grain, (h, w, 1)).astype(np.float32)
    out = cv2.GaussianBlur(out, (3, 3), 0.8)
    return np.clip(out, 0, 255).astype(np.uint8)


def cotton_canvas(
    rng: np.random.Generator,
    shape: tuple[int, int],
    origin: tuple[float, float],
    ref: float,
    *,
    rows: list[float] | None = None,
    band: float | None = None,
) -> np.ndarray:
    """Overhead cotton rows: soil furrows between them, layered palmate leaves, dry leaves, stems.

    `rows` are the rows' centre lines (world y; default one row at y = 0) and `band` the
    canopy half-width (default 0.46 of the canvas height, about +-0.45 of a frame height for a
    camera that follows the row).
    """
    h, w = shape
    oy = origin[1]
    tone = 0.75 + 0.5 * value_noise(rng, shape, 40 * ref)
    img = tone[..., None] * np.array([62, 92, 122], np.float32)
    img = np.clip(img, 0, 255).astype(np.uint8)
    n_clods = int(h * w / (260 * ref * ref))
    clods = scatter(rng, (0, 0, w, h), n_clods).astype(np.int32)
    radii = rng.uniform(1, 4 * ref + 1, n_clods).astype(int)
    tones = rng.uniform(0.6, 1.35, n_clods)
    for (x, y), r, t in zip(clods, radii, tones, strict=True):
        cv2.circle(img, (int(x), int(y)), int(r), (62 * t, 92 * t, 122 * t), -1)
    if band is None:
        band = 0.46 * h  # canopy half-width: the row fills the frame, soil shows at its edges
    centres = [-oy] if rows is None else [r - oy for r in rows]
    leaf = 34 * ref
    area = w * 2 * band
    layers = ((0.55, 1.4), (0.8, 1.0), (1.05, 0.7))  # (brightness, count factor)
    for (bright, count), centre_row in ((lay, c) for lay in layers for c in centres):
        n = int(area / (leaf * leaf) * count)
        pts = scatter(rng, (0, centre_row - band, w, centre_row + band), n)
        # leaves thin out towards the furrows
        edge = np.abs(pts[:, 1] - centre_row) / band
        pts = pts[rng.random(n) > edge**3]
        sizes = rng.uniform(0.6, 1.4, len(pts)) * leaf
        colors = jitter_colors(rng, (55, 150, 90), len(pts), 0.08, (bright * 0.85, bright * 1.1))
        dry = rng.random(len(pts)) < 0.12
        colors[dry] = jitter_colors(rng, (50, 120, 150), int(dry.sum()), 0.12, (0.6, 1.0))
        stems = scatter(rng, (0, centre_row - band, w, centre_row + band), len(pts) // 8)
        ends = stems + rng.normal(0, 25 * ref, stems.shape)
        for a, b in zip(stems.astype(int), ends.astype(int), strict=True):
            cv2.line(img, tuple(a), tuple(b), (40, 60, 95), max(1, round(2 * ref)), cv2.LINE_AA)
        draw_leaves(img, rng, pts, sizes, colors, "cotton")
    return finish(img, rng, grain=5.0, cell=60 * ref)


def vineyard_canvas(
    rng: np.random.Generator, shape: tuple[int, int], origin: tuple[float, float], ref: float
) -> np.ndarray:
    """Side view of a vine row: sky gaps, canopy, cordon, wires, trunks, shaded fruit zone, ground.

    World y = 0 is the camera's nominal centre line; the fruit zone is about y in [-0.1, 0.35]
    frame heights, the cordon at -0.2, the ground below +0.4.
    """
    h, w = shape
    oy = origin[1]
    rows = np.arange(h, dtype=np.float32)[:, None] + oy  # world y of each canvas row
    unit = 540 * ref
    # vertical gradient: pale sky, dark canopy interior, brown ground
    t = np.clip((rows + 0.6 * unit) / (0.5 * unit), 0, 1)
    sky = np.array([225, 205, 180], np.float32)
    interior = np.array([45, 80, 55], np.float32)
    ground = np.array([55, 88, 110], np.float32)
    g = np.clip((rows - 0.38 * unit) / (0.1 * unit), 0, 1)
    col = sky * (1 - t[..., None]) + interior * t[..., None]
    col = col * (1 - g[..., None]) + ground * g[..., None]
    img = np.repeat(col, w, axis=1).astype(np.float32)
    depth = 0.6 + 0.8 * value_noise(rng, shape, 50 * ref)
    img = np.clip(img * depth[..., None], 0, 255).astype(np.uint8)

    def y_canvas(y_world: float) -> float:
        return y_world - oy

    # distant foliage of the next row, blurred
    far = img.copy()
    n_far = int(w * 0.7 * unit / (40 * ref) ** 2)
    pts = scatter(rng, (0, y_canvas(-0.55 * unit), w, y_canvas(0.4 * unit)), n_far)
    draw_leaves(
        far,
        rng,
        pts,
        rng.uniform(20, 45, len(pts)) * ref,
        jitter_colors(rng, (45, 85, 55), len(pts), 0.1, (0.5, 0.9)),
        "vine",
        vein_gain=1.05,
    )
    img = cv2.GaussianBlur(far, (0, 0), 3.0 * ref + 0.5)
    # grass strokes on the ground
    n_grass = int(w * 0.15 * unit / (6 * ref) ** 2)
    base = scatter(rng, (0, y_canvas(0.38 * unit), w, y_canvas(0.75 * unit)), n_grass)
    tips = base + np.column_stack(
        [rng.normal(0, 4 * ref, n_grass), -rng.uniform(6, 20, n_grass) * ref]
    )
    grass = jitter_colors(rng, (50, 120, 95), n_grass, 0.15, (0.6, 1.1))
    for a, b, c in zip(base.astype(int), tips.astype(int), grass, strict=True):
        cv2.line(img, tuple(a), tuple(b), tuple(float(v) for v in c), 1, cv2.LINE_AA)
    # trunks from the cordon to the ground
    x = rng.uniform(0, 300 * ref)
    while x < w:
        tw = rng.uniform(10, 20) * ref
        ys = np.linspace(y_canvas(-0.2 * unit), y_canvas(0.5 * unit), 12)
        xs = x + np.cumsum(rng.normal(0, 2 * ref, 12))
        left = np.column_stack([xs - tw / 2, ys])
        right = np.column_stack([xs + tw / 2, ys])[::-1]
        poly = np.round(np.vstack([left, right])).astype(np.int32)
        cv2.fillPoly(img, [poly], (38, 58, 82))
        cv2.polylines(img, [poly], True, (25, 38, 55), max(1, round(2 * ref)), cv2.LINE_AA)
        x += rng.uniform(380, 650) * ref
    # wires and the cordon
    xs = np.arange(0, w + 20, 20, dtype=np.float64)
    for wy in (-0.32, 0.05, 0.2):
        pts = np.column_stack([xs, np.full_like(xs, y_canvas(wy * unit))]).astype(np.int32)
        cv2.polylines(img, [pts], False, (150, 150, 150), 1, cv2.LINE_AA)
    wave = y_canvas(-0.2 * unit) + 6 * ref * np.sin(xs / (90 * ref) + rng.uniform(0, 6))
    cordon = np.column_stack([xs, wave]).astype(np.int32)
    cv2.polylines(img, [cordon], False, (35, 60, 90), max(2, round(9 * ref)), cv2.LINE_AA)
    # the row's own canopy: dense above the cordon, sparse and dark in the fruit zone
    for y0, y1, dens, bright in (
        (-0.6, -0.18, 1.3, (0.55, 0.85)),
        (-0.2, 0.32, 0.35, (0.35, 0.6)),
        (-0.6, -0.25, 0.9, (0.8, 1.1)),
    ):
        area = w * (y1 - y0) * unit
        n = int(area / (45 * ref) ** 2 * dens)
        pts = scatter(rng, (0, y_canvas(y0 * unit), w, y_canvas(y1 * unit)), n)
        colors = jitter_colors(rng, (50, 130, 80), n, 0.08, bright)
        draw_leaves(img, rng, pts, rng.uniform(25, 55, n) * ref, colors, "vine")
    return finish(img, rng, grain=4.0, cell=70 * ref)
