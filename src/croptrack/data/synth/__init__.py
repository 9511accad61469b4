"""Rendered agricultural MOT benchmark (cotton overhead, grapes side view) as MOTChallenge folders.

No public agricultural MOT set with frames and ground truth can be downloaded here, so the
project renders its own, modelled on the paper's TexCot22 and AgriSORT-Grapes: look-alike
objects, leaf occlusion, camera speed changes, illumination changes and (grapes) perspective
scale change, with exact ground truth and detections from the paper's noise protocol.

Because trackers lose most on large motion per frame, the camera can also move like a field
robot (stop-and-go) or a drone (2-D flight, turns, zoom, shake), and a sequence can be a
low-frame-rate recording of the same motion (`frame_step`). Each sequence's camera.txt holds
the true camera motion (`read_camera_motion`), to measure camera-motion compensation against.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from croptrack.data.synth.camera import CAMERA_MODES
from croptrack.data.synth.camera_file import read_camera_motion, write_camera_motion
from croptrack.data.synth.config import DEFAULT_DENSITY, PRESETS, SynthConfig
from croptrack.errors import ConfigError

__all__ = [
    "PRESETS",
    "CAMERA_MODES",
    "DEFAULT_DENSITY",
    "SynthConfig",
    "render_sequence",
    "render_split",
    "read_camera_motion",
    "write_camera_motion",
]


def render_sequence(
    preset: str,
    out_dir: str | Path,
    *,
    name: str | None = None,
    seed: int = 0,
    images: bool = True,
    **scene: Any,
) -> Path:
    """Render one sequence into `out_dir/<name>` (default `<preset>-<seed>`); returns its folder.

    `scene`: SynthConfig's other fields (width, height, n_frames, density, difficulty, fps,
    noise, min_visibility, camera, frame_step, jpeg_quality); those not given keep its defaults.
    The same arguments give byte-identical gt.txt / det.txt / camera.txt and identical images.
    `images=False` writes only the annotations (same boxes as with images).
    `camera`: "row" (the original motion), "robot" or "drone" (see SynthConfig).
    `frame_step` K: simulate the motion at `fps` and keep every K-th frame, so the video has
    `n_frames` frames at fps / K (seqinfo frameRate) showing the same scene speed; gt/det
    frames are the kept frames renumbered 1..n_frames.
    """
    cfg = SynthConfig(preset=preset, **scene)
    from croptrack.data.synth.render import render  # OpenCV: not needed to read the presets

    return render(cfg, out_dir, name=name or f"{preset}-{seed}", seed=seed, images=images)


def render_split(
    preset: str,
    out_dir: str | Path,
    *,
    n_sequences: int = 6,
    seed: int = 0,
    **kw: object,
) -> list[Path]:
    """Render `<preset>-00` ... with seeds derived from `seed`; `kw` go to render_sequence.

    Arguments that are None take render_sequence's defaults. Like AgriSORT-Grapes (half its
    videos at 30 fps, half at 10 fps), a grapes split alternates 30 and 10 fps unless `fps`
    or `frame_step` is given (a frame step sets the rate itself, from a 30 fps base).
    """
    if not (isinstance(n_sequences, int) and n_sequences >= 1):
        raise ConfigError(f"n_sequences must be an integer >= 1, got {n_sequences!r}")
    seeds = np.random.SeedSequence(seed).generate_state(n_sequences)
    paths = []
    for i, s in enumerate(seeds):
        args = {k: v for k, v in kw.items() if v is not None}
        if preset == "grapes" and "fps" not in args and "frame_step" not in args:
            args["fps"] = 30.0 if i % 2 == 0 else 10.0
        paths.append(
            render_sequence(preset, out_dir, name=f"{preset}-{i:02d}", seed=int(s), **args)  # type: ignore[arg-type]
        )
    return paths
