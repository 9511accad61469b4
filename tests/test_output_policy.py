"""Issue 25, item 1: one output policy for every command that writes (croptrack.outputs).

Every refused run is checked to leave every file of the tmp tree as it was (hashes), and
every accepted one to change nothing outside its output folder. SIGTERM is tested on a real
`croptrack track` process: the frames tracked so far are kept, as with Ctrl-C.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

from croptrack.batch.tune import MAX_GRID, plan_trials, tuning_space
from croptrack.cli import app
from croptrack.config import TrackerConfig
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError
from croptrack.io.mot import read_det, read_results
from croptrack.outputs import RECORD, check_name, claim, remove

N_FRAMES = 6
FAST = ["--embedder", "hsv", "--no-video", "--no-progress"]
THREADS = ["--no-processes", "--workers", "1"]


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small rendered sequence: img1/, gt/, det/det.txt, seqinfo.ini (never written to)."""
    root = tmp_path_factory.mktemp("policy") / "in"
    return render_sequence("cotton", root, n_frames=N_FRAMES, width=160, height=96, seed=0)


@pytest.fixture
def field(tmp_path: Path, seq: Path) -> Path:
    """tmp/field.mp4 (the sequence's frames) and tmp/field-det.txt beside it."""
    video = tmp_path / "field.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (160, 96))
    for image in sorted((seq / "img1").glob("*.jpg")):
        writer.write(cv2.imread(str(image)))
    writer.release()
    (tmp_path / "field-det.txt").write_bytes((seq / "det" / "det.txt").read_bytes())
    return video


