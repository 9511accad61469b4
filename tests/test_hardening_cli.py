"""Issue 11, classes 4 and 5: one-line errors instead of tracebacks, and an output folder that
no input or second run can break (reserved names, a lock, no silent overwrite)."""

from __future__ import annotations

import importlib
import json
import logging
import os
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError

N_FRAMES = 6
FAST = ["--embedder", "hsv", "--no-video", "--no-progress"]
THREADS = ["--no-processes", "--workers", "1"]  # a local cluster without sockets or processes

PLUGIN = """
import threading
import numpy as np

started, go = threading.Event(), threading.Event()
calls = 0

def fails_at_4(frame):
    global calls
    calls += 1
    if calls >= 4:
        raise RuntimeError("model exploded\\nsecond line")
    return np.array([[10, 10, 50, 60, 0.9, 2]])

def fails_at_1(frame):
    raise RuntimeError("no model")

def wrong_shape(frame):
    return np.zeros((3, 4))

def strings(frame):
    return np.array([["a", "b", "c", "d", "e", "f"]])

def blocks(frame):
    started.set()
    go.wait(20)
    return np.array([[10, 10, 50, 60, 0.9, 2]])
"""


def without_video(name: str) -> list[str]:
    """The outputs a run that failed before its first frame lists: all but the video."""
    return [f"{name}.txt", f"{name}.counted.txt", "counts.csv", "counts.png", "summary.json"]


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One small rendered sequence folder (IN of a batch is its parent folder)."""
    root = tmp_path_factory.mktemp("hardening") / "in"
    return render_sequence("cotton", root, n_frames=N_FRAMES, width=160, height=96, seed=0)


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """The detector plug-in module above, importable as `hardening_det` (fresh per test)."""
    (tmp_path / "hardening_det.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("hardening_det", None)
    yield importlib.import_module("hardening_det")
    sys.modules.pop("hardening_det", None)


def _cli(*args: str | Path):
    return CliRunner().invoke(app, list(map(str, args)))


def _one_line_error(result, starts: str) -> str:
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {starts}"), result.output
    return lines[0]


def _manifest(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())["sources"]


# ----------------------------------------------------------------- class 4: one-line errors


@pytest.mark.parametrize(
    ("address", "why"),
    [
        ("garbage", "missing port number"),
        ("http://host:80", "scheme http:// is not one of tcp, tls, ws, wss"),
    ],
)
def test_malformed_scheduler_is_a_one_line_error(
    seq: Path, tmp_path: Path, address: str, why: str
) -> None:
    out = tmp_path / "out"
    result = _cli("batch", seq.parent, "--out", out, "--scheduler", address, *FAST)
    line = _one_line_error(result, f"--scheduler {address!r}: not a Dask scheduler address")
    assert why in line
    assert not out.exists()  # refused before anything was written


def test_scheduler_address_checks() -> None:
    from croptrack.batch.cluster import check_scheduler_address

    check_scheduler_address("tcp://10.0.0.5:8786")
    check_scheduler_address("127.0.0.1:8786")  # tcp:// is Dask's default scheme
    for bad in ("tcp://127.0.0.1:99999", "tcp://:8786", "inproc://x", "tcp://h:1:2"):
        with pytest.raises(ConfigError, match="not a Dask scheduler address"):
            check_scheduler_address(bad)  # 99999: Dask's own Client hangs on it


def test_loopback_down_is_a_one_line_error_naming_no_processes(
    seq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def unreachable(self: socket.socket, address: object) -> None:
        raise OSError(101, "Network is unreachable")

    monkeypatch.setattr(socket.socket, "connect", unreachable)  # as with `ip link set lo down`
    result = _cli("batch", seq.parent, "--out", tmp_path / "out", "--workers", "1", *FAST)
    line = _one_line_error(result, "cannot start a local Dask cluster: 127.0.0.1 is unreachable")
    assert "Network is unreachable" in line and "--no-processes" in line


def test_detector_exception_is_one_line_and_the_summary_says_failed(
    seq: Path, tmp_path: Path, plugin
) -> None:
    out = tmp_path / "out"
    result = _cli(
        "track",
        seq,
        "--detector",
        "hardening_det:fails_at_4",
        "--out",
        out,
        "--embedder",
        "hsv",
        "--no-progress",
    )
    reason = "hardening_det:fails_at_4 failed on frame 4: RuntimeError: model exploded"
    assert _one_line_error(result, reason) == f"error: {reason}"
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["status"], summary["error"], summary["interrupted"]) == (
        "failed",
        reason,
        False,
    )
    assert summary["frames"] == 3
    names = [f"{seq.name}.txt", f"{seq.name}.mp4", f"{seq.name}.counted.txt", "counts.csv"]
    names += ["counts.png", "summary.json"]
    assert summary["outputs"] == names  # 3 frames were tracked: the video exists
    assert all((out / n).is_file() for n in names)


@pytest.mark.parametrize(
    ("func", "problem"),
    [
        ("fails_at_1", "failed on frame 1: RuntimeError: no model"),
        ("wrong_shape", "on frame 1 must return (N, 6) x1,y1,x2,y2,score,cls; got (3, 4)"),
        ("strings", "on frame 1 returned ndarray of <U1, not a numeric (N, 6) array"),
    ],
)
def test_detector_failing_on_frame_1_lists_only_written_outputs(
    seq: Path, tmp_path: Path, plugin, func: str, problem: str
) -> None:
    out = tmp_path / "out"
    spec = f"hardening_det:{func}"
    result = _cli(
        "track", seq, "--detector", spec, "--out", out, "--embedder", "hsv", "--no-progress"
    )
    _one_line_error(result, f"{spec} {problem}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error"] == f"{spec} {problem}"
    assert summary["interrupted"] is False and summary["frames"] == 0
    assert summary["outputs"] == without_video(seq.name)
    assert not (out / f"{seq.name}.mp4").exists()


def test_batch_task_errors_are_one_line_without_dask_tracebacks(
    seq: Path, tmp_path: Path, plugin
) -> None:
    from croptrack.batch.quiet import LOGGER, keep_record

    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    worker_log = logging.getLogger(LOGGER)  # where a worker logs "Compute Failed" + traceback
    worker_log.addHandler(handler)
    try:
        out = tmp_path / "out"
        result = _cli(
            "batch",
            seq.parent,
            "--out",
            out,
            "--detector",
            "hardening_det:fails_at_1",
            *FAST,
            *THREADS,
        )
    finally:
        worker_log.removeHandler(handler)
    assert result.exit_code == 1, result.output
    reason = "hardening_det:fails_at_1 failed on frame 1: RuntimeError: no model"
    assert f"failed: {seq.name}: {reason}" in result.output
    assert _manifest(out)[seq.name]["error"] == reason
    assert not [r for r in records if "Compute Failed" in r.getMessage()]
    assert keep_record not in worker_log.filters  # removed with the cluster's workers


# ----------------------------------------------------------- class 5: output-folder integrity


@pytest.mark.parametrize(
    "entry", ["manifest.json.mp4", "MANIFEST.JSON.mp4", ".croptrack.lock.mp4", ".x.partial-1.mp4"]
)
def test_source_names_of_the_batch_own_files_are_refused(tmp_path: Path, entry: str) -> None:
    from croptrack.batch import find_sources

    listing = tmp_path / "list.txt"
    listing.write_text(f"videos/{entry}\n")
    with pytest.raises(ConfigError, match="is reserved for the batch's own files"):
        find_sources(listing)


def test_a_video_named_manifest_json_leaves_the_manifest_alone(seq: Path, tmp_path: Path) -> None:
    src = tmp_path / "in"
    shutil.copytree(seq, src / seq.name)
    (src / "manifest.json.mp4").write_bytes(b"\x00" * 64)
    out = tmp_path / "out"
    out.mkdir()
    manifest = b'{"version": 1, "sources": {}}\n'
    (out / "manifest.json").write_bytes(manifest)
    result = _cli("batch", src, "--out", out, *FAST, *THREADS)
    _one_line_error(result, f"source {src / 'manifest.json.mp4'}: its output name")
    assert (out / "manifest.json").read_bytes() == manifest


def test_second_batch_on_a_locked_folder_fails_and_nothing_is_redone_or_lost(
    seq: Path, tmp_path: Path, plugin
) -> None:
    """The acceptance test: run 1 holds OUT (blocked inside its only task), run 2 starts."""
    from croptrack.batch import TrackOptions, dask_client, find_sources, run_batch
    from croptrack.batch.jobs import STAGING
    from croptrack.config import TrackerConfig

    out = tmp_path / "out"
    options = TrackOptions(
        TrackerConfig(), embedder="hsv", detector="hardening_det:blocks", video=False
    )
    first: dict = {}

    def run_first() -> None:
        with dask_client(None, workers=1, processes=False) as client:
            first["result"] = run_batch(
                client, find_sources(seq.parent)[0], out, options, progress=False
            )

    thread = threading.Thread(target=run_first)
    thread.start()
    try:
        assert plugin.started.wait(30), "the first batch never reached its detector"
        manifest = (out / "manifest.json").read_bytes()
        assert _manifest(out)[seq.name]["status"] == "pending"
        # what a live run's staging folder looks like (this one's is made at its first frame)
        live = out / f".{seq.name}{STAGING}live"
        live.mkdir()

        result = _cli(
            "batch", seq.parent, "--out", out, "--detector", "hardening_det:blocks", *FAST, *THREADS
        )
        line = _one_line_error(result, f"{out}: another croptrack batch is using this output")
        assert f"pid {os.getpid()} on {socket.gethostname()}" in line
        assert str(out / ".croptrack.lock") in line
        assert (out / "manifest.json").read_bytes() == manifest  # not rewritten
        assert live.is_dir()  # remove_stale did not run
        live.rmdir()
    finally:
        plugin.go.set()
        thread.join(60)
    assert first["result"].done == [seq.name] and first["result"].failed == []
    m = _manifest(out)[seq.name]
    assert (m["status"], m["runs"], m["frames"]) == ("done", 1, N_FRAMES)
    assert sorted(p.name for p in out.iterdir()) == [
        seq.name,
        "counts.csv",  # the season's
        "manifest.json",
        "report.html",
    ]
    summary = json.loads((out / seq.name / "summary.json").read_text())
    assert summary["status"] == "done" and summary["frames"] == N_FRAMES

    # Once the first has finished, a rerun takes the lock and redoes nothing.
    result = _cli("batch", seq.parent, "--out", out, *FAST, *THREADS)
    assert result.exit_code == 0, result.output
    assert "0 done, 0 failed, 1 already done" in result.output
    assert _manifest(out)[seq.name]["runs"] == 1


def test_stale_lock_is_taken_over_and_a_live_one_is_not(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from croptrack.batch.lock import LOCK, acquire, locked, release

    dead = subprocess.Popen([sys.executable, "-c", ""])
    dead.wait()  # exited and reaped: its pid runs nothing now
    lock_file = tmp_path / LOCK
    host = socket.gethostname()
    lock_file.write_text(json.dumps({"pid": dead.pid, "host": host, "started": "then"}))
    with caplog.at_level(logging.WARNING, logger="croptrack.batch.lock"), locked(tmp_path):
        assert json.loads(lock_file.read_text())["pid"] == os.getpid()
        with pytest.raises(ConfigError, match=f"pid {os.getpid()} on {host}"):
            acquire(tmp_path)  # held by a live pid: this one
    assert f"took over the lock of pid {dead.pid}" in caplog.text
    assert not lock_file.exists()

    # A dead-looking pid on another host may be alive there: refused, left in place.
    elsewhere = json.dumps({"pid": dead.pid, "host": f"not-{host}"})
    lock_file.write_text(elsewhere)
    with pytest.raises(ConfigError, match=f"pid {dead.pid} on not-{host}"):
        acquire(tmp_path)
    assert lock_file.read_text() == elsewhere
    lock_file.unlink()
    lock = acquire(tmp_path)
    lock_file.write_text(elsewhere)  # someone else's lock now: release leaves it
    release(lock)
    assert lock_file.read_text() == elsewhere


def test_track_refuses_earlier_results_unless_overwrite(seq: Path, tmp_path: Path, plugin) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")  # a non-empty folder without results is fine
    args = ["track", seq, "--out", out, "--embedder", "hsv", "--no-progress"]
    assert _cli(*args).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(before) == {
        "notes.txt",
        f"{seq.name}.txt",
        f"{seq.name}.mp4",
        f"{seq.name}.counted.txt",
        "counts.csv",
        "counts.png",
        "summary.json",
        "report.html",
    }

    line = _one_line_error(_cli(*args), f"{out}: holds the results of an earlier run")
    listed = f"{seq.name}.txt, {seq.name}.mp4, {seq.name}.counted.txt, counts.csv, counts.png"
    assert f"({listed}, summary.json, report.html)" in line
    assert "--overwrite" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing touched

    # --overwrite replaces them: here by a run that fails on frame 1 and so writes no video,
    # and the earlier video is not left behind as if it were this run's.
    result = _cli(*args, "--overwrite", "--detector", "hardening_det:fails_at_1")
    assert result.exit_code == 2, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["outputs"] == without_video(seq.name)
    assert not (out / f"{seq.name}.mp4").exists() and not (out / "report.html").exists()
    assert (out / "notes.txt").read_text() == "mine\n"


def test_batch_refuses_results_it_did_not_record_but_resumes_its_own(
    seq: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    (out / seq.name).mkdir(parents=True)
    (out / seq.name / "summary.json").write_text("{}\n")  # e.g. `croptrack track --out` there
    result = _cli("batch", seq.parent, "--out", out, *FAST, *THREADS)
    _one_line_error(result, f"{out}: holds {seq.name}, not results recorded in its manifest")
    assert (out / seq.name / "summary.json").read_text() == "{}\n"
    assert not (out / "manifest.json").exists()

    # --overwrite replaces only a croptrack run's folder (issue 25): this one is not
    result = _cli("batch", seq.parent, "--out", out, "--overwrite", *FAST, *THREADS)
    _one_line_error(result, f"{out / seq.name}: holds files no croptrack run wrote")
    assert (out / seq.name / "summary.json").read_text() == "{}\n"
    (out / seq.name / "summary.json").unlink()
    assert _cli("track", seq, "--out", out / seq.name, *FAST).exit_code == 0  # a track run's
    result = _cli("batch", seq.parent, "--out", out, "--overwrite", *FAST, *THREADS)
    assert result.exit_code == 0, result.output
    assert json.loads((out / seq.name / "summary.json").read_text())["frames"] == N_FRAMES
    # Its own results: a rerun resumes without --overwrite; a pending record is redone.
    m = json.loads((out / "manifest.json").read_text())
    m["sources"][seq.name]["status"] = "pending"  # as after a client killed before recording
    (out / "manifest.json").write_text(json.dumps(m))
    result = _cli("batch", seq.parent, "--out", out, *FAST, *THREADS)
    assert result.exit_code == 0 and "1 done, 0 failed, 0 already done" in result.output
    assert _manifest(out)[seq.name]["runs"] == 2
    assert json.loads((out / seq.name / "summary.json").read_text())["frames"] == N_FRAMES
