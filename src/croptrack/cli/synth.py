"""`croptrack synth`: render the synthetic cotton / grapes benchmark as MOTChallenge sequences."""

from __future__ import annotations

import shutil
import uuid
from pathlib import Path
from typing import Annotated

import typer

from croptrack.cli._common import user_errors
from croptrack.errors import ConfigError
from croptrack.names import CAMERA_MODES
from croptrack.names import SYNTH_PRESETS as PRESETS
from croptrack.outputs import STAGING

MAX_SEQUENCES = 1000
# A rendered sequence's entries, listed in its own record: `perturb` and `convert` in place
# then replace what synth wrote (with --overwrite), never a user's file.
SEQUENCE_FILES = ("img1", "gt/gt.txt", "det/det.txt", "seqinfo.ini", "camera.txt")


@user_errors
def synth_command(
    preset: Annotated[str, typer.Argument(help=f"Scene preset: {' or '.join(PRESETS)}.")],
    out: Annotated[Path, typer.Option("--out", help="Folder that receives <preset>-NN/ folders.")],
    seed: Annotated[int, typer.Option(min=0, help="Random seed of the split.")] = 0,
    sequences: Annotated[
        int, typer.Option(min=1, max=MAX_SEQUENCES, help="Number of sequences to render.")
    ] = 1,
    frames: Annotated[int, typer.Option(help="Frames per sequence (1 to 100000).")] = 300,
    width: Annotated[int, typer.Option(help="Image width in pixels (32 to 8192).")] = 960,
    height: Annotated[int, typer.Option(help="Image height in pixels (32 to 8192).")] = 540,
    density: Annotated[
        float | None, typer.Option(help="Mean objects per frame (default: the preset's).")
    ] = None,
    difficulty: Annotated[
        float, typer.Option(help="0..1: occlusion, speed changes, illumination changes.")
    ] = 0.5,
    fps: Annotated[
        float | None,
        typer.Option(
            help="Frame rate the motion is simulated at (default 30; grapes splits alternate "
            "30 and 10 unless --fps or --frame-step is given)."
        ),
    ] = None,
    noise: Annotated[str, typer.Option(help="Detection-noise level A-D for det/det.txt.")] = "B",
    camera: Annotated[
        str,
        typer.Option(
            help=f"Camera motion: {', '.join(CAMERA_MODES)}. row: along the row with speed "
            "changes (the original benchmark); robot: a field robot that starts from rest, "
            "cruises, stops and starts again, small shake; drone: flight in both axes with "
            "turns, altitude change (zoom) and wind shake."
        ),
    ] = "row",
    frame_step: Annotated[
        int | None,
        typer.Option(
            "--frame-step",
            help="Keep every K-th simulated frame: the motion is simulated at --fps and the "
            "video written at fps/K (seqinfo frameRate) with --frames frames renumbered from "
            "1, i.e. the same scene speed at a lower frame rate (30 fps, K=3: 10 fps).",
        ),
    ] = None,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite",
            help="Replace <preset>-NN/ folders an earlier synth wrote (OUT/croptrack.json lists "
            "them), whole: no old frame is kept. A folder synth did not write is never replaced.",
        ),
    ] = False,
) -> None:
    """Render sequences with frames, gt/gt.txt, det/det.txt, seqinfo.ini and camera.txt.

    camera.txt has one line per frame, `frame,h11,...,h33`: the homography from the previous
    frame's pixels to this frame's for the background (row) plane; frame 1 is the identity.
    Each sequence is rendered into a hidden folder and moved to OUT/<preset>-NN/ once complete;
    an existing one is refused unless --overwrite (and an earlier synth wrote it).
    """
    from croptrack.data.synth import SynthConfig, render_split  # NumPy, OpenCV: not at import
    from croptrack.outputs import RECORD, check_out, claim, publish, read_record, write_record

    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (choose one of {', '.join(PRESETS)})")
    SynthConfig(  # every value checked once, before anything is rendered
        preset,
        width=width,
        height=height,
        n_frames=frames,
        density=density,
        difficulty=difficulty,
        fps=30.0 if fps is None else fps,
        noise=noise,
        camera=camera,
        frame_step=1 if frame_step is None else frame_step,
    )
    out = check_out(out)
    names = [f"{preset}-{i:02d}" for i in range(sequences)]
    claim(out, names, recorded=read_record(out / RECORD), overwrite=overwrite)
    staging = out / f".synth{STAGING}{uuid.uuid4().hex[:8]}"
    try:
        rendered = render_split(
            preset,
            staging,
            n_sequences=sequences,
            seed=seed,
            n_frames=frames,
            width=width,
            height=height,
            density=density,
            difficulty=difficulty,
            fps=fps,
            noise=noise,
            camera=camera,
            frame_step=frame_step,
        )
        for seq in rendered:
            write_record(seq, "synth", [n for n in SEQUENCE_FILES if (seq / n).exists()])
            publish(seq, out / seq.name)
            write_record(out, "synth", [seq.name])
            typer.echo(f"wrote {out / seq.name}")
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def register(app: typer.Typer) -> None:
    """Add the `synth` command."""
    app.command("synth")(synth_command)
