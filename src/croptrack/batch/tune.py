"""Parameter search for `croptrack tune`: trials sampled from a preset's declared search space,
one Dask task each, scored with TrackEval on a dataset with ground truth, stored resumably.

The default configuration is always trial 0, so the best trial is never worse than it. Features
(with an embedder) are computed once per sequence into OUT/features/ and reused by every trial.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from croptrack.appearance.cache import cache_features, features_cache_file
from croptrack.appearance.precomputed import features_file
from croptrack.batch.cluster import completed
from croptrack.batch.jobs import TaskError, as_task_error, embed_features
from croptrack.config import TrackerConfig, config_key, search_space
from croptrack.errors import ConfigError, InputError
from croptrack.eval import COMBINED, METRIC_KEYS, evaluate
from croptrack.files import atomic_write_text
from croptrack.io.mot import read_det, read_features, read_text, write_results
from croptrack.io.source import find_sequences, has_images
from croptrack.outputs import RECORD, claim, read_record, write_record
from croptrack.runs import TrackOptions, track_sequence

if TYPE_CHECKING:
    from distributed import Client

Params = dict[str, Any]
LOWER_IS_BETTER = ("IDsw", "Frag")
TRIALS = "trials.jsonl"
BEST = "best.yaml"
FEATURES = "features"
_DECIMALS = 4  # sampled floats are rounded: readable YAML, exact matches on resume
MAX_TRIALS = 10_000  # trials of one search (each tracks the whole dataset)
MAX_GRID_POINTS = 1_000  # values of one parameter's grid axis (--grid-points)
MAX_GRID = 1_000_000  # points of a whole grid, counted before any is built


# --------------------------------------------------------------------------- search space


def tuning_space(preset: str, keys: Iterable[str] | None = None) -> dict[str, dict[str, Any]]:
    """The preset's search space, restricted to `keys` (each must be tunable)."""
    space = search_space(preset)
    if keys is None:
        return space
    keys = [config_key(k) for k in keys]
    unknown = [k for k in keys if k not in space]
    if unknown:
        raise ConfigError(
            f"not tunable in preset {preset!r}: {', '.join(unknown)}; tunable: {', '.join(space)}"
        )
    return {k: space[k] for k in keys}


def _sample(spec: dict[str, Any], rng: np.random.Generator) -> Any:
    kind = spec.get("type", "choice" if "options" in spec else "uniform")
    if kind == "choice":
        return spec["options"][int(rng.integers(len(spec["options"])))]
    lo, hi = spec["range"]
    if kind == "randint":  # both ends included
        return int(rng.integers(int(lo), int(hi) + 1))
    return round(float(rng.uniform(lo, hi)), _DECIMALS)


def _grid_values(spec: dict[str, Any], points: int) -> list[Any]:
    if "options" in spec:
        return list(spec["options"])
    lo, hi = spec["range"]
    values = np.linspace(lo, hi, points)
    if spec.get("type") == "randint":
        return sorted({int(round(v)) for v in values})
    return [round(float(v), _DECIMALS) for v in values]


def _key(params: Params) -> str:
    return json.dumps(params, sort_keys=True)


def _valid(base: TrackerConfig, params: Params) -> bool:
    """Whether the parameters make a valid configuration (e.g. low <= high threshold)."""
    try:
        base.replace(**params)
    except ConfigError:
        return False
    return True


