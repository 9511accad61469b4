"""`croptrack tune`: trials planned from the preset's search space, scored on Dask, resumable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from croptrack.batch.tune import plan_trials, tuning_space
from croptrack.cli import app
from croptrack.config import TrackerConfig
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError
from croptrack.eval import COMBINED, evaluate
from croptrack.io import write_results
from croptrack.pipeline import track_sequence

LOCAL = ["--workers", "2", "--no-processes", "--no-progress"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tune") / "set"
    for i in range(2):
        render_sequence("cotton", root, n_frames=30, width=320, height=192, seed=20 + i)
    return root


def _tune(*args: str | Path):
    return CliRunner().invoke(app, ["tune", *map(str, args), *LOCAL])


def _hota(dataset: Path, config: TrackerConfig, tmp: Path) -> float:
    for seq in ("cotton-20", "cotton-21"):
        write_results(tmp / f"{seq}.txt", track_sequence(dataset / seq, config))
    return evaluate(dataset, tmp)[COMBINED]["HOTA"]


def test_tune_finds_at_least_the_default_and_writes_it(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "tune"
    result = _tune(dataset, "--out", out, "--trials", 8, "--seed", 1, "--embedder", "none")
    assert result.exit_code == 0, result.output
    trials = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert len(trials) == 8 and all(t["status"] == "ok" for t in trials)
    default = next(t for t in trials if t["trial"] == 0)
    best = max(t["metrics"]["HOTA"] for t in trials)
    assert best >= default["metrics"]["HOTA"]
    assert f"HOTA {best:.3f}" in result.output
    config = TrackerConfig.from_yaml(out / "best.yaml")
    (tmp_path / "res").mkdir()
    assert _hota(dataset, config, tmp_path / "res") == pytest.approx(best)
    # A rerun scores nothing again.
    again = _tune(dataset, "--out", out, "--trials", 8, "--seed", 1, "--embedder", "none")
    assert again.exit_code == 0 and len((out / "trials.jsonl").read_text().splitlines()) == 8


def test_tune_with_an_embedder_caches_features(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "tune"
    args = ["--trials", 3, "--grid", "--params", "appearance_weight", "--embedder", "hsv"]
    result = _tune(dataset, "--out", out, "--metric", "IDF1", *args)
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in (out / "features" / "hsv").iterdir())  # <seq>-hsv-<key>.npy
    assert [n.partition("-hsv-")[0] for n in names] == ["cotton-20", "cotton-21"]
    trials = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    default = TrackerConfig().appearance_weight  # trial 0 is the default configuration
    assert [t["params"] for t in trials if t["trial"] == 0] == [{"appearance.weight": default}]
    assert len(trials) == 3
    other = _tune(dataset, "--out", out, "--embedder", "none", "--trials", 2)
    assert other.exit_code == 2 and "another search" in other.output


def test_plan_starts_with_the_default_and_is_valid_and_repeatable() -> None:
    base = TrackerConfig.preset("croptrack")
    space = tuning_space("croptrack")
    plan = plan_trials(base, space, 25, seed=3)
    assert plan[0] == {k: base.value(k) for k in space}
    assert len({json.dumps(p, sort_keys=True) for p in plan}) == 25
    for p in plan:
        base.replace(**p)  # every planned configuration is valid
        k1 = space["appearance.k1"]["range"]
        assert k1[0] <= p["appearance.k1"] <= k1[1]
    assert plan_trials(base, space, 10, seed=3) == plan[:10]
    grid = plan_trials(base, tuning_space("croptrack", ["nsa", "k2"]), 100, grid=True)
    assert len(grid) == 2 * 3  # 2 options x 3 points; the default (nsa paper, k2 6) is one
    with pytest.raises(ConfigError, match="not tunable"):
        tuning_space("croptrack", ["frame_rate"])
