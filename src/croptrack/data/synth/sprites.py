"""Object and occluder sprites: colour, coverage and body mask, drawn once and pasted per frame.

Every sprite is drawn at twice its size and reduced (anti-aliasing). Its alpha covers the
object and its soft drop shadow; its body mask is the object alone and is what ground-truth
boxes and visibility are computed from. Each object gets its own random shape, size and
colour, so that appearance carries a weak identity signal, as in the real fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from croptrack.data.synth.textures import leaf_outlines, leaf_veins, value_noise

_SS = 2  # supersampling factor


@dataclass(frozen=True)
class Sprite:
    """A pre-rendered sprite; `anchor` is the object's reference point in sprite pixels (x, y)."""

    premult: np.ndarray  # (h, w, 3) float32 colour * alpha
    alpha: np.ndarray  # (h, w, 1) float32 coverage, shadow included
    body: np.ndarray  # (h, w) bool object pixels
    anchor: tuple[float, float]
    box: tuple[int, int, int, int] = field(init=False)  # body bbox x0, y0, x1, y1 (exclusive)
    area: int = field(init=False)  # body pixel count

    def __post_init__(self) -> None:
        cols = np.flatnonzero(self.body.any(axis=0))
        rows = np.flatnonzero(self.body.any(axis=1))
        box = (
            (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
            if len(cols)
            else (0, 0, 0, 0)
        )
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "area", int(self.body.sum()))

    @property
    def shape(self) -> tuple[int, int]:
        return self.alpha.shape[0], self.alpha.shape[1]

    def scaled(self, factor: float) -> Sprite:
        """This sprite resized by `factor` (area filter when shrinking, linear when growing)."""
        h, w = self.shape
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        interp = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
        rgba = np.concatenate([self.premult, self.alpha], axis=2)
        rgba = cv2.resize(rgba, size, interpolation=interp)
        body = cv2.resize(self.body.astype(np.float32), size, interpolation=interp) > 0.5
        fx, fy = size[0] / w, size[1] / h
        return Sprite(
            np.ascontiguousarray(rgba[..., :3]),
            np.ascontiguousarray(rgba[..., 3:]),
            body,
            (self.anchor[0] * fx, self.anchor[1] * fy),
        )


