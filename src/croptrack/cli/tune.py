"""`croptrack tune DATASET --out OUT`: search tracker parameters on data with ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from croptrack.cli._common import Sets, Workers, parse_sets, user_errors
from croptrack.cli.batch import PROCESSES_HELP, SCHEDULER_HELP
from croptrack.names import DEFAULT_EMBEDDER, EMBEDDERS, METRIC_KEYS, PRESETS


@user_errors
def tune_command(
    dataset: Annotated[
        Path,
        typer.Argument(
            help="Folder of MOTChallenge sequences with gt/gt.txt and det/det.txt.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path, typer.Option(help="Output folder: trials.jsonl, best.yaml, features/.")
    ] = Path("croptrack-tune"),
    preset: Annotated[
        str,
        typer.Option(help=f"Preset whose defaults and ranges are searched: {', '.join(PRESETS)}."),
    ] = "default",
    metric: Annotated[
        str, typer.Option(help=f"Metric to optimise: {', '.join(METRIC_KEYS)}.")
    ] = "HOTA",
    trials: Annotated[
        int,
        typer.Option(
            min=1, max=10_000, help="Trials, the default configuration (trial 0) included."
        ),
    ] = 20,
    grid: Annotated[
        bool, typer.Option("--grid", help="Grid search instead of random search.")
    ] = False,
    grid_points: Annotated[
        int,
        typer.Option(
            min=2,
            max=1_000,
            help="Grid values per numeric parameter; a grid of more than 1,000,000 points "
            "is refused (fewer points or --params).",
        ),
    ] = 3,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the random search.")] = 0,
    params: Annotated[
        str | None,
        typer.Option(help="Comma-separated parameters to search (default: all tunable ones)."),
    ] = None,
    sets: Sets = None,
    embedder: Annotated[
        str,
        typer.Option(
            help=f"Appearance embedder ({', '.join(EMBEDDERS)}), as track's default; each "
            "sequence is embedded once and the features reused. 'none' tunes motion only."
        ),
    ] = DEFAULT_EMBEDDER,
    scheduler: Annotated[str | None, typer.Option(help=SCHEDULER_HELP)] = None,
    workers: Workers = None,
    processes: Annotated[bool, typer.Option(help=PROCESSES_HELP)] = True,
    progress: Annotated[bool, typer.Option(help="Show a progress bar over trials.")] = True,
) -> None:
    """Grid or random search over the preset's search space, one Dask task per trial.

    Each trial's TrackEval metrics go to OUT/trials.jsonl (a rerun skips scored trials); the
    best configuration on --metric is printed and written to OUT/best.yaml (--config of track):
    the preset, the --set values and the searched parameters, nothing else. --set values are
    fixed, not searched.
    """
    from croptrack.batch import dask_client
    from croptrack.batch.cluster import dashboard
    from croptrack.batch.tune import plan_search, run_tune

    keys = [k.strip() for k in params.split(",") if k.strip()] if params else None
    search = {
        "preset": preset,
        "metric": metric,
        "n_trials": trials,
        "grid": grid,
        "grid_points": grid_points,
        "seed": seed,
        "params": keys,
        "embedder": embedder,
        "overrides": parse_sets(sets),
    }
    plan_search(dataset, out, **search)  # refused here, before a cluster starts
    with dask_client(scheduler, workers=workers, processes=processes) as client:
        link = dashboard(client)
        if link is not None:
            typer.echo(f"Dask dashboard: {link}", err=True)
        result = run_tune(client, dataset, out, progress=progress, **search)
    default, best = result.default, result.best
    typer.echo(f"{len(result.trials)} trials scored ({out}/trials.jsonl)")
    typer.echo(f"default (trial 0): {metric} {default['metrics'][metric]:.3f}")
    typer.echo(f"best (trial {best['trial']}): {metric} {best['metrics'][metric]:.3f}")
    for key, value in best["params"].items():
        if value != default["params"][key]:
            typer.echo(f"  {key}: {default['params'][key]} -> {value}")
    typer.echo(f"wrote {result.best_yaml}")


def register(app: typer.Typer) -> None:
    """Add `croptrack tune` to the app."""
    app.command("tune")(tune_command)
