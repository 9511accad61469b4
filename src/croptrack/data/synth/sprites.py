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
    """A pre-rendered sprite; `anchor` is the object's reference point in sprite pixels (x, y).

    Stored as uint8 so that pasting is two saturating OpenCV operations:
    frame = frame * inv_alpha / 255 + premult.
    """

    premult: np.ndarray  # (h, w, 3) uint8 colour * alpha
    inv_alpha: np.ndarray  # (h, w, 3) uint8 255 * (1 - alpha), shadow included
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
        return self.body.shape[0], self.body.shape[1]

    def scaled(self, factor: float, fast: bool = False) -> Sprite:
        """This sprite resized by `factor` (area filter when shrinking, linear when growing).

        `fast` uses the linear filter for shrinking down to 0.5x too: 5x faster than the area
        filter and as sharp that close to 1, for moving cameras that re-scale sprites every few
        frames (the row camera keeps the area filter so its outputs stay as they were).
        """
        h, w = self.shape
        size = (max(1, round(w * factor)), max(1, round(h * factor)))
        area = factor < 0.5 if fast else factor < 1
        interp = cv2.INTER_AREA if area else cv2.INTER_LINEAR
        premult = cv2.resize(self.premult, size, interpolation=interp)
        inv_alpha = cv2.resize(self.inv_alpha, size, interpolation=interp)
        body = cv2.resize(self.body.view(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
        fx, fy = size[0] / w, size[1] / h
        return Sprite(premult, inv_alpha, body, (self.anchor[0] * fx, self.anchor[1] * fy))

    def tinted(self, gain: np.ndarray) -> Sprite:
        """This sprite with its colour multiplied per BGR channel by `gain` (coverage unchanged)."""
        premult = np.clip(self.premult * np.asarray(gain, np.float32), 0, 255).astype(np.uint8)
        return Sprite(premult, self.inv_alpha, self.body, self.anchor)

    def rotated(self, degrees: float) -> Sprite:
        """This sprite turned `degrees` clockwise on screen about its anchor (canvas grows).

        Clockwise because image y points down: a camera whose view turns by +a (world x seen
        at angle a) shows its objects turned by +a too.
        """
        h, w = self.shape
        m = cv2.getRotationMatrix2D(self.anchor, -degrees, 1.0)
        corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], np.float64) @ m.T
        lo, hi = np.floor(corners.min(axis=0)), np.ceil(corners.max(axis=0))
        m[:, 2] -= lo
        size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))
        warp = {"dsize": size, "flags": cv2.INTER_LINEAR, "borderMode": cv2.BORDER_CONSTANT}
        premult = cv2.warpAffine(self.premult, m, borderValue=(0, 0, 0), **warp)
        inv_alpha = cv2.warpAffine(self.inv_alpha, m, borderValue=(255, 255, 255), **warp)
        warp["flags"] = cv2.INTER_NEAREST
        body = cv2.warpAffine(self.body.view(np.uint8), m, borderValue=0, **warp) > 0
        anchor = (self.anchor[0] - float(lo[0]), self.anchor[1] - float(lo[1]))
        return Sprite(premult, inv_alpha, body, anchor)


