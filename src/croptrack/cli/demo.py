"""`croptrack demo`: the main job on built-in data, no arguments, no network."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from croptrack.appearance import DEFAULT_EMBEDDER, get_embedder
from croptrack.cli._common import user_errors
from croptrack.config import TrackerConfig
from croptrack.data.synth import render_sequence
from croptrack.eval import METRIC_KEYS, evaluate
from croptrack.io.mot import atomic_write_text, write_results
from croptrack.pipeline import track_sequence

PRESETS = ("bytetrack", "croptrack")


@user_errors
def demo_command(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("croptrack-demo"),
    frames: Annotated[int, typer.Option(help="Frames to render.")] = 150,
    seed: Annotated[int, typer.Option(help="Seed of the rendered sequence.")] = 0,
    embedder: Annotated[str, typer.Option(help="Appearance embedder.")] = DEFAULT_EMBEDDER,
) -> None:
    """Render a cotton sequence, track it with ByteTrack and CropTrack, compare with TrackEval."""
    console = Console()
    started = time.perf_counter()
    seq = render_sequence("cotton", out / "data", name="cotton-demo", seed=seed, n_frames=frames)
    console.print(f"rendered {seq} ({frames} frames, level-B detections)")
    emb = get_embedder(embedder)
    rows = {}
    for preset in PRESETS:
        t0 = time.perf_counter()
        use = emb if TrackerConfig.preset(preset).appearance_metric != "none" else None
        res = track_sequence(seq, TrackerConfig.preset(preset), embedder=use, progress=True)
        write_results(out / preset / f"{seq.name}.txt", res)
        fps = frames / (time.perf_counter() - t0)
        scores = evaluate(out / "data", out / preset)[seq.name]
        rows[preset] = {**scores, "fps": round(fps, 1)}
    table = Table(title=f"{seq.name}: TrackEval, embedder {embedder}")
    table.add_column("preset")
    for key in (*METRIC_KEYS, "fps"):
        table.add_column(key, justify="right")
    for preset, r in rows.items():
        table.add_row(
            preset,
            *(str(r[k]) if isinstance(r[k], int) else f"{r[k]:.2f}" for k in (*METRIC_KEYS, "fps")),
        )
    console.print(table)
    atomic_write_text(out / "metrics.json", json.dumps(rows, indent=2) + "\n")
    console.print(f"wrote {out}/ in {time.perf_counter() - started:.0f} s")


def register(app: typer.Typer) -> None:
    """Add `croptrack demo` to the app."""
    app.command("demo")(demo_command)