def plan_trials(
    base: TrackerConfig,
    space: dict[str, dict[str, Any]],
    n_trials: int,
    *,
    grid: bool = False,
    grid_points: int = 3,
    seed: int = 0,
) -> list[Params]:
    """`n_trials` distinct valid parameter sets; the first is `base`'s own values.

    Random search draws each key independently (the same seed gives the same plan, and a
    longer plan starts with the shorter one). A grid larger than `n_trials` is sampled
    without replacement, in random order.
    """
    _check_counts(n_trials, grid_points, seed)
    default = {k: _plain(base.value(k)) for k in space}
    plan, seen = [default], {_key(default)}
    rng = np.random.default_rng(seed)
    if grid:
        axes = [_grid_values(spec, grid_points) for spec in space.values()]
        sizes = [len(a) for a in axes]
        total = math.prod(sizes)  # an exact integer: counting builds no point
        if total > MAX_GRID:
            raise ConfigError(
                f"--grid: {' x '.join(map(str, sizes))} = {total:.3g} points, above the "
                f"{MAX_GRID:,} a grid may have; give fewer --grid-points or --params"
            )
        # a large grid: a random subset of its points, with room for invalid ones
        order: Iterable[int] = (
            range(total) if total <= 4 * n_trials else rng.choice(total, 4 * n_trials, False)
        )
        for index in order:
            params = dict(zip(space, _grid_point(axes, int(index)), strict=True))
            if len(plan) >= n_trials:
                break
            if _key(params) not in seen and _valid(base, params):
                plan.append(params)
                seen.add(_key(params))
        return plan
    for _ in range(100 * n_trials):
        if len(plan) >= n_trials:
            break
        params = {k: _sample(spec, rng) for k, spec in space.items()}
        if _key(params) not in seen and _valid(base, params):
            plan.append(params)
            seen.add(_key(params))
    return plan


