"""`croptrack experiment`: the four experiments end to end on a tiny rendered set, numbers
from TrackEval, feature cache reuse, the report, and the external-tracker adapters."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack import TrackerConfig
from croptrack.cli import app
from croptrack.data.synth import render_split
from croptrack.eval import COMBINED, evaluate, evaluate_arrays
from croptrack.experiments.ablation import ASSOCIATION, LADDER
from croptrack.experiments.adapters import EXTERNAL
from croptrack.experiments.report import TABLE_KEYS
from croptrack.experiments.runner import feature_path, run_sequence, run_trackers
from croptrack.io.mot import read_gt, read_results
from croptrack.pipeline import track_sequence

runner = CliRunner()


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("bench")
    render_split("cotton", root, n_sequences=2, seed=0, width=320, height=192, n_frames=20)
    return root


def _invoke(*args: str | Path) -> None:
    result = runner.invoke(app, ["experiment", *map(str, args)])
    assert result.exit_code == 0, result.output


def _table(out: Path) -> list[dict[str, str]]:
    with open(out / "table.csv") as fh:
        return list(csv.DictReader(fh))


def test_compare_table_comes_from_trackeval_and_features_are_cached(
    data: Path, tmp_path: Path
) -> None:
    out, cache = tmp_path / "run", tmp_path / "cache"
    names = ["croptrack", "bytetrack"]
    args = ("compare", data, "-o", out, "--embedder", "hsv", "--cache", cache)
    _invoke(*args, "--trackers", ",".join(names))
    rows = _table(out)
    assert [r["tracker"] for r in rows] == names
    assert list(rows[0]) == ["tracker", *TABLE_KEYS, "ms/frame"]
    assert (out / "bubble.png").stat().st_size > 0
    for row in rows:
        results = out / "results" / row["tracker"]
        combined = evaluate(data, results)[COMBINED]
        for key in TABLE_KEYS:
            assert float(row[key]) == pytest.approx(combined[key])
        seq = data / "cotton-00"
        single = evaluate_arrays(
            read_gt(seq / "gt" / "gt.txt"),
            read_results(results / "cotton-00.txt"),
            name="cotton-00",
            num_frames=20,
        )
        run = json.loads((out / "run.json").read_text())
        assert run["scores"][row["tracker"]]["cotton-00"] == pytest.approx(single["cotton-00"])
    cached = [feature_path(cache, s, "hsv") for s in (data / "cotton-00", data / "cotton-01")]
    mtimes = [p.stat().st_mtime_ns for p in cached]
    assert json.loads((out / "summary.json").read_text())["features_computed"] == 2
    _invoke(*args, "--trackers", "croptrack")
    assert json.loads((out / "summary.json").read_text())["features_computed"] == 0
    assert [p.stat().st_mtime_ns for p in cached] == mtimes


def test_ablation_and_association(data: Path, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    _invoke("ablation", data, "-o", tmp_path / "abl", "--embedder", "hsv", "--cache", cache)
    assert [r["tracker"] for r in _table(tmp_path / "abl")] == list(LADDER)
    _invoke("association", data, "-o", tmp_path / "asc", "--embedder", "hsv", "--cache", cache)
    assert [r["tracker"] for r in _table(tmp_path / "asc")] == list(ASSOCIATION)


def test_noise_levels_and_report(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "noise"
    _invoke("noise", data, "-o", out, "--embedder", "none", "--cache", tmp_path / "c")
    rows = _table(out)
    assert [(r["level"], r["tracker"]) for r in rows] == [
        (lv, t) for lv in "ABCD" for t in ("croptrack", "bytetrack")
    ]
    assert (out / "noise.png").stat().st_size > 0
    level_a = out / "level-A"
    scores = evaluate(level_a / "data", level_a / "results" / "bytetrack")[COMBINED]
    assert float(rows[1]["HOTA"]) == pytest.approx(scores["HOTA"])
    md, images = tmp_path / "docs" / "results.md", tmp_path / "docs" / "images"
    _invoke("report", out, "-o", md, "--images", images)
    text = md.read_text()
    assert "croptrack vs bytetrack" in text and "images/results-noise.png" in text
    assert (images / "results-noise.png").is_file()


def test_jobs_run_on_dask_with_the_same_numbers(data: Path, tmp_path: Path) -> None:
    seqs = sorted(p for p in data.iterdir() if p.is_dir())
    kw = {"embedder": "none", "cache": tmp_path / "c"}
    serial = run_trackers(seqs, ["bytetrack"], out=tmp_path / "a", jobs=1, **kw)
    parallel = run_trackers(seqs, ["bytetrack"], out=tmp_path / "b", jobs=2, **kw)
    assert parallel.scores == serial.scores


def test_set_overrides_every_preset_of_the_run(data: Path, tmp_path: Path) -> None:
    out, cache = tmp_path / "run", tmp_path / "cache"
    _invoke(
        "compare", data, "-o", out, "--embedder", "hsv", "--cache", cache,
        "--trackers", "croptrack,greedy", "--set", "appearance_metric=none",
    )  # fmt: skip
    # Motion only now: no features were needed, and each preset ran with the override.
    assert json.loads((out / "summary.json").read_text())["features_computed"] == 0
    seq = data / "cotton-00"
    for name in ("croptrack", "greedy"):
        config = TrackerConfig.preset(name).replace(appearance_metric="none")
        expected = track_sequence(seq, config)
        got = read_results(out / "results" / name / "cotton-00.txt")
        np.testing.assert_allclose(got[:, :6], expected[:, :6], atol=0.01)
    result = runner.invoke(
        app, ["experiment", "ablation", str(data), "-o", str(out), "--set", "k1=-1"]
    )
    assert result.exit_code == 2 and "k1 must be in" in result.output


def test_unknown_tracker_is_a_user_error(data: Path, tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["experiment", "compare", str(data), "-o", str(tmp_path), "--trackers", "nope"]
    )
    assert result.exit_code == 2 and "unknown tracker" in result.output


@pytest.mark.parametrize("name", list(EXTERNAL))
def test_external_adapter(name: str, data: Path, tmp_path: Path) -> None:
    if importlib.util.find_spec(EXTERNAL[name].package) is None:
        pytest.skip(f"{EXTERNAL[name].package} not installed")
    seq = data / "cotton-00"
    run = run_sequence(seq, [name], "hsv", tmp_path / "cache", tmp_path / "res")
    assert run.frames == 20
    rows = read_results(tmp_path / "res" / name.replace(":", "-") / "cotton-00.txt")
    assert len(rows) and np.all(rows[:, 1] >= 1)
    hota = evaluate_arrays(read_gt(seq / "gt" / "gt.txt"), rows, num_frames=20)[COMBINED]["HOTA"]
    assert hota > 30
