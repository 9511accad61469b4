"""`croptrack experiment`: the four experiments end to end on a tiny rendered set, numbers
from TrackEval, feature cache reuse, the report, and the external-tracker adapters."""

from __future__ import annotations

import ast
import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import croptrack.experiments
from croptrack import TrackerConfig
from croptrack.association import iou_distance
from croptrack.cli import app
from croptrack.counting import ObjectCounter
from croptrack.data.synth import render_split
from croptrack.eval import COMBINED, DEFAULT_MIN_TRACK_LENGTH, evaluate, evaluate_arrays
from croptrack.eval.counting import count_sequences
from croptrack.experiments.ablation import ASSOCIATION, LADDER
from croptrack.experiments.adapters import EXTERNAL, External
from croptrack.experiments.report import TABLE_KEYS
from croptrack.experiments.sequences import (
    cached_features,
    feature_path,
    frames_note,
    run_sequence,
    run_trackers,
)
from croptrack.experiments.trackers import SequenceContext
from croptrack.io.mot import read_det, read_gt, read_results, tlwh_to_xyxy, write_det, write_results
from croptrack.io.source import open_source
from croptrack.loop import FrameResult, frame_detections, results_rows
from croptrack.pipeline import NO_TRACKS, track_sequence
from croptrack.tracker import CropTrack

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
            if key not in ("CountErr", "double", "missed"):
                assert float(row[key]) == pytest.approx(combined[key])
        seqs = ["cotton-00", "cotton-01"]
        counts = count_sequences(data, results, seqs, DEFAULT_MIN_TRACK_LENGTH)
        for key in ("CountErr", "double", "missed"):
            assert float(row[key]) == pytest.approx(counts[COMBINED][key])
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
    summary = json.loads((out / "summary.json").read_text())
    assert summary["features_computed"] == 2
    assert summary["notes"][0].startswith("Frames: yes (2 of 2 sequences have images)")
    assert "Frames: yes" in (out / "table.md").read_text()
    _invoke(*args, "--trackers", "croptrack", "--overwrite")  # the earlier run replaced
    assert json.loads((out / "summary.json").read_text())["features_computed"] == 0
    assert [p.stat().st_mtime_ns for p in cached] == mtimes


def test_compare_notes_the_objects_no_detection_covers(data: Path, tmp_path: Path) -> None:
    # every true object of the rendered set has a box (no note); then every box on one object
    # of cotton-00 (IoU > 0.5 with it in its frame) is removed: 1 of the 31 + 28 unseen
    root = tmp_path / "data"
    shutil.copytree(data, root)
    seq = root / "cotton-00"
    gt, det = read_gt(seq / "gt" / "gt.txt"), read_det(seq / "det" / "det.txt")
    target = gt[gt[:, 1] == gt[0, 1]]
    on = np.zeros(len(det), bool)
    for row in target:
        here = det[:, 0] == row[0]
        iou = 1.0 - iou_distance(tlwh_to_xyxy(det[here, 2:6]), tlwh_to_xyxy(row[None, 2:6]))
        on[np.flatnonzero(here)[iou[:, 0] > 0.5]] = True
    _invoke("compare", data, "-o", tmp_path / "a", "--trackers", "bytetrack", "--embedder", "none")
    assert not any(
        "no detection" in n for n in json.loads((tmp_path / "a/summary.json").read_text())["notes"]
    )
    write_det(seq / "det" / "det.txt", det[~on])
    out = tmp_path / "b"
    _invoke("compare", root, "-o", out, "--trackers", "bytetrack", "--embedder", "none")
    note = "1 of the 59 true objects (1.7 %) have no detection (IoU > 0.5) in any frame"
    assert any(n.startswith(note) for n in json.loads((out / "summary.json").read_text())["notes"])
    assert note in (out / "table.md").read_text()


