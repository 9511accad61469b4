"""Camera-motion compensation (CMC): the warp that maps the previous frame's pixels to this one's.

In a row-following robot or a drone the crops stand still and the camera moves, so most of a
box's motion between frames is the camera's. An estimator returns that motion as a 3x3
homography (an affine warp is one with last row 0, 0, 1) from frame t-1 image coordinates to
frame t; the tracker applies it to every track's predicted state before any association
(`kalman.warp`). Estimators come in two kinds behind one protocol:

- from frames (`sparse-flow`, `orb`): image registration with OpenCV, detection boxes masked
  out (the objects may move; the background is the camera);
- from detections alone (`detections`): the common shift of the frame's boxes against the
  predicted tracks, for users who have a det.txt and no images.

`get_camera_motion(name, frame_rate)` builds one by name from `CAMERA_MOTION` (a
`croptrack.registry.Registry` of factories, one line each below; add an estimator by writing its
module and registering its factory: `CAMERA_MOTION.register("gyro", "mypkg.gyro:gyro_motion")`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from croptrack.errors import ConfigError
from croptrack.io.mot import MAX_COORD
from croptrack.registry import Registry


@runtime_checkable
class CameraMotion(Protocol):
    """Estimates the camera's motion between consecutive frames."""

    uses_frames: bool  # reads images when given them (the pipeline then decodes frames)

    def estimate(
        self, frame: np.ndarray | None, dets: np.ndarray, tracks: np.ndarray
    ) -> np.ndarray | None:
        """3x3 warp from the previous frame's pixels to this frame's, or None if unknown.

        `frame`: this frame's BGR image or None; `dets` (N, >=5) this frame's detections
        x1, y1, x2, y2, score (boxes to mask out, or to match); `tracks` (T, 4) the tracks'
        predicted x1, y1, x2, y2 (before compensation) for estimators that match boxes.
        """
        ...

    def reset(self) -> None:
        """Forget the previous frame (a new video starts)."""
        ...


CameraMotionFactory = Callable[[float], CameraMotion | None]  # frame rate (fps) -> estimator

CAMERA_MOTION: Registry[CameraMotionFactory] = Registry(
    "camera motion",
    {
        "none": "croptrack.cmc:no_camera_motion",
        "detections": "croptrack.cmc.detections:detection_shift",
        "sparse-flow": "croptrack.cmc.frames:sparse_flow",
        "orb": "croptrack.cmc.frames:orb",
        "agrisort-flow": "croptrack.cmc.frames:agrisort_flow",
        "auto": "croptrack.cmc.auto:auto",
    },
)
register = CAMERA_MOTION.register  # the decorator this package had before its registry


def no_camera_motion(frame_rate: float = 30.0) -> None:
    """`none`: no estimator (a fixed camera, or warps the caller gives `update`)."""
    del frame_rate
    return None


def get_camera_motion(name: str, frame_rate: float = 30.0) -> CameraMotion | None:
    """A fresh estimator called `name` (see CAMERA_MOTION) for a video at `frame_rate` fps, or
    None for "none"."""
    return CAMERA_MOTION.get(name)(frame_rate)


def camera_motion_names() -> tuple[str, ...]:
    """Every registered estimator name, "none" first."""
    return CAMERA_MOTION.names()


# A camera's motion between two consecutive frames scales areas far less than 10 times either
# way (the frame estimators accept 0.25 to 4, a linear scale of 0.5 to 2) and never mirrors the
# image; a determinant outside these bounds is a mistake (a warp between other image sizes, a
# zero or singular matrix), and one frame of it sends every track off its object: they all
# come back under new ids.
WARP_AREA_SCALE = (0.1, 10.0)


def warp_problem(warp: np.ndarray) -> str | None:
    """What makes a float64 (3, 3) homography (h33 = 1) impossible as the camera's motion
    between two frames, or None: singular, mirrored, scaling areas outside WARP_AREA_SCALE
    (the determinant of its 2 x 2 part, its scale at the origin) or shifting further than
    any box coordinate the tracker takes (MAX_COORD)."""
    (a, b, tx), (c, d, ty), (g, h, _) = warp.tolist()  # plain floats: called every frame
    area = a * d - b * c
    low, high = WARP_AREA_SCALE
    if not low <= area <= high:
        return (
            f"scales areas by {area:.3g} (the determinant of its 2 x 2 part; a camera's motion "
            f"between two frames gives {low:g} to {high:g}, never a mirror)"
        )
    det = a * (d - ty * h) - b * (c - ty * g) + tx * (c * h - d * g)  # the 3 x 3's, h33 = 1
    if abs(det) < 1e-12:
        return "is singular (not invertible)"
    if max(abs(tx), abs(ty)) > MAX_COORD:
        return f"shifts by more than {MAX_COORD} px"
    return None


def as_homography(warp: np.ndarray) -> np.ndarray:
    """A (2, 3) affine or (3, 3) homography as a float64 (3, 3) homography with h33 = 1;
    ConfigError (a ValueError) naming `warp=` for anything else and for a warp no camera makes
    between two frames (`warp_problem`)."""
    try:
        w = np.asarray(warp, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"warp= must be a numeric array, got {type(warp).__name__}") from None
    if w.shape == (2, 3):  # every frame's estimate: np.vstack costs more than this whole check
        affine = np.empty((3, 3))
        affine[:2], affine[2] = w, (0.0, 0.0, 1.0)
        w = affine
    if w.shape != (3, 3):
        raise ConfigError(
            f"warp= must be a (2, 3) affine or (3, 3) homography, got shape {w.shape}"
        )
    if not np.isfinite(w).all():
        raise ConfigError("warp= must be finite, got NaN or inf")
    if abs(w[2, 2]) < 1e-12:
        raise ConfigError("warp= has h33 = 0: not a homography between two frames")
    w = w / w[2, 2]  # a new array: the caller's warp is never changed
    problem = warp_problem(w)
    if problem is not None:
        raise ConfigError(f"warp= {problem}: pass the previous frame -> this frame pixel warp")
    return w