def _check_counts(n_trials: int, grid_points: int, seed: int) -> None:
    """The search's sizes and seed in range: the plan's work grows with them."""
    for what, value, low, high in (
        ("--trials", n_trials, 1, MAX_TRIALS),
        ("--grid-points", grid_points, 2, MAX_GRID_POINTS),
    ):
        if not (isinstance(value, int) and low <= value <= high):
            raise ConfigError(f"{what} must be an integer in [{low}, {high}], got {value!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ConfigError(f"--seed must be a non-negative integer, got {seed!r}")


def _grid_point(axes: list[list[Any]], index: int) -> list[Any]:
    """The `index`-th point of the product of `axes` (mixed-radix digits, last axis fastest)."""
    point = []
    for axis in reversed(axes):
        index, digit = divmod(index, len(axis))
        point.append(axis[digit])
    return point[::-1]


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


# --------------------------------------------------------------------------- trials store


def _is_trial(record: Any) -> bool:
    """Whether a trial log line holds what scored() and the best-trial search read."""
    if not isinstance(record, dict) or not isinstance(record.get("params"), dict):
        return False
    if record.get("status") == "ok":
        return isinstance(record.get("metrics"), dict)
    return record.get("status") == "failed"


class TrialStore:
    """OUT/trials.jsonl: one JSON line per finished trial, rewritten atomically on each append.

    Every line carries the search it belongs to (preset, embedder, dataset), so a rerun with
    the same search skips trials already scored and a different search is refused.
    """

    def __init__(self, path: Path, search: dict[str, Any]) -> None:
        self.path = path
        self.search = search
        self.records: list[dict[str, Any]] = []
        if path.is_file():
            for n, line in enumerate(read_text(path, "trial log").splitlines(), 1):
                if not line.strip():
                    continue
                try:
                    record = json.loads(line)
                except ValueError:
                    raise InputError(path, "not a JSON line of a trial", line=n) from None
                if not _is_trial(record):  # a hand-edited line would fail later, mid-run
                    raise InputError(path, "not a trial record (params, status)", line=n)
                if record.get("search") != search:
                    raise ConfigError(
                        f"{path} holds trials of another search ({record.get('search')}); "
                        "use another --out"
                    )
                self.records.append(record)

    def scored(self) -> dict[str, dict[str, Any]]:
        """Successful trials by their parameters."""
        return {_key(r["params"]): r for r in self.records if r["status"] == "ok"}

    def append(self, record: dict[str, Any]) -> None:
        self.records.append({**record, "search": self.search})
        text = "".join(json.dumps(r) + "\n" for r in self.records)
        atomic_write_text(self.path, text)


# --------------------------------------------------------------------------- tasks


@as_task_error
def feature_task(seq_dir: str, embedder: str, cache: str) -> str:
    """Write the features of a sequence's det.txt rows to `cache` (.npy) unless it exists."""
    cache_features(cache, lambda: embed_features(seq_dir, TrackOptions(embedder=embedder)))
    return cache


@as_task_error
def run_trial(
    dataset: str, seqs: list[str], config: TrackerConfig, features: dict[str, str] | None
) -> dict[str, float | int]:
    """Track every sequence with `config` (and cached features) and score them together."""
    root = Path(dataset)
    with tempfile.TemporaryDirectory(prefix="croptrack-trial-") as tmp:
        for seq in seqs:
            feats = None
            if features is not None:
                n_rows = len(read_det(root / seq / "det" / "det.txt"))
                feats = read_features(features[seq], n_rows)
            rows = track_sequence(root / seq, config, features=feats)
            write_results(Path(tmp) / f"{seq}.txt", rows)
        return evaluate(root, tmp, seqs)[COMBINED]


# --------------------------------------------------------------------------- the search


@dataclass(frozen=True)
class TuneResult:
    """The default (trial 0) and best trials, all scored trials, and the written best YAML."""

    default: dict[str, Any]
    best: dict[str, Any]
    trials: list[dict[str, Any]]
    best_yaml: Path
    metric: str


def better(metric: str, a: float, b: float) -> bool:
    """Whether score `a` beats `b` on `metric` (IDsw, Frag: lower is better)."""
    return a < b if metric in LOWER_IS_BETTER else a > b


@dataclass(frozen=True)
class Search:
    """A checked search, ready to run: everything `run_search` needs, made before a cluster
    starts so that a bad option or output folder is refused before any work."""

    dataset: Path
    out: Path
    seqs: list[str]
    base: TrackerConfig
    plan: list[Params]
    store: TrialStore
    embedder: str
    metric: str
    preset: str
    overrides: Params


def plan_search(
    dataset: str | Path,
    out: str | Path,
    *,
    preset: str = "croptrack",
    metric: str = "HOTA",
    n_trials: int = 20,
    grid: bool = False,
    grid_points: int = 3,
    seed: int = 0,
    params: list[str] | None = None,
    embedder: str = "none",
    overrides: Params | None = None,
) -> Search:
    """Check a search and plan its trials (see `run_tune`); writes only OUT/croptrack.json.

    OUT (not inside the dataset) holds what this search wrote, listed in OUT/croptrack.json: a
    rerun of the same search resumes it, a file croptrack did not write there is refused.
    """
    if metric not in METRIC_KEYS:
        raise ConfigError(f"unknown metric {metric!r}; choose one of {', '.join(METRIC_KEYS)}")
    dataset, out = Path(dataset).resolve(), Path(out).resolve()
    seqs = [p.name for p in find_sequences(dataset)]
    overrides = {config_key(k): v for k, v in (overrides or {}).items()}
    base = TrackerConfig.preset(preset).replace(**overrides)
    space = _unfixed(tuning_space(preset, params), overrides, searched=params is not None)
    plan = plan_trials(base, space, n_trials, grid=grid, grid_points=grid_points, seed=seed)
    if base.appearance_metric == "none":
        embedder = "none"
    search = {"preset": preset, "embedder": embedder, "dataset": str(dataset), "seqs": seqs}
    if overrides:  # only then: trials.jsonl written before --set existed still resume
        search["set"] = overrides
    # a rerun of the same search resumes its own files; a user's file of their names is refused
    names = [TRIALS, BEST, FEATURES, RECORD]
    claim(out, names, inputs=[dataset], recorded=read_record(out / RECORD), overwrite=True)
    store = TrialStore(out / TRIALS, search)  # another search's trials: refused here
    out.mkdir(parents=True, exist_ok=True)
    write_record(out, "tune", names)
    return Search(dataset, out, seqs, base, plan, store, embedder, metric, preset, overrides)


def run_tune(client: Client, dataset: str | Path, out: str | Path, **kw: Any) -> TuneResult:
    """Score the planned trials not yet in OUT/trials.jsonl; write the best as OUT/best.yaml.

    `kw` are `plan_search`'s (preset, metric, n_trials, grid, grid_points, seed, params,
    embedder, overrides) and `progress`. `overrides` (`--set`) fix parameters of the preset:
    they are not searched. A preset without appearance (bytetrack) embeds nothing, whatever
    `embedder` says.
    """
    progress = kw.pop("progress", True)
    return run_search(client, plan_search(dataset, out, **kw), progress=progress)


def run_search(client: Client, search: Search, *, progress: bool = True) -> TuneResult:
    """Run a planned search (`plan_search`) on `client`: features, then the trials not scored."""
    store, plan, metric = search.store, search.plan, search.metric
    features = _features(client, search.dataset, search.seqs, search.embedder, search.out, progress)

    scored = store.scored()
    futures = {}
    for trial, p in enumerate(plan):
        if _key(p) not in scored:
            config = search.base.replace(**p)
            args = (str(search.dataset), search.seqs, config, features)
            fut = client.submit(run_trial, *args, pure=False)
            futures[fut] = (trial, p, time.perf_counter())
    _record_trials(store, futures, progress)

    scored = store.scored()
    trials = [scored[_key(p)] for p in plan if _key(p) in scored]
    if _key(plan[0]) not in scored:
        failed = [r for r in store.records if r["params"] == plan[0]]
        raise ConfigError(f"the default configuration failed: {failed[-1].get('error')}")
    best = trials[0]
    for r in trials[1:]:
        if better(metric, r["metrics"][metric], best["metrics"][metric]):
            best = r
    best_yaml = search.out / BEST
    write_best(best_yaml, search.preset, {**search.overrides, **best["params"]})
    return TuneResult(trials[0], best, trials, best_yaml, metric)


def _record_trials(
    store: TrialStore, futures: dict[Any, tuple[int, Params, float]], progress: bool
) -> None:
    """Append each submitted trial's outcome (metrics, or its error) to the store as it ends."""
    for fut in completed(futures, total=len(futures), desc="trials", progress=progress):
        trial, p, started = futures[fut]
        record: dict[str, Any] = {"trial": trial, "params": p}
        try:
            record.update(status="ok", metrics=fut.result())
        except Exception as exc:
            record.update(status="failed", error=str(exc))
        record["seconds"] = round(time.perf_counter() - started, 3)
        store.append(record)
        fut.release()


def _unfixed(
    space: dict[str, dict[str, Any]], fixed: Params, *, searched: bool
) -> dict[str, dict[str, Any]]:
    """`space` without the keys `--set` fixes; naming one in --params too is a contradiction."""
    both = [k for k in space if k in fixed]
    if both and searched:
        raise ConfigError(f"--set fixes {', '.join(both)}; it cannot be searched (--params) too")
    left = {k: v for k, v in space.items() if k not in fixed}
    if space and not left:
        raise ConfigError("--set fixes every tunable parameter: nothing is left to search")
    return left


def write_best(path: Path, preset: str, params: Params) -> None:
    """best.yaml: the preset and the parameters tuning chose or was given, nothing else, so it
    reads as what tuning found (and later preset defaults still apply to the rest); keys in
    their sections, as a configuration file has them."""
    nested: dict[str, Any] = {"preset": preset}
    for key, value in params.items():
        section, _, sub = key.partition(".")
        if sub:
            nested.setdefault(section, {})[sub] = value
        else:
            nested[key] = value
    atomic_write_text(path, yaml.safe_dump(nested, sort_keys=False))


def _features(
    client: Client, dataset: Path, seqs: list[str], embedder: str, out: Path, progress: bool
) -> dict[str, str] | None:
    """Feature .npy of each sequence: the one beside its det.txt for `precomputed` (features
    already stored, nothing to compute), else computed once into OUT/features/."""
    if embedder == "none":
        return None
    if embedder == "precomputed":
        return {s: str(features_file(dataset / s / "det" / "det.txt")) for s in seqs}
    bare = [s for s in seqs if not has_images(dataset / s)]
    if bare:  # detections-only data: say so before any task, not as a worker's traceback
        raise ConfigError(
            f"{dataset / bare[0]}: no images to embed ({len(bare)} of {len(seqs)} sequences); "
            "give --embedder none to tune motion only"
        )
    folder = out / FEATURES / re.sub(r"[^A-Za-z0-9_.-]+", "_", embedder)

    def cached(seq: str) -> Path:  # keyed on det.txt and the model file's bytes
        return features_cache_file(folder, dataset / seq / "det" / "det.txt", embedder)

    futures = {
        client.submit(feature_task, str(dataset / s), embedder, str(cached(s))): s for s in seqs
    }
    paths = {}
    for fut in completed(futures, total=len(futures), desc="features", progress=progress):
        try:
            paths[futures[fut]] = fut.result()
        except TaskError as exc:
            raise ConfigError(f"features of {futures[fut]}: {exc}") from None
    return paths