def _hashes(*roots: Path, skip: Path | None = None) -> dict[str, str]:
    """sha256 of every file (and the target of every link) under `roots`, OUT `skip` left out."""
    found = {}
    for root in roots:
        for path in sorted(root.rglob("*")):
            if skip is not None and path.is_relative_to(skip):
                continue
            if path.is_symlink():
                found[str(path)] = "-> " + os.readlink(path)
            elif path.is_file():
                found[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


def _cli(*args: str | Path):
    return CliRunner().invoke(app, list(map(str, args)))


def _refused(result, *words: str) -> str:
    """The one error line of a refused command (exit 2), which says each of `words`."""
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def _refuses_and_keeps(roots: list[Path], args: list, *words: str) -> str:
    """Run a command that must be refused; every file under `roots` is unchanged."""
    before = _hashes(*roots)
    line = _refused(_cli(*args), *words)
    assert _hashes(*roots) == before
    return line


# ----------------------------------------------------------------- names and inputs


@pytest.mark.parametrize("name", ["../x", "/abs/x", "a/b", "", ".", "..", "a\\b"])
def test_an_output_name_is_a_file_name_not_a_path(seq: Path, tmp_path: Path, name: str) -> None:
    out = tmp_path / "out"
    args = ["track", seq, "--out", out, "--name", name, *FAST]
    _refuses_and_keeps([tmp_path, seq.parent], args, "not a path")
    assert not out.exists() and not (tmp_path / "x.txt").exists()


def test_check_name_refuses_nul_and_keeps_plain_names() -> None:
    assert check_name("run-1.v2") == "run-1.v2"
    assert check_name("x" * 200) == "x" * 200
    with pytest.raises(ConfigError, match="not a path"):
        check_name("a\0b")
    with pytest.raises(ConfigError, match="at most 200 bytes, got 201"):
        check_name("x" * 201)


def test_removing_an_earlier_output_never_follows_a_link_into_an_input(
    seq: Path, tmp_path: Path
) -> None:
    level = tmp_path / "run" / "level-A" / "data" / seq.name
    level.mkdir(parents=True)
    (level / "img1").symlink_to(seq / "img1", target_is_directory=True)  # as `noise` links
    before = _hashes(seq.parent)
    remove(tmp_path / "run", ["level-A", "missing.txt"])
    assert not (tmp_path / "run" / "level-A").exists()
    assert _hashes(seq.parent) == before and len(before) > N_FRAMES


def test_track_beside_the_video_never_replaces_it(
    tmp_path: Path, field: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # `croptrack track field.mp4 --out . --overwrite` beside the video: the annotated video
    # would be ./field.mp4, the input itself
    monkeypatch.chdir(tmp_path)
    for extra in ([], ["--overwrite"]):
        args = ["track", "field.mp4", "--dets", "field-det.txt", "--out", ".", *extra]
        line = _refuses_and_keeps(
            [tmp_path], [*args, "--embedder", "hsv", "--no-progress"], "would replace the input"
        )
        assert line == (
            "error: the output field.mp4 would replace the input field.mp4, which this run "
            "reads; choose another --out or --name"
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["field-det.txt", "field.mp4"]


def test_track_beside_the_video_under_another_name_works(tmp_path: Path, field: Path) -> None:
    inputs = _hashes(tmp_path)
    args = ["track", field, "--dets", tmp_path / "field-det.txt", "--out", tmp_path]
    result = _cli(*args, "--name", "tracked", "--embedder", "hsv", "--no-progress")
    assert result.exit_code == 0, result.output
    after = _hashes(tmp_path)
    assert {k: after[k] for k in inputs} == inputs  # the video and det.txt as they were
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outputs"] == [
        "tracked.txt",
        "tracked.mp4",
        "tracked.counted.txt",
        "counts.csv",
        "counts.png",
        "summary.json",
        "report.html",
    ]
    assert set(after) - set(inputs) == {str(tmp_path / n) for n in summary["outputs"]}


def test_a_det_file_named_like_an_output_is_refused(tmp_path: Path, field: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    dets = out / "field.txt"  # the results of field.mp4 would be out/field.txt
    dets.write_bytes((tmp_path / "field-det.txt").read_bytes())
    args = ["track", field, "--dets", dets, "--out", out, "--overwrite", "--no-progress"]
    _refuses_and_keeps([tmp_path], args, "would replace the input", "field.txt")


def test_run_inputs_lists_what_a_run_reads(seq: Path, tmp_path: Path) -> None:
    from croptrack.outputs import run_inputs
    from croptrack.pipeline import TrackOptions, open_source

    config = tmp_path / "mine.yaml"
    config.write_text("preset: default\n")
    model = tmp_path / "model.onnx"
    model.write_bytes(b"")
    options = TrackOptions(config_name=str(config), embedder=f"onnx:{model}?size=64")
    found = run_inputs(seq, open_source(seq), options)
    expected = [seq / "img1", seq / "gt", seq / "seqinfo.ini", seq / "det" / "det.txt"]
    assert {p.resolve() for p in found} == {p.resolve() for p in [*expected, config, model]}


def test_an_output_linked_to_an_input_is_refused(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / f"{seq.name}.txt").symlink_to(seq / "det" / "det.txt")  # resolved: the det.txt
    args = ["track", seq, "--out", out, "--overwrite", *FAST]
    _refuses_and_keeps([tmp_path, seq.parent], args, "would replace the input", "det.txt")


@pytest.mark.parametrize("inside", ["img1", "img1/results"])
def test_out_in_the_image_folder_is_refused(seq: Path, inside: str) -> None:
    out = seq / inside
    args = ["track", seq, "--out", out, *FAST]
    _refuses_and_keeps([seq.parent], args, "the input", "img1", "outside it")
    assert not (seq / "img1" / "results").exists()


def test_out_in_a_plain_image_folder_is_refused(seq: Path, tmp_path: Path) -> None:
    args = ["track", seq / "img1", "--dets", seq / "det" / "det.txt", "--out", seq / "img1"]
    _refuses_and_keeps([seq.parent], [*args, *FAST], "is the input")


def test_out_that_is_a_file_is_one_line(seq: Path, tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("mine\n")
    for command in (
        ["track", seq, *FAST],
        ["batch", seq.parent, *FAST, *THREADS],
        ["synth", "cotton"],
        ["convert", "strawberry", seq / "gt" / "gt.txt"],
        ["demo"],
    ):
        _refuses_and_keeps(
            [tmp_path, seq.parent], [*command, "--out", tmp_path / "afile"], "is a file"
        )


@pytest.mark.parametrize(
    "args",
    [
        ["track", "SEQ", "--no-images", "--width", "20000"],
        ["track", "SEQ", "--fps", "1e9"],
        ["track", "SEQ", "--video-width", "99999"],
        ["track", "SEQ", "--min-track-length", "0"],
        ["batch", "IN", "--workers", "100000"],
        ["demo", "--frames", "1"],
        ["demo", "--seed", "-1"],
        ["synth", "cotton", "--sequences", "0"],
        ["perturb", "SEQ", "--level", "A", "--seed", "-1"],
        ["convert", "strawberry", "GT", "--width", "0"],
        ["experiment", "noise", "IN", "--jobs", "0"],
        ["tune", "IN", "--workers", "0"],
    ],
)
def test_numeric_options_are_checked_before_any_work(
    seq: Path, tmp_path: Path, args: list[str]
) -> None:
    given = {"SEQ": seq, "IN": seq.parent, "GT": seq / "gt" / "gt.txt"}
    out = tmp_path / "out"
    before = _hashes(tmp_path, seq.parent)
    result = _cli(*(given.get(a, a) for a in args), "--out", out)
    assert result.exit_code == 2, result.output
    assert f"Invalid value for '{args[-2]}'" in result.output
    assert not out.exists() and _hashes(tmp_path, seq.parent) == before


# ----------------------------------------------------------------- --overwrite and records


def test_overwrite_replaces_only_what_a_run_recorded(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = _cli("track", seq, "--out", out, *FAST)
    assert first.exit_code == 0, first.output
    args = ["track", seq, "--out", out, *FAST]
    line = _refuses_and_keeps([tmp_path, seq.parent], args, "results of an earlier run")
    assert "--overwrite" in line
    (out / "notes.txt").write_text("a user's notes\n")
    again = _cli(*args, "--overwrite")
    assert again.exit_code == 0, again.output
    assert (out / "notes.txt").read_text() == "a user's notes\n"  # not an output: untouched


@pytest.mark.parametrize("summary", [None, '{"outputs": "counts.csv"}', "not json"])
def test_a_file_no_record_lists_is_never_replaced(
    seq: Path, tmp_path: Path, summary: str | None
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "counts.csv").write_text("a user's counts\n")
    if summary is not None:
        (out / "summary.json").write_text(summary)
    args = ["track", seq, "--out", out, "--overwrite", *FAST]
    _refuses_and_keeps([tmp_path, seq.parent], args, "no croptrack run wrote it", "counts.csv")


def test_claim_checks_before_returning_what_to_replace(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("1")
    assert claim(tmp_path, ["a.txt", "b.txt"], recorded={"a.txt"}, overwrite=True) == ["a.txt"]
    with pytest.raises(ConfigError, match="earlier run"):
        claim(tmp_path, ["a.txt"], recorded={"a.txt"})
    with pytest.raises(ConfigError, match="would replace the folder that holds the input"):
        claim(tmp_path, ["sub"], inputs=[tmp_path / "sub" / "x.txt"], overwrite=True)


# ----------------------------------------------------------------- batch


def test_batch_out_inside_its_sources_is_refused(seq: Path, tmp_path: Path) -> None:
    for out in (seq.parent, seq.parent / "results", seq / "img1"):
        args = ["batch", seq.parent, "--out", out, *FAST, *THREADS]
        _refuses_and_keeps([seq.parent], args, "the input", "outside it")
        assert not (seq.parent / "results").exists()


def test_batch_manifest_entry_without_runs_is_kept_and_rerun(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    entry = {"source": str(seq), "status": "failed", "error": "earlier"}
    (out / "manifest.json").write_text(json.dumps({"version": 1, "sources": {seq.name: entry}}))
    for _ in range(2):  # KeyError 'runs' on every rerun before
        result = _cli("batch", seq.parent, "--out", out, *FAST, *THREADS)
        assert result.exit_code == 0, result.output
    record = json.loads((out / "manifest.json").read_text())["sources"][seq.name]
    assert record["status"] == "done" and record["runs"] == 1  # the earlier try: not a run


def test_batch_manifest_entry_that_is_no_record_is_one_line(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"sources": {seq.name: ["done"]}}))
    args = ["batch", seq.parent, "--out", out, *FAST, *THREADS]
    _refuses_and_keeps([tmp_path, seq.parent], args, "manifest.json", "not a record")


# ----------------------------------------------------------------- synth, demo


SYNTH = ["synth", "cotton", "--width", "64", "--height", "48"]


def test_synth_into_an_earlier_render_replaces_it_whole(tmp_path: Path) -> None:
    out = tmp_path / "data"
    assert _cli(*SYNTH, "--out", out, "--frames", "5").exit_code == 0
    seq = out / "cotton-00"
    assert len(list((seq / "img1").glob("*.jpg"))) == 5
    _refuses_and_keeps([tmp_path], [*SYNTH, "--out", out, "--frames", "3"], "earlier run")
    result = _cli(*SYNTH, "--out", out, "--frames", "3", "--overwrite")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (seq / "img1").iterdir()) == [
        "000001.jpg",
        "000002.jpg",
        "000003.jpg",
    ]  # no frame 4 or 5 of the old render left among the new ones
    assert sorted(p.name for p in out.iterdir()) == ["cotton-00", RECORD]  # no staging left


def test_synth_never_replaces_a_folder_it_did_not_write(tmp_path: Path) -> None:
    mine = tmp_path / "data" / "cotton-00" / "img1"
    mine.mkdir(parents=True)
    (mine / "000009.jpg").write_bytes(b"a user's frame")
    args = [*SYNTH, "--out", tmp_path / "data", "--frames", "3", "--overwrite"]
    _refuses_and_keeps([tmp_path], args, "no croptrack run wrote it", "cotton-00")


@pytest.mark.parametrize(
    ("option", "value"),
    [("--frames", "0"), ("--width", "9000"), ("--difficulty", "2"), ("--fps", "nan")],
)
def test_synth_values_are_checked_before_any_render(
    tmp_path: Path, option: str, value: str
) -> None:
    out = tmp_path / "data"
    _refuses_and_keeps([tmp_path], [*SYNTH, "--out", out, option, value], option[2:])
    assert not out.exists()


def test_demo_refuses_an_earlier_demo_and_a_users_file(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    _refuses_and_keeps([tmp_path], ["demo", "--out", out, "--overwrite"], "no croptrack run")
    (out / RECORD).write_text(json.dumps({"command": "demo", "outputs": ["metrics.json"]}))
    line = _refuses_and_keeps([tmp_path], ["demo", "--out", out], "earlier run", "metrics.json")
    assert "--overwrite" in line


def test_demo_rerun_with_overwrite_replaces_only_the_earlier_demo(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    (tmp_path / "elsewhere.txt").write_text("not the demo's\n")
    demo = ["demo", "--out", out, "--embedder", "hsv"]
    assert _cli(*demo, "--frames", "4").exit_code == 0
    (out / "notes.md").write_text("a user's notes\n")
    outside = _hashes(tmp_path, skip=out)
    result = _cli(*demo, "--frames", "3", "--overwrite")
    assert result.exit_code == 0, result.output
    frames = sorted(p.name for p in (out / "data" / "cotton-demo" / "img1").iterdir())
    assert frames == ["000001.jpg", "000002.jpg", "000003.jpg"]  # the old frame 4 is gone
    assert (out / "notes.md").read_text() == "a user's notes\n"
    assert _hashes(tmp_path, skip=out) == outside


# ----------------------------------------------------------------- perturb, convert


def _copy_sequence(seq: Path, to: Path) -> Path:
    for path in seq.rglob("*"):
        if path.is_file():
            target = to / path.relative_to(seq)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(path.read_bytes())
    return to


def test_perturb_never_replaces_a_datasets_own_det(seq: Path, tmp_path: Path) -> None:
    theirs = _copy_sequence(seq, tmp_path / "theirs")  # as a downloaded dataset: no record
    args = ["perturb", theirs, "--level", "C", "--overwrite"]
    _refuses_and_keeps([tmp_path], args, "no croptrack run wrote it", "det.txt")


def test_perturb_in_place_replaces_synths_det_with_overwrite(tmp_path: Path) -> None:
    assert _cli(*SYNTH, "--out", tmp_path / "data", "--frames", "4").exit_code == 0
    seq = tmp_path / "data" / "cotton-00"
    _refuses_and_keeps([tmp_path], ["perturb", seq, "--level", "D"], "earlier run")
    rest = {k: v for k, v in _hashes(tmp_path).items() if not k.endswith("det.txt")}
    result = _cli("perturb", seq, "--level", "D", "--fn-rate", "1", "--overwrite")
    assert result.exit_code == 0, result.output
    assert len(read_det(seq / "det" / "det.txt")) == 0  # every box dropped: the new det.txt
    after = _hashes(tmp_path)
    assert {k: after[k] for k in rest if not k.endswith(RECORD)} == {
        k: v for k, v in rest.items() if not k.endswith(RECORD)
    }


def test_perturb_out_inside_the_ground_truth_is_refused(seq: Path) -> None:
    args = ["perturb", seq, "--level", "A", "--out", seq / "gt" / "noisy"]
    _refuses_and_keeps([seq.parent], args, "lies inside the input", "gt")


def test_convert_never_writes_over_its_source(tmp_path: Path) -> None:
    src = tmp_path / "aiwei" / "gt" / "gt.txt"
    src.parent.mkdir(parents=True)
    src.write_text("1,Ripe,1,10,10,20,20,1\n")
    args = ["convert", "strawberry", src, "--out", tmp_path / "aiwei", "--overwrite"]
    _refuses_and_keeps([tmp_path], args, "would replace the input", "gt.txt")
    out = tmp_path / "seq"
    assert _cli("convert", "strawberry", src, "--out", out).exit_code == 0
    _refuses_and_keeps([tmp_path], ["convert", "strawberry", src, "--out", out], "earlier run")
    assert _cli("convert", "strawberry", src, "--out", out, "--overwrite").exit_code == 0
    assert json.loads((out / "classes.json").read_text()) == {"Ripe": 1}


# ----------------------------------------------------------------- tune, experiment


def test_a_huge_grid_is_refused_without_building_it() -> None:
    base = TrackerConfig.preset("croptrack")
    space = tuning_space("croptrack")  # 15 numeric axes of 10 values, 7 of 2 choices, 1 of 3
    with pytest.raises(ConfigError, match=r"^--grid: 10 x .* = 3\.84e\+17 points, above"):
        plan_trials(base, space, 5, grid=True, grid_points=10)  # 10**15 * 2**7 * 3
    with pytest.raises(ConfigError, match="--grid-points must be an integer in"):
        plan_trials(base, space, 5, grid=True, grid_points=MAX_GRID)
    few = tuning_space("croptrack", ["k1", "k2"])
    plan = plan_trials(base, few, 200, grid=True, grid_points=4)
    # the preset's own values, then the 4 x 4 grid (flat names read as appearance.k1, k2)
    assert plan[0] == {"appearance.k1": 20, "appearance.k2": 6}
    assert {(p["appearance.k1"], p["appearance.k2"]) for p in plan[1:]} == {
        (k1, k2) for k1 in (5, 13, 22, 30) for k2 in (1, 4, 7, 10)
    }


def test_tune_grid_points_10_is_one_line(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "tune"
    args = ["tune", seq.parent, "--out", out, "--grid", "--grid-points", "10", "--embedder"]
    _refuses_and_keeps(
        [tmp_path, seq.parent], [*args, "none", *THREADS, "--no-progress"], "points, above"
    )
    assert not out.exists()


def test_tune_refuses_a_users_file_and_out_in_the_dataset(seq: Path, tmp_path: Path) -> None:
    out = tmp_path / "tune"
    out.mkdir()
    (out / "best.yaml").write_text("preset: mine\n")
    tail = ["--embedder", "none", "--trials", "1", *THREADS, "--no-progress"]
    _refuses_and_keeps(
        [tmp_path, seq.parent], ["tune", seq.parent, "--out", out, *tail], "best.yaml"
    )
    args = ["tune", seq.parent, "--out", seq.parent / "tune", *tail]
    _refuses_and_keeps([seq.parent], args, "lies inside the input")


@pytest.mark.parametrize(
    "option",
    [["--trials", "0"], ["--trials", "20000"], ["--seed", "-1"], ["--grid-points", "5000"]],
)
def test_tune_numbers_are_checked(seq: Path, tmp_path: Path, option: list[str]) -> None:
    result = _cli("tune", seq.parent, "--out", tmp_path / "t", *option)
    assert result.exit_code == 2 and option[0] in result.output
    assert not (tmp_path / "t").exists()


def test_experiment_replaces_only_its_own_results(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from croptrack.cli import experiment
    from croptrack.experiments.report import Summary

    def fake(dataset: Path, out: Path, options: object, **kwargs: object) -> Summary:
        (out / "results").mkdir(parents=True, exist_ok=True)
        (out / "table.md").write_text("table\n")
        return Summary("compare", "t", str(dataset), "c", "none", [], rows=[])

    monkeypatch.setattr(experiment, "compare", fake)
    monkeypatch.setattr(experiment, "_show", lambda summary: None)
    out = tmp_path / "run"
    args = ["experiment", "compare", seq.parent, "-o", out, "--embedder", "none"]
    assert _cli(*args).exit_code == 0
    recorded = json.loads((out / RECORD).read_text())["outputs"]
    assert {"results", "table.md", "summary.json", RECORD} <= set(recorded)
    _refuses_and_keeps([tmp_path, seq.parent], args, "earlier run", "results")
    (out / "results" / "stale.txt").write_text("an earlier run's tracker\n")
    assert _cli(*args, "--overwrite").exit_code == 0
    assert not (out / "results" / "stale.txt").exists()  # the earlier results/ went whole
    inside = ["experiment", "compare", seq.parent, "-o", seq.parent / "run", "--embedder", "none"]
    _refuses_and_keeps([seq.parent], inside, "lies inside the input")


def test_experiment_report_replaces_only_a_report(tmp_path: Path) -> None:
    notes = tmp_path / "notes.md"
    notes.write_text("# my notes\n")
    args = ["experiment", "report", tmp_path / "run", "-o", notes, "--images", tmp_path / "i"]
    _refuses_and_keeps([tmp_path], args, "not a report croptrack wrote")


# ----------------------------------------------------------------- SIGTERM


SLOW_DETECTOR = """
import time
from pathlib import Path
import numpy as np

calls = 0

def detect(frame):
    global calls
    calls += 1
    if calls == 4:  # frames 1-3 had time to be tracked; the rest cannot end before the signal
        Path("started").write_text("4")
    time.sleep(0.3 if calls < 4 else 2.0)
    return np.array([[10, 10, 50, 60, 0.9, 0]])
"""


def test_sigterm_keeps_the_tracked_frames_like_ctrl_c(seq: Path, tmp_path: Path) -> None:
    (tmp_path / "slowdet.py").write_text(SLOW_DETECTOR)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "croptrack.cli", "track", str(seq), "--out", str(out)]
    command += ["--detector", "slowdet:detect", "--embedder", "hsv", "--no-progress"]
    proc = subprocess.Popen(command, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "started").exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)  # as a scheduler's stop or `timeout` does
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "interrupted: kept the frames tracked so far" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["status"] == "interrupted"
    assert 1 <= summary["frames"] < N_FRAMES
    rows = read_results(out / f"{seq.name}.txt")
    assert set(rows[:, 0].astype(int)) <= set(range(1, summary["frames"] + 1))
    assert len(rows) >= 1
    assert not [p.name for p in out.iterdir() if ".tmp" in p.name]  # no temporary video left
    assert (out / f"{seq.name}.mp4").stat().st_size > 0
