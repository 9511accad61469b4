"""Render a scene frame by frame and write it as a MOTChallenge sequence.

Per frame: crop (or warp) the background canvas, paste the sprites far to near while a label
image records which object owns each pixel, then apply the lighting, sensor noise and motion
blur. Ground truth comes from the label image: a box is the object's full body box clipped to
the image, its visibility the fraction of its body pixels that are in the image and not covered
by a nearer leaf or object. JPEG encoding runs on worker threads while the next frame renders.

The scene is simulated at `cfg.fps` for `cfg.n_base_frames` frames and every
`cfg.frame_step`-th is written, numbered from 1; camera.txt holds the true camera motion
between written frames (see `camera_file`).
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from croptrack.data.perturb import perturb
from croptrack.data.synth.camera_file import write_camera_motion
from croptrack.data.synth.config import SynthConfig
from croptrack.data.synth.scene import BUILDERS, Scene
from croptrack.data.synth.sprites import Sprite
from croptrack.io.mot import SeqInfo, write_det, write_gt, write_seqinfo

# sprites are re-sized when their scale drifts by a step: 1.5 % for objects (their boxes are
# the ground truth), 5 % for occluding leaves (large, and only their coverage matters)
_OBJECT_STEP, _LEAF_STEP = np.log(1.015), np.log(1.05)
# and re-rotated (moving cameras) when the view turns by a step: 2 degrees objects, 4 leaves
_OBJECT_TURN, _LEAF_TURN = np.radians(2.0), np.radians(4.0)
_EXPOSURE = 1 / 120  # seconds; motion blur length = image speed * exposure


def _turn_steps(angle: np.ndarray, step: float) -> np.ndarray:
    """(T,) view turn per frame in whole `step`s, with hysteresis over the simulated frames.

    The step only changes once the view is 0.75 step away from it, so that camera shake
    around a step boundary does not redo every sprite each frame; it depends on the simulated
    frame alone, not on which frames are kept (frame_step).
    """
    out = np.zeros(len(angle), int)
    current = 0
    for t, a in enumerate(angle / step):
        if t == 0 or abs(a - current) > 0.75:
            current = round(a)
        out[t] = current
    return out


class _SpriteCache:
    """The current resized (and turned) copy of each sprite, redone only when a step changes."""

    def __init__(
        self, sprites: list[Sprite], steps: np.ndarray, turns: np.ndarray, fast: bool = False
    ) -> None:
        self._base = sprites
        self._steps = steps
        self._turns = turns
        self._fast = fast  # see Sprite.scaled
        self._cache: dict[int, tuple[int, Sprite]] = {}
        self._turned: dict[int, tuple[tuple[int, int], Sprite]] = {}

    def get(self, i: int, ratio: float, turn: int = 0) -> Sprite:
        """Sprite i at scale `ratio` of its drawing, turned by `turn` steps."""
        step = int(round(np.log(ratio) / self._steps[i]))
        if turn == 0:
            return self._scaled(i, step)
        hit = self._turned.get(i)
        if hit is None or hit[0] != (step, turn):
            angle = float(np.degrees(turn * self._turns[i]))
            hit = ((step, turn), self._scaled(i, step).rotated(angle))
            self._turned[i] = hit
        return hit[1]

    def _scaled(self, i: int, step: int) -> Sprite:
        if step == 0:
            return self._base[i]
        hit = self._cache.get(i)
        if hit is None or hit[0] != step:
            factor = float(np.exp(step * self._steps[i]))
            hit = (step, self._base[i].scaled(factor, fast=self._fast))
            self._cache[i] = hit
        return hit[1]


def _background(scene: Scene, t: int) -> np.ndarray:
    """(H, W, 3) uint8 background of frame t: a crop for pure translations, else a warp."""
    cam = scene.camera
    w, h = cam.width, cam.height
    if cam.is_translation():
        x0 = int(cam.x[t] - w / 2 - scene.origin[0])
        y0 = int(cam.y[t] - h / 2 - scene.origin[1])
        return scene.canvas[y0 : y0 + h, x0 : x0 + w].copy()
    m = cam.homography(t, scene.origin)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    return cv2.warpPerspective(scene.canvas, m, (w, h), flags=flags, borderMode=cv2.BORDER_REFLECT)


class _Renderer:
    """Frame-by-frame compositing of one scene."""

    def __init__(self, scene: Scene, cfg: SynthConfig, noise_rng: np.random.Generator) -> None:
        self.scene, self.cfg = scene, cfg
        self.u, self.v, self.s = scene.positions()
        n = len(scene.sprites)
        sizes = np.array([sp.shape for sp in scene.sprites], np.float64).reshape(n, 2)
        ratio = self.s / scene.drawn_scale[None, :]
        half_h, half_w = sizes[:, 0] * ratio / 2, sizes[:, 1] * ratio / 2
        self.ratio = np.where(ratio > 0, ratio, 1.0)
        self.onscreen = (
            (self.s > 0)
            & (self.u + half_w > 0)
            & (self.u - half_w < cfg.width)
            & (self.v + half_h > 0)
            & (self.v - half_h < cfg.height)
        )
        self.order = np.lexsort((np.arange(n), -scene.pos[:, 2]))  # far to near
        is_object = np.arange(n) < scene.n_objects
        steps = np.where(is_object, _OBJECT_STEP, _LEAF_STEP)
        turns = np.where(is_object, _OBJECT_TURN, _LEAF_TURN)
        moving = scene.camera.rot is not None  # robot / drone: sprites re-scale often
        self.cache = _SpriteCache(scene.sprites, steps, turns, fast=moving)
        angle = scene.camera.image_angles()
        self.turn = np.where(
            is_object[None, :],
            _turn_steps(angle, _OBJECT_TURN)[:, None],
            _turn_steps(angle, _LEAF_TURN)[:, None],
        )
        pad = 16
        shape = (cfg.height + pad, cfg.width + pad)
        luma = noise_rng.normal(0, scene.sensor_noise, shape + (1,))
        chroma = noise_rng.normal(0, scene.sensor_noise / 2, shape + (3,))
        self.noise = (luma + chroma).astype(np.float32)
        self.offsets = noise_rng.integers(0, pad, (cfg.n_base_frames, 2))
        if scene.camera.rot is None:  # row mode: horizontal blur from the speed along the row
            speed = np.abs(np.diff(scene.camera.x, prepend=scene.camera.x[:1]))
            self.blur = np.round(speed * cfg.fps * _EXPOSURE).astype(int)
            self.blur_angle = np.zeros(len(speed))
        else:  # along the image motion of the frame centre (rotation blur is left out)
            flow = scene.camera.centre_flow()
            self.blur = np.round(np.hypot(*flow.T) * cfg.fps * _EXPOSURE).astype(int)
            self.blur_angle = np.arctan2(flow[:, 1], flow[:, 0])

    def frame(self, t: int, images: bool) -> tuple[np.ndarray | None, np.ndarray]:
        """Image (uint8, or None) and gt rows (k, 9) of frame t (0-based); id = object index + 1."""
        cfg, scene = self.cfg, self.scene
        w, h = cfg.width, cfg.height
        img = _background(scene, t) if images else None
        labels = np.zeros((h, w), np.int32)
        placed = []  # (id, box in frame pixels, body area)
        for i in self.order[self.onscreen[t, self.order]]:
            sp = self.cache.get(int(i), float(self.ratio[t, i]), int(self.turn[t, i]))
            x0 = int(round(self.u[t, i] - sp.anchor[0]))
            y0 = int(round(self.v[t, i] - sp.anchor[1]))
            sh, sw = sp.shape
            cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x0 + sw, w), min(y0 + sh, h)
            if cx1 <= cx0 or cy1 <= cy0:
                continue
            src = (slice(cy0 - y0, cy1 - y0), slice(cx0 - x0, cx1 - x0))
            dst = (slice(cy0, cy1), slice(cx0, cx1))
            if img is not None:
                region = img[dst]
                cv2.multiply(region, sp.inv_alpha[src], dst=region, scale=1 / 255)
                cv2.add(region, sp.premult[src], dst=region)
            is_object = i < scene.n_objects
            labels[dst][sp.body[src]] = i + 1 if is_object else 0
            if is_object:
                bx0, by0, bx1, by1 = sp.box
                placed.append((i + 1, (x0 + bx0, y0 + by0, x0 + bx1, y0 + by1), sp.area))
        gt = self._ground_truth(labels, placed, t)
        if img is None:
            return None, gt
        out = img.astype(np.float32)
        cv2.multiply(out, scene.lighting.gain_map(t, w, h), dst=out)
        oy, ox = self.offsets[t]
        cv2.add(out, self.noise[oy : oy + h, ox : ox + w], dst=out)
        if self.blur[t] >= 2:
            out = _motion_blur(out, int(self.blur[t]), float(self.blur_angle[t]))
        return cv2.convertScaleAbs(np.maximum(out, 0)), gt

    def _ground_truth(self, labels: np.ndarray, placed: list, t: int) -> np.ndarray:
        """Rows frame,id,x,y,w,h,1,1,visibility for objects at least min_visibility visible.

        Visibility counts the object's label inside its clipped box: pixels outside the image
        and pixels painted over by nearer sprites are both missing.
        """
        if not placed:
            return np.empty((0, 9))
        w, h = self.cfg.width, self.cfg.height
        ids = np.array([p[0] for p in placed], np.float64)
        b = np.array([p[1] for p in placed], np.float64)
        b[:, 0::2] = np.clip(b[:, 0::2], 0, w)
        b[:, 1::2] = np.clip(b[:, 1::2], 0, h)
        bi = b.astype(int)
        seen = np.array(
            [
                np.count_nonzero(labels[y0:y1, x0:x1] == k)
                for k, (x0, y0, x1, y1) in zip(ids.astype(int), bi, strict=True)
            ],
            np.float64,
        )
        vis = seen / np.maximum([p[2] for p in placed], 1)
        keep = (vis >= self.cfg.min_visibility) & (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
        n = len(ids)
        rows = np.column_stack(
            [
                np.full(n, t + 1),
                ids,
                b[:, :2],
                b[:, 2:] - b[:, :2],
                np.ones(n),
                np.ones(n),
                np.round(np.minimum(vis, 1.0), 4),
            ]
        )
        return rows[keep]


def _motion_blur(img: np.ndarray, length: int, angle: float) -> np.ndarray:
    """Average along a `length`-pixel line at `angle` (radians, image axes): exposure smear."""
    c, s = np.cos(angle), np.sin(angle)
    if abs(s) < 1e-9:
        return cv2.blur(img, (length, 1))
    size = length | 1  # odd: centred kernel
    kernel = np.zeros((size, size), np.float32)
    r = (length - 1) / 2
    ends = [(round(size // 2 + k * r * c), round(size // 2 + k * r * s)) for k in (-1, 1)]
    cv2.line(kernel, ends[0], ends[1], 1.0, 1, cv2.LINE_AA)
    return cv2.filter2D(img, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REFLECT)


def _renumber(gt: np.ndarray) -> np.ndarray:
    """Ids 1..K in order of first appearance (then old id), rows sorted by frame then id."""
    if len(gt) == 0:
        return gt
    ids, first = np.unique(gt[:, 1], return_index=True)
    order = np.lexsort((ids, gt[first, 0]))
    new = np.empty(len(ids))
    new[order] = np.arange(1, len(ids) + 1)
    gt = gt.copy()
    gt[:, 1] = new[np.searchsorted(ids, gt[:, 1])]
    return gt[np.lexsort((gt[:, 1], gt[:, 0]))]


def _write_image(path: Path, img: np.ndarray, quality: int) -> None:
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, quality]):
        raise OSError(f"{path}: could not write image")


def render(
    cfg: SynthConfig, out_dir: str | Path, *, name: str, seed: int, images: bool = True
) -> Path:
    """Render `cfg` with `seed` into `out_dir/name` (img1/, gt/, det/, seqinfo.ini, camera.txt).

    Frames 0, K, 2K, ... of the simulation (K = cfg.frame_step) are written as 1, 2, 3, ...;
    frameRate is cfg.fps / K.
    """
    seq = Path(out_dir) / name
    streams = np.random.SeedSequence(seed).spawn(7)
    rngs = [np.random.default_rng(s) for s in streams]
    scene = BUILDERS[cfg.preset](cfg, rngs[:5])
    renderer = _Renderer(scene, cfg, rngs[5])
    img_dir = seq / "img1"
    if images:
        img_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    pending: list[Future] = []
    kept = np.arange(cfg.n_frames) * cfg.frame_step  # simulated frame of each written frame
    with ThreadPoolExecutor(max_workers=2) as pool:
        for k in tqdm(range(cfg.n_frames), desc=name, unit="frame", disable=None, leave=False):
            img, gt = renderer.frame(int(kept[k]), images)
            gt[:, 0] = k + 1
            rows.append(gt)
            if img is not None:
                path = img_dir / f"{k + 1:06d}.jpg"
                pending.append(pool.submit(_write_image, path, img, cfg.jpeg_quality))
            if len(pending) > 8:
                pending.pop(0).result()
        for job in pending:
            job.result()
    gt = _renumber(np.vstack(rows))
    write_gt(seq / "gt" / "gt.txt", gt)
    det_seed = int(streams[6].generate_state(1)[0])
    write_det(
        seq / "det" / "det.txt",
        perturb(gt, cfg.noise, width=cfg.width, height=cfg.height, seed=det_seed),
    )
    write_seqinfo(
        seq,
        SeqInfo(
            name=name,
            frame_rate=float(cfg.frame_rate),
            seq_length=cfg.n_frames,
            width=cfg.width,
            height=cfg.height,
        ),
    )
    write_camera_motion(seq / "camera.txt", scene.camera.motion(kept))
    return seq