def test_compare_passes_counting_thresholds_to_the_counting_stage(
    data: Path, tmp_path: Path
) -> None:
    # every score rule at 1 (the rendered detector scores below 1): the counted row counts
    # nothing (CountErr 1, every object missed) while the tracks' row stays the default's
    ones = [f"--set=counting.{k}=1" for k in ("min_score", "strong_score", "new_score")]
    common = ("--trackers", "default", "--embedder", "none")
    _invoke("compare", data, "-o", tmp_path / "ones", *common, *ones)
    _invoke("compare", data, "-o", tmp_path / "plain", *common)
    ones, plain = (_table(tmp_path / d) for d in ("ones", "plain"))
    assert ones[0]["HOTA"] == plain[0]["HOTA"]  # the tracks: the same
    assert float(ones[1]["CountErr"]) == 1.0 and float(plain[1]["CountErr"]) < 0.5
    assert int(ones[1]["missed"]) > 0 and int(ones[1]["double"]) == 0
    result = runner.invoke(
        app, ["experiment", "compare", str(data), "-o", str(tmp_path / "bad"), *common,
              "--set", "counting.max_gap=0"],
    )  # fmt: skip
    assert result.exit_code == 2 and "counting.max_gap must be a number > 0" in result.output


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
        (lv, t) for lv in "ABCD" for t in ("default", "croptrack", "bytetrack")
    ]
    assert (out / "noise.png").stat().st_size > 0
    level_a = out / "level-A"
    scores = evaluate(level_a / "data", level_a / "results" / "bytetrack")[COMBINED]
    assert float(rows[2]["HOTA"]) == pytest.approx(scores["HOTA"])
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
        app, ["experiment", "ablation", str(data), "-o", str(out), "--set", "k1=-1", "--overwrite"]
    )
    assert result.exit_code == 2 and "k1 must be in" in result.output
    assert (out / "results" / "greedy" / "cotton-00.txt").is_file()  # refused: nothing removed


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


def test_runner_and_track_sequence_are_one_loop(tmp_path: Path) -> None:
    """The experiment runner and `track_sequence` give byte-identical result files."""
    (seq,) = render_split(
        "cotton", tmp_path / "d", n_sequences=1, seed=0, n_frames=30, width=320, height=180
    )
    names = ["bytetrack", "croptrack"]
    run = run_sequence(seq, names, "hsv", tmp_path / "cache", tmp_path / "res")
    assert run.images and run.frames == 30 and set(run.seconds) == set(names)
    features, computed = cached_features(seq, "hsv", tmp_path / "cache")
    assert features is not None and not computed  # the runner cached them
    for name in names:
        expected = tmp_path / "expected" / f"{name}.txt"
        write_results(expected, track_sequence(seq, TrackerConfig.preset(name), features=features))
        got = tmp_path / "res" / name / f"{seq.name}.txt"
        assert got.read_bytes() == expected.read_bytes(), name


def test_the_live_front_door_is_update_frame_by_frame(tmp_path: Path) -> None:
    """`default@live` in a compare run is `CropTrack.update` alone, frame by frame: its result
    file is byte for byte that of a hand-written loop of update() calls, and differs from the
    held-back `default` (an id from its second match, no rows written back); its counted file
    is that loop's ObjectCounter, fed the detections and the frames."""
    (seq,) = render_split(
        "cotton", tmp_path / "d", n_sequences=1, seed=0, n_frames=30, width=320, height=180
    )
    both = ["default", "default@live"]
    run_sequence(seq, both, "hsv", tmp_path / "c", tmp_path / "res", staged=both)
    features, _ = cached_features(seq, "hsv", tmp_path / "c")
    src = open_source(seq, images=True)
    tracker = CropTrack(TrackerConfig().replace(frame_rate=src.fps))
    counter = ObjectCounter(frame_rate=src.fps)
    results = []
    with src.frames as frames:  # update() by hand, frame by frame
        steps = frame_detections(src.det, src.n_frames)
        for (f, image), (_, dets, rows) in zip(frames, steps, strict=True):
            out = tracker.update(dets, features=features[rows], frame=image)
            results.append(FrameResult(f, out))
            counter.update(out, dets, f, image)
    write_results(tmp_path / "loop.txt", results_rows(results))
    live = (tmp_path / "res" / "default@live" / f"{seq.name}.txt").read_bytes()
    assert live == (tmp_path / "loop.txt").read_bytes()
    assert live != (tmp_path / "res" / "default" / f"{seq.name}.txt").read_bytes()
    write_results(tmp_path / "counted.txt", counter.objects())
    counted = (tmp_path / "res" / "default@live.counted" / f"{seq.name}.txt").read_bytes()
    assert counted == (tmp_path / "counted.txt").read_bytes()
    assert counter.total == len(np.unique(read_results(tmp_path / "counted.txt")[:, 1])) > 0


class _Echo:
    """A peer tracker through the protocol: every detection is its own track, id = row + 1."""

    def __init__(self, ctx: SequenceContext, log: list) -> None:
        self.ctx, self.log = ctx, log

    def update(self, dets, features=None, frame=None):
        self.log.append(("update", None if frame is None else frame.shape, features is None))
        if not len(dets):
            return NO_TRACKS
        ids, unknown = np.arange(1, len(dets) + 1), -np.ones(len(dets))
        return np.column_stack([dets[:, :4], ids, dets[:, 4], dets[:, 5], unknown])

    def reset(self) -> None:
        self.log.append(("reset",))