def _finish(
    color: np.ndarray, cover: np.ndarray, body: np.ndarray, shadow: np.ndarray
) -> Sprite:
    """Supersampled layers -> Sprite. cover/body/shadow in [0, 1] at supersampled size."""
    alpha = np.maximum(cover, shadow * 0.5)
    premult = color * cover[..., None]  # the shadow adds coverage but no colour: it darkens
    h, w = alpha.shape
    size = (w // _SS, h // _SS)
    premult = cv2.resize(premult, size, interpolation=cv2.INTER_AREA)
    alpha = cv2.resize(alpha, size, interpolation=cv2.INTER_AREA)[..., None]
    body_small = cv2.resize(body.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.5
    return Sprite(premult.astype(np.float32), alpha.astype(np.float32), body_small,
                  (size[0] / 2, size[1] / 2))


def _canvas(radius: float, pad: float) -> tuple[int, float]:
    """Supersampled square side (even multiple of _SS) holding a radius-`radius` object."""
    side = int(np.ceil(2 * (radius + pad) * _SS / 2)) * 2
    return side, side / 2


def _shadow(shape: tuple[int, int], mask: np.ndarray, offset: tuple[float, float],
            blur: float) -> np.ndarray:
    """A soft drop shadow: `mask` shifted by `offset` (supersampled pixels) and blurred."""
    m = np.float32([[1, 0, offset[0]], [0, 1, offset[1]]])
    moved = cv2.warpAffine(mask.astype(np.float32), m, (shape[1], shape[0]))
    return cv2.GaussianBlur(moved, (0, 0), max(blur, 0.5))


def cotton_boll(rng: np.random.Generator, radius: float) -> Sprite:
    """An open cotton boll: 3-5 shaded white lobes with creases, dry brown bracts, a shadow."""
    r = radius * _SS
    side, c = _canvas(radius, radius * 0.6 + 2)
    shape = (side, side)
    color = np.zeros((side, side, 3), np.float32)
    cover = np.zeros(shape, np.float32)
    lobes = np.zeros(shape, np.float32)
    n_lobes = int(rng.integers(3, 6))
    start = rng.uniform(0, 2 * np.pi)
    angles = start + np.arange(n_lobes) * 2 * np.pi / n_lobes + rng.normal(0, 0.25, n_lobes)
    bright = rng.uniform(0.72, 1.0)
    tint = np.array([rng.uniform(0.86, 1.0), rng.uniform(0.93, 1.0), 1.0], np.float32)
    white = 245 * bright * tint
    # bracts behind the lobes, poking out between them
    if rng.random() < 0.75:
        bract = np.array([35, 60, 90], np.float32) * rng.uniform(0.7, 1.3)
        for a in angles + np.pi / n_lobes:
            tip = (c + 1.25 * r * np.cos(a), c + 1.25 * r * np.sin(a))
            side_a = (c + 0.5 * r * np.cos(a - 0.45), c + 0.5 * r * np.sin(a - 0.45))
            side_b = (c + 0.5 * r * np.cos(a + 0.45), c + 0.5 * r * np.sin(a + 0.45))
            tri = np.round(np.array([side_a, tip, side_b])).astype(np.int32)
            cv2.fillPoly(color, [tri], tuple(float(v) for v in bract), cv2.LINE_AA)
            cv2.fillPoly(cover, [tri], 1.0, cv2.LINE_AA)
    light = np.array([-0.35, -0.45])  # light from the top left
    elongation = rng.uniform(0.9, 1.25)
    for a in angles:
        centre = np.array([c + 0.42 * r * np.cos(a), c + 0.42 * r * np.sin(a) / elongation])
        axes = (0.58 * r * rng.uniform(0.85, 1.15), 0.5 * r * rng.uniform(0.85, 1.15))
        deg = float(np.degrees(a))
        ctr = tuple(int(v) for v in np.round(centre))
        ax = tuple(int(v) for v in np.round(axes))
        cv2.ellipse(color, ctr, ax, deg, 0, 360, tuple(float(v) for v in white * 0.7), -1,
                    cv2.LINE_AA)
        inner = np.round(centre + light * axes[1] * 0.35).astype(int)
        ax_in = tuple(int(v) for v in np.round(np.array(axes) * 0.68))
        cv2.ellipse(color, tuple(int(v) for v in inner), ax_in, deg, 0, 360,
                    tuple(float(v) for v in white), -1, cv2.LINE_AA)
        cv2.ellipse(lobes, ctr, ax, deg, 0, 360, 1.0, -1, cv2.LINE_AA)
    color = cv2.GaussianBlur(color, (0, 0), 0.12 * r)
    for a in angles + np.pi / n_lobes:  # creases between lobes
        end = (int(c + 0.7 * r * np.cos(a)), int(c + 0.7 * r * np.sin(a)))
        cv2.line(color, (int(c), int(c)), end, tuple(float(v) for v in white * 0.55),
                 max(1, int(0.07 * r)), cv2.LINE_AA)
    fibre = 0.9 + 0.2 * value_noise(rng, shape, max(2.0, 0.15 * r), octaves=2)
    color = color * fibre[..., None]
    cover = np.maximum(cover, lobes)
    shadow = _shadow(shape, cover, (0.3 * r, 0.38 * r), 0.25 * r)
    return _finish(color, cover, lobes > 0.5, shadow)


def grape_bunch(
    rng: np.random.Generator, height: float, width: float, palette: np.ndarray
) -> Sprite:
    """A grape bunch: many small shaded berries filling a cone with shoulders, and a stem.

    `palette` (3, 3) holds dark, base and light BGR colours of the variety.
    """
    hh, ww = height * _SS, width * _SS
    pad = 0.12 * hh
    side_h = int(np.ceil((hh + 2 * pad + 0.15 * hh) / 2)) * 2
    side_w = int(np.ceil((ww + 2 * pad) / 2)) * 2
    shape = (side_h, side_w)
    color = np.zeros((side_h, side_w, 3), np.float32)
    cover = np.zeros(shape, np.float32)
    berries = np.zeros(shape, np.float32)
    top = pad + 0.15 * hh
    cx = side_w / 2
    # stem
    stem_col = (40.0, 75.0, 95.0)
    cv2.line(color, (int(cx), int(pad * 0.5)), (int(cx), int(top + 0.2 * hh)), stem_col,
             max(1, int(0.025 * hh)), cv2.LINE_AA)
    cv2.line(cover, (int(cx), int(pad * 0.5)), (int(cx), int(top + 0.2 * hh)), 1.0,
             max(1, int(0.025 * hh)), cv2.LINE_AA)
    rb = ww * rng.uniform(0.07, 0.095)
    spacing = 1.65 * rb
    gy, gx = np.mgrid[0 : hh : spacing * 0.87, -ww / 2 : ww / 2 : spacing]
    gx = gx + (np.arange(gy.shape[0])[:, None] % 2) * spacing / 2
    pts = np.column_stack([gx.ravel(), gy.ravel()]) + rng.normal(0, 0.18 * rb, (gx.size, 2))
    yf = pts[:, 1] / hh
    shoulder = 1 + rng.uniform(0.0, 0.35) * np.exp(-(((yf - 0.15) / 0.12) ** 2))
    half = ww / 2 * np.clip(1 - yf, 0, 1) ** rng.uniform(0.6, 1.0) * shoulder / 1.2
    skew = rng.uniform(-0.15, 0.15) * ww * yf
    inside = (np.abs(pts[:, 0] - skew) <= half + 0.2 * rb) & (yf <= 1.0)
    pts = pts[inside & (rng.random(len(pts)) > 0.08)]
    order = rng.permutation(len(pts))
    pts = pts[order]
    radii = rb * rng.uniform(0.85, 1.12, len(pts))
    tone = rng.uniform(0.8, 1.15, len(pts))
    dark, base, lightc = palette
    for (x, y), r, t in zip(pts, radii, tone, strict=True):
        ctr = (int(cx + x), int(top + y))
        cv2.circle(color, ctr, int(r), tuple(float(v) for v in dark * t), -1, cv2.LINE_AA)
        inner = (int(cx + x - 0.18 * r), int(top + y - 0.18 * r))
        cv2.circle(color, inner, int(0.72 * r), tuple(float(v) for v in base * t), -1, cv2.LINE_AA)
        hi = (int(cx + x - 0.38 * r), int(top + y - 0.4 * r))
        cv2.circle(color, hi, max(1, int(0.2 * r)), tuple(float(v) for v in lightc), -1,
                   cv2.LINE_AA)
        cv2.circle(berries, ctr, int(r), 1.0, -1, cv2.LINE_AA)
    cover = np.maximum(cover, berries)
    shadow = _shadow(shape, berries, (0.12 * ww, 0.06 * hh), 0.08 * ww)
    return _finish(color, cover, berries > 0.5, shadow)


def grape_palette(rng: np.random.Generator, purple: bool) -> np.ndarray:
    """(3, 3) dark/base/light BGR colours of a bunch: a purple or a green table variety."""
    if purple:
        base = np.array([95, 42, 80], np.float32)
        light = np.array([205, 175, 200], np.float32)
    else:
        base = np.array([95, 180, 170], np.float32)
        light = np.array([210, 250, 245], np.float32)
    base = base * (1 + rng.normal(0, 0.08, 3)) * rng.uniform(0.8, 1.15)
    return np.stack([base * 0.45, np.clip(base, 0, 255), light]).astype(np.float32)


def leaf(rng: np.random.Generator, radius: float, kind: str, color: np.ndarray) -> Sprite:
    """A foreground leaf occluder (cotton or vine outline) with veins, shading and a shadow."""
    r = radius * _SS
    side, c = _canvas(radius * 1.05, radius * 0.35 + 2)
    shape = (side, side)
    poly = leaf_outlines(rng, np.array([[c, c]]), np.array([r]), kind)
    veins = np.round(leaf_veins(np.array([[c, c]]), poly)[0]).astype(np.int32)
    poly_i = np.round(poly[0]).astype(np.int32)
    mask = np.zeros(shape, np.float32)
    cv2.fillPoly(mask, [poly_i], 1.0, cv2.LINE_AA)
    shade = 0.75 + 0.4 * value_noise(rng, shape, max(2.0, 0.5 * r), octaves=2)
    yy, xx = np.mgrid[0:side, 0:side].astype(np.float32)
    grad = 1.1 - 0.25 * ((xx + yy) / side)  # lit from the top left
    colour = color[None, None, :] * (shade * grad)[..., None]
    vein = tuple(float(v) for v in np.minimum(color * 1.35, 255))
    cv2.polylines(colour, list(veins), False, vein, max(1, int(0.04 * r)), cv2.LINE_AA)
    cv2.polylines(colour, [poly_i], True, tuple(float(v) for v in color * 0.6), max(1, _SS),
                  cv2.LINE_AA)
    shadow = _shadow(shape, mask, (0.12 * r, 0.16 * r), 0.1 * r)
    return _finish(colour.astype(np.float32), mask, mask > 0.5, shadow)
