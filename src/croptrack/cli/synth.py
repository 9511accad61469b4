"""`croptrack synth`: render the synthetic cotton / grapes benchmark as MOTChallenge sequences."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from croptrack.cli._common import user_errors
from croptrack.data.synth import PRESETS, render_split
from croptrack.errors import ConfigError


@user_errors
def synth_command(
    preset: Annotated[str, typer.Argument(help=f"Scene preset: {' or '.join(PRESETS)}.")],
    out: Annotated[Path, typer.Option("--out", help="Folder that receives <preset>-NN/ folders.")],
    seed: Annotated[int, typer.Option(help="Random seed of the split.")] = 0,
    sequences: Annotated[int, typer.Option(help="Number of sequences to render.")] = 1,
    frames: Annotated[int, typer.Option(help="Frames per sequence.")] = 300,
    width: Annotated[int, typer.Option(help="Image width in pixels.")] = 960,
    height: Annotated[int, typer.Option(help="Image height in pixels.")] = 540,
    density: Annotated[
        float | None, typer.Option(help="Mean objects per frame (default: the preset's).")
    ] = None,
    difficulty: Annotated[
        float, typer.Option(help="0..1: occlusion, speed changes, illumination changes.")
    ] = 0.5,
    fps: Annotated[
        float | None,
        typer.Option(help="Frame rate (default 30; grapes splits alternate 30 and 10)."),
    ] = None,
    noise: Annotated[str, typer.Option(help="Detection-noise level A-D for det/det.txt.")] = "B",
) -> None:
    """Render sequences with frames, gt/gt.txt, det/det.txt and seqinfo.ini."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (choose one of {', '.join(PRESETS)})")
    paths = render_split(
        preset,
        out,
        n_sequences=sequences,
        seed=seed,
        n_frames=frames,
        width=width,
        height=height,
        density=density,
        difficulty=difficulty,
        fps=fps,
        noise=noise,
    )
    for path in paths:
        typer.echo(f"wrote {path}")


def register(app: typer.Typer) -> None:
    """Add the `synth` command."""
    app.command("synth")(synth_command)