@pytest.fixture
def echo(monkeypatch: pytest.MonkeyPatch) -> tuple[list, list]:
    contexts: list[SequenceContext] = []
    log: list = []

    def build(ctx: SequenceContext) -> _Echo:
        contexts.append(ctx)
        return _Echo(ctx, log)

    monkeypatch.setitem(EXTERNAL, "fake:echo", External("numpy", False, build, cmc=True))
    return contexts, log


def test_a_peer_tracker_runs_through_the_same_loop(echo, data: Path, tmp_path: Path) -> None:
    contexts, log = echo
    seq = data / "cotton-00"
    run = run_sequence(seq, ["fake:echo", "bytetrack"], "hsv", tmp_path / "c", tmp_path / "res")
    (ctx,) = contexts
    assert ctx.frames and not ctx.features and (ctx.width, ctx.height) == (320, 192)
    assert log[0] == ("reset",) and len(log) == 21  # reset once, then 20 frames
    assert all(entry == ("update", (192, 320, 3), True) for entry in log[1:])
    assert run.seconds["fake:echo"] > 0
    # Rows written by the runner's one conversion: the detections themselves, frame by frame.
    rows = read_results(tmp_path / "res" / "fake-echo" / "cotton-00.txt")
    det = read_det(seq / "det" / "det.txt")
    np.testing.assert_allclose(rows[:, [0, 2, 3, 4, 5]], det[:, [0, 2, 3, 4, 5]], atol=0.01)
    assert rows[:, 1].min() == 1


def test_no_frames_without_images(echo, tmp_path: Path) -> None:
    contexts, log = echo
    (seq,) = render_split("cotton", tmp_path / "d", n_sequences=1, seed=0, n_frames=5, images=False)
    run = run_sequence(seq, ["fake:echo"], "none", tmp_path / "c", tmp_path / "res")
    assert not run.images and not contexts[0].frames
    assert all(entry[1] is None for entry in log[1:]) and len(log) == 6
    assert frames_note(["fake:echo", "bytetrack"], 0, 1) == (
        "Frames: no (detections only); camera-motion compensation off for fake:echo."
    )
    assert frames_note(["fake:echo"], 1, 2).startswith("Frames: on 1 of 2 sequences")
    assert frames_note(["bytetrack"], 2, 2) == "Frames: yes (2 of 2 sequences have images)."


def test_importing_the_adapters_alone_works_and_modules_form_no_cycle() -> None:
    code = "import croptrack.experiments.adapters as a; print(len(a.EXTERNAL))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    # Within croptrack.experiments, module-level imports form no cycle (adapters <-> sequences
    # used to import each other).
    package = Path(croptrack.experiments.__file__).parent
    graph = {p.stem: _experiment_imports(p) for p in package.glob("*.py")}
    assert "sequences" not in graph["adapters"] and "adapters" in graph["sequences"]
    seen: dict[str, int] = {}

    def visit(node: str) -> None:
        seen[node] = 1
        for nxt in graph.get(node, ()):
            assert seen.get(nxt) != 1, f"import cycle through {node} -> {nxt}"
            if nxt not in seen:
                visit(nxt)
        seen[node] = 2

    for node in graph:
        if node not in seen:
            visit(node)


def _experiment_imports(path: Path) -> set[str]:
    """Sibling modules of croptrack.experiments that `path` imports (anywhere in the file)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            parts = node.module.split(".")
            if parts[:2] == ["croptrack", "experiments"] and len(parts) > 2:
                out.add(parts[2])
    out.discard("__init__")
    return out


def test_importing_and_plotting_leave_the_matplotlib_backend_alone(tmp_path: Path) -> None:
    """A notebook's backend stays as it was: neither `import croptrack.experiments` nor drawing
    a report plot to a file switches it (the plots render with their figure's own canvas)."""
    code = (
        "import sys, matplotlib\n"
        "import croptrack.experiments\n"
        "from croptrack.experiments.report import bubble_plot, noise_plot\n"
        "after_import = matplotlib.get_backend()\n"
        "row = {'tracker': 't', 'level': 0, 'HOTA': 50.0, 'MOTA': 1.0, 'AssA': 40.0,\n"
        "       'IDP': 60.0, 'IDF1': 55.0, 'IDsw': 3, 'Frag': 2}\n"
        "bubble_plot([row], sys.argv[1] + '/b.png', 'bubbles')\n"
        "noise_plot([row, {**row, 'level': 1}], sys.argv[1] + '/n.png', 'noise')\n"
        "print(after_import, matplotlib.get_backend())\n"
    )
    env = {**os.environ, "MPLBACKEND": "svg"}
    done = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["svg", "svg"]
    assert (tmp_path / "b.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "n.png").read_bytes()[:4] == b"\x89PNG"