def _finish(
    color: np.ndarray,
    cover: np.ndarray,
    body: np.ndarray,
    shadow_offset: tuple[float, float],
    shadow_blur: float,
) -> Sprite:
    """Supersampled layers (colour, coverage and body in [0, 1]) -> Sprite with a drop shadow.

    The shadow is the coverage shifted by `shadow_offset` and blurred (sprite pixels): it adds
    coverage without colour, so it darkens what lies below.
    """
    h, w = cover.shape
    size = (w // _SS, h // _SS)
    premult = cv2.resize(color * cover[..., None], size, interpolation=cv2.INTER_AREA)
    cover = cv2.resize(cover, size, interpolation=cv2.INTER_AREA)
    body_small = cv2.resize(body.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.5
    m = np.float32([[1, 0, shadow_offset[0]], [0, 1, shadow_offset[1]]])
    shadow = cv2.warpAffine(cover, m, size)
    shadow = cv2.GaussianBlur(shadow, (0, 0), max(shadow_blur, 0.5))
    alpha = np.maximum(cover, 0.5 * shadow)
    inv = np.repeat(np.round(255 * (1 - alpha))[..., None], 3, axis=2)
    return Sprite(
        np.clip(np.round(premult), 0, 255).astype(np.uint8),
        inv.astype(np.uint8),
        body_small,
        (size[0] / 2, size[1] / 2),
    )


def _canvas(radius: float, pad: float) -> tuple[int, float]:
    """Supersampled square side (even multiple of _SS) holding a radius-`radius` object."""
    side = int(np.ceil(2 * (radius + pad) * _SS / 2)) * 2
    return side, side / 2


def cotton_boll(rng: np.random.Generator, radius: float) -> Sprite:
    """An open cotton boll: 3-5 round shaded white lobes with creases, dry bracts, a shadow."""
    r = radius * _SS
    side, c = _canvas(radius, radius * 0.6 + 2)
    shape = (side, side)
    n_lobes = int(rng.integers(3, 6))
    angles = (
        rng.uniform(0, 2 * np.pi)
        + np.arange(n_lobes) * 2 * np.pi / n_lobes
        + rng.normal(0, 0.25, n_lobes)
    )
    tint = np.array([rng.uniform(0.85, 1.0), rng.uniform(0.93, 1.0), 1.0], np.float32)
    white = 255 * rng.uniform(0.85, 1.0) * tint
    bract_col = np.array([40, 70, 105], np.float32) * rng.uniform(0.6, 1.3)
    bracts = np.zeros(shape, np.float32)
    if rng.random() < 0.75:  # dry bracts behind the lobes, poking out between them
        for a in angles + np.pi / n_lobes:
            tip = (c + 1.2 * r * np.cos(a), c + 1.2 * r * np.sin(a))
            left = (c + 0.5 * r * np.cos(a - 0.5), c + 0.5 * r * np.sin(a - 0.5))
            right = (c + 0.5 * r * np.cos(a + 0.5), c + 0.5 * r * np.sin(a + 0.5))
            tri = np.round(np.array([left, tip, right])).astype(np.int32)
            cv2.fillPoly(bracts, [tri], 1.0, cv2.LINE_AA)
    colour = np.empty((side, side, 3), np.float32)
    colour[:] = white * 0.8
    lobes = np.zeros(shape, np.float32)
    light = np.array([-0.3, -0.4])  # light from the top left
    squash = rng.uniform(0.8, 1.0)
    for a in angles:
        reach = rng.uniform(0.3, 0.5)
        centre = np.array([c + reach * r * np.cos(a), c + reach * r * np.sin(a) * squash])
        axes = np.array([0.62, 0.55]) * r * rng.uniform(0.75, 1.2, 2)
        deg = float(np.degrees(a))
        for k, (shrink, tone) in enumerate(((1.0, 0.82), (0.78, 0.93), (0.5, 1.0))):
            ctr = np.round(centre + light * axes[1] * 0.5 * k).astype(int)
            ax = tuple(int(v) for v in np.round(axes * shrink))
            cv2.ellipse(
                colour,
                tuple(int(v) for v in ctr),
                ax,
                deg,
                0,
                360,
                tuple(float(v) for v in white * tone),
                -1,
                cv2.LINE_AA,
            )
        cv2.ellipse(
            lobes,
            tuple(int(v) for v in np.round(centre)),
            tuple(int(v) for v in np.round(axes)),
            deg,
            0,
            360,
            1.0,
            -1,
            cv2.LINE_AA,
        )
    colour = cv2.GaussianBlur(colour, (0, 0), 0.1 * r)
    for a in angles + np.pi / n_lobes:  # creases between lobes
        end = (int(c + 0.6 * r * np.cos(a)), int(c + 0.6 * r * np.sin(a) * squash))
        cv2.line(
            colour,
            (int(c), int(c)),
            end,
            tuple(float(v) for v in white * 0.68),
            max(1, int(0.05 * r)),
            cv2.LINE_AA,
        )
    fibre = 0.92 + 0.16 * value_noise(rng, shape, max(2.0, 0.12 * r), octaves=2)
    colour *= fibre[..., None]
    colour = colour * lobes[..., None] + bract_col * (1 - lobes[..., None])
    cover = np.maximum(bracts, lobes)
    return _finish(colour, cover, lobes > 0.5, (0.25 * radius, 0.3 * radius), 0.18 * radius)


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
    cv2.line(
        color,
        (int(cx), int(pad * 0.5)),
        (int(cx), int(top + 0.2 * hh)),
        stem_col,
        max(1, int(0.025 * hh)),
        cv2.LINE_AA,
    )
    cv2.line(
        cover,
        (int(cx), int(pad * 0.5)),
        (int(cx), int(top + 0.2 * hh)),
        1.0,
        max(1, int(0.025 * hh)),
        cv2.LINE_AA,
    )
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
        cv2.circle(
            color, hi, max(1, int(0.2 * r)), tuple(float(v) for v in lightc), -1, cv2.LINE_AA
        )
        cv2.circle(berries, ctr, int(r), 1.0, -1, cv2.LINE_AA)
    cover = np.maximum(cover, berries)
    return _finish(color, cover, berries > 0.5, (0.12 * width, 0.06 * height), 0.08 * width)


def grape_palette(rng: np.random.Generator, purple: bool) -> np.ndarray:
    """(3, 3) dark/base/light BGR colours of a bunch: a purple or a green table variety."""
    if purple:
        base = np.array([95, 42, 80], np.float32)
        light = np.array([205, 175, 200], np.float32)
    else:
        base = np.array([70, 185, 150], np.float32)
        light = np.array([190, 245, 230], np.float32)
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
    vein = tuple(float(v) for v in np.minimum(color * 1.15, 255))
    cv2.polylines(colour, list(veins), False, vein, max(1, int(0.025 * r)), cv2.LINE_AA)
    cv2.polylines(
        colour, [poly_i], True, tuple(float(v) for v in color * 0.6), max(1, _SS), cv2.LINE_AA
    )
    return _finish(
        colour.astype(np.float32), mask, mask > 0.5, (0.12 * radius, 0.16 * radius), 0.1 * radius
    )
