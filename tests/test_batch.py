"""`croptrack batch` on Dask: a local cluster, a corrupt source, resume, a running scheduler."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.batch import find_sources, parse_resources
from croptrack.cli import app
from croptrack.data.synth import render_sequence
from croptrack.errors import ConfigError
from croptrack.io import read_results

NAMES = [f"cotton-{i}" for i in range(4)]
FAST = ["--embedder", "hsv", "--no-video", "--no-progress", "--no-processes"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 small rendered sequences, a sequence with a corrupt det.txt and a file to skip."""
    root = tmp_path_factory.mktemp("batch") / "in"
    for i in range(4):
        render_sequence("cotton", root, n_frames=20, width=320, height=192, seed=i)
    shutil.copytree(root / "cotton-3", root / "broken")
    with open(root / "broken" / "det" / "det.txt", "a") as fh:
        fh.write("1,-1,not,a,number\n")
    (root / "notes.md").write_text("field notes\n")
    return root


def _batch(*args: str | Path):
    return CliRunner().invoke(app, ["batch", *map(str, args), *FAST])


def _manifest(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())["sources"]


def test_batch_local_cluster_corrupt_source_fails_alone(sources: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = _batch(sources, "--out", out, "--workers", 2)
    assert result.exit_code == 1, result.output
    m = _manifest(out)
    assert {n: m[n]["status"] for n in NAMES} == dict.fromkeys(NAMES, "done")
    assert m["broken"]["status"] == "failed"
    assert "det.txt:" in m["broken"]["error"] and "broken" in result.output
    assert m["notes.md"]["status"] == "skipped"
    for name in NAMES:
        assert len(read_results(out / name / f"{name}.txt"))
        summary = json.loads((out / name / "summary.json").read_text())
        assert summary["frames"] == 20 and summary["embedder"] == "hsv"
    assert not (out / "broken").exists()
    listing = sorted(p.name for p in out.iterdir())
    assert listing == sorted([*NAMES, "counts.csv", "manifest.json", "report.html"])
    season = list(csv.DictReader((out / "counts.csv").open()))
    assert [r["source"] for r in season if r["class"] == "all"] == [*NAMES, "all"]


def test_interrupted_batch_resumes_without_recomputing(sources: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    # The run that was stopped: two sources finished, a third was being written.
    first = tmp_path / "first.txt"
    first.write_text(
        f"# finished before the interruption\n{sources / NAMES[0]}\n{sources / NAMES[1]}\n"
    )
    assert _batch(first, "--out", out, "--workers", 2).exit_code == 0
    stale = out / f".{NAMES[2]}.partial-killed"
    stale.mkdir()
    (stale / f"{NAMES[2]}.txt").write_text("1,1,0,0")
    mtimes = {n: (out / n / f"{n}.txt").stat().st_mtime_ns for n in NAMES[:2]}
    time.sleep(0.01)

    result = _batch(sources, "--out", out, "--workers", 2)
    assert result.exit_code == 1 and "4 done" not in result.output
    assert "2 done, 1 failed, 2 already done, 1 skipped" in result.output
    m = _manifest(out)
    assert all(m[n]["status"] == "done" and m[n]["runs"] == 1 for n in NAMES)
    assert {n: (out / n / f"{n}.txt").stat().st_mtime_ns for n in NAMES[:2]} == mtimes
    assert not stale.exists()
    # A failed source is tried again on the next run; done ones still are not.
    _batch(sources, "--out", out, "--workers", 2)
    m = _manifest(out)
    assert m["broken"]["runs"] == 2 and all(m[n]["runs"] == 1 for n in NAMES)


def test_separate_embedding_task_gives_the_same_tracks(sources: Path, tmp_path: Path) -> None:
    listing = tmp_path / "one.txt"
    listing.write_text(f"{sources / NAMES[0]}\n")
    one, split = tmp_path / "one", tmp_path / "split"
    assert _batch(listing, "--out", one, "--workers", 1).exit_code == 0
    result = _batch(listing, "--out", split, "--workers", 1, "--embed-resources", "GPU=1")
    assert result.exit_code == 0, result.output
    a, b = (read_results(d / NAMES[0] / f"{NAMES[0]}.txt") for d in (one, split))
    np.testing.assert_array_equal(a, b)


@pytest.fixture
def scheduler(tmp_path: Path):
    """`dask scheduler` and one `dask worker` on 127.0.0.1 (random port), as the README says."""
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    info = tmp_path / "scheduler.json"
    common = ["--no-dashboard", "--host", "127.0.0.1"]
    procs = [
        subprocess.Popen([*dask, "--port", "0", "--scheduler-file", info, *common]),
    ]
    try:
        deadline = time.monotonic() + 30
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        worker = [sys.executable, "-m", "distributed.cli.dask_worker", "--nthreads", "1"]
        procs.append(subprocess.Popen([*worker, "--scheduler-file", info, *common]))
        from distributed import Client

        address = json.loads(info.read_text())["address"]
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=30)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def test_batch_on_a_running_scheduler(sources: Path, tmp_path: Path, scheduler: str) -> None:
    assert scheduler.startswith("tcp://127.0.0.1:")
    listing = tmp_path / "two.txt"
    listing.write_text(f"{sources / NAMES[0]}\n{sources / 'broken'}\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["batch", str(listing), "--out", str(out), "--scheduler", scheduler, *FAST[:-1]]
    )
    assert result.exit_code == 1, result.output
    m = _manifest(out)
    assert m[NAMES[0]]["status"] == "done" and m["broken"]["status"] == "failed"
    assert "det.txt:" in m["broken"]["error"]
    assert (out / NAMES[0] / "counts.csv").is_file()


def test_sources_and_resources(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a.mp4").write_bytes(b"")
    with pytest.raises(ConfigError, match="share the output name 'a'"):
        find_sources(tmp_path)
    assert parse_resources("GPU=1, MEM=2.5") == {"GPU": 1.0, "MEM": 2.5}
    assert parse_resources(None) is None
    with pytest.raises(ConfigError):
        parse_resources("GPU")


def test_embedders_of_a_worker_get_the_source_det_txt(tmp_path: Path) -> None:
    """An embedder that reads the det.txt (precomputed: its .npy, frame by frame) is built for
    each source; the others (a network) are shared by the worker's sources."""
    from croptrack.batch import jobs
    from croptrack.pipeline import open_source

    seq = render_sequence("cotton", tmp_path, seed=4, n_frames=3, images=False)
    det = seq / "det" / "det.txt"
    rows = len(det.read_text().splitlines())
    np.save(det.with_suffix(".npy"), np.ones((rows, 4), np.float32))
    src = open_source(seq, images=False)
    first, second = jobs._embedder("precomputed", src), jobs._embedder("precomputed", src)
    assert first is not second and first.det_path == det  # type: ignore[union-attr]
    assert jobs._embedder("hsv", src) is jobs._embedder("hsv", src)
    assert jobs._embedder("none", src) is None
