"""Crafted inputs a user could give croptrack (issue 25): each case ends in a one-line error
(exit code 2) or a correct result (exit 0), within a time and memory bound, and changes no
input and no file outside its output folder.

One harness runs every case the same way: the case's files are built in its own folder, every
file there is hashed, then the command (the CLI through Click's CliRunner, or a library call)
runs in a forked child under `setrlimit(RLIMIT_AS)` (its address space at the start + 1 GiB)
and an alarm, with file descriptors 1 and 2 captured too (OpenCV logs there). The child reports
its exit code, output and peak memory through a pipe; the test checks the exit code, the
output (one line naming the problem, or the case's own check of the outputs) and that every
file that was there before is unchanged and that new files appeared only under OUT.

Forking after the imports are warm costs milliseconds where a fresh `croptrack` process costs a
second. The forks come from a case server (`serve`), one fresh Python process per module run,
never from pytest's own process: there, earlier tests may have started Dask or onnxruntime
threads, and a child forked beside them hangs on the locks they held. The server imports the
modules, builds the inputs with NumPy and OpenCV and runs WORKERS cases at a time; onnxruntime
sessions and Dask clusters start only in the children.

The expectations the lead may need to adjust (option names and wordings not fixed yet) are in
EXPECT, WARNED and SAYS below, one line per case family; the cases follow, class by class.
"""

from __future__ import annotations

import dataclasses
import functools
import gc
import hashlib
import importlib
import json
import math
import os
import re
import resource
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import traceback
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

if not hasattr(os, "fork") or not Path("/proc/self/status").exists():
    pytest.skip("the crafted-input harness forks and reads /proc (Linux)", allow_module_level=True)

import click  # noqa: E402
import typer.main  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from croptrack.cli import app  # noqa: E402
from croptrack.cli._common import stop_on_sigterm  # noqa: E402
from croptrack.errors import CropTrackError  # noqa: E402
from croptrack.names import PRESETS  # noqa: E402

TIME_LIMIT_S = 30.0  # the bound on every case
QUICK_LIMIT_S = 10.0  # cases that need milliseconds: a hang shows in 10 s, not 30
MEMORY_LIMIT = 2**30  # address space a case may add to what the warm child starts with
FAST = ("--embedder", "hsv", "--no-video", "--no-progress")
THREADS = ("--no-processes", "--workers", "1")  # Dask in the child: threads, no processes
N_FRAMES = 6
# Imported by the case server before its first fork (none starts a thread at import).
WARM_MODULES = (
    "croptrack.pipeline", "croptrack.eval", "croptrack.sinks.video", "croptrack.sinks.summary",
    "croptrack.appearance.hsv", "croptrack.appearance.onnx_model", "croptrack.appearance.mobilenet",
    "croptrack.appearance.precomputed", "croptrack.detectors", "croptrack.detectors.onnx",
    "croptrack.data.synth", "croptrack.data.perturb", "croptrack.experiments", "croptrack.batch",
    "croptrack.batch.tune", "trackeval", "av", "onnx", "onnxruntime", "distributed", "pydantic",
)  # fmt: skip
CLICK_USAGE_IS_ONE_PROBLEM = True  # Click's "Usage/Try/Error:" block counts as one error line
WORKERS = 2  # cases run at a time (the machine's cores)

# --------------------------------------------------------------------------- expectations
# Substrings (a regular expression, case-insensitive) the one error line must contain, by case
# family: kept together so that a wording or option name fixed later is changed in one place.
EXPECT = {
    "beside-video": r"field\.mp4",
    "name": r"--name",
    "out-file": r"file\.txt",
    "inside-input": r"input|inside|img1|det|gt|\.mp4|\.txt",
    "not-ours": r"croptrack|overwrite|earlier|did not write|not written",
    "again": r"exist|earlier|overwrite|already|not empty",
    "warp": r"warp",
    "det-line": r"det\.txt",
    "gt-line": r"gt\.txt",
    "results-line": r"\.txt",
    "read-only": r"read-only|readonly|writeable|writable",
    "frame_rate": r"frame_rate",
    "classes": r"weed",  # the error lists the model's classes
    "eval-match": r"match|no sequence|none of|not found|no result",
    "rate": r"rate|prob",
    "png-size": r"20000|65535|100000|pixels|too large|size",
    "model-size": r"20000|100000000|too large|size|input",
    "spec": r"size|conf|iou|max_det|threads|classes",
    "weights": r"weights|\.pt|stride|size|storage",
    "fifo": r"x\.jpg|000003\.jpg|fifo|not a (regular )?file|det\.txt|yaml|gt\.txt|\.mp4",
    "grid": r"grid|trials|points|too many",
    "manifest": r"manifest\.json",
    "features": r"feature|nan|finite|inf",
    "npy": r"\.npy",
    "detector": r"detector|mydet|module|callable|box|return|failed",
    "habit-frame": r"frame=",
    "webcam": r"camera|webcam|index|open",
    "stream": r"timeout|timed out|127\.0\.0\.1|stream|connect|refused",
    "timeout-option": r"timeout",
    "config": r"yaml|alias|config|track_buffer|nan|range",
}
WARNED = {  # what a summary.json warning must mention
    "missing-image": r"missing|gap|no image|image",
    "empty-det": r"detection|det\.txt|empty",
    "many-boxes": r"boxes|cap|kept|most",
    "wide-video": r"scal|video|wide|codec|shr",
    "precomputed": r"npy|precomputed|feature",
    "no-detections": r"detection|box|nothing",
}
SAYS = {  # what the output of a correct run must say
    "eval-partial": r"partial|interrupted|failed|incomplete",
}


# --------------------------------------------------------------------------- the case table


@dataclasses.dataclass(frozen=True)
class Case:
    """One crafted input: how to build it, what to run, what must come out.

    `argv` is a CLI command line ({root} is the case's folder, {lib} the shared inputs);
    `call(root)` a library call instead (a CropTrackError, ValueError or TypeError it raises is
    an error with that message). `setup(root)` builds the inputs; `check(root, output)` asserts
    on the outputs of a run that must succeed. `outs` are the paths (relative to root) where new
    files may appear; `changes` the files that existed before and may change.
    """

    id: str
    klass: str
    expect: str  # "error": exit 2 and one line matching `match`; "ok": exit 0 and `check`
    argv: tuple[str, ...] = ()
    call: Callable[[Path], Any] | None = None
    setup: Callable[[Path], None] | None = None
    match: str = ""
    check: Callable[[Path, str], None] | None = None
    outs: tuple[str, ...] = ("out",)
    changes: tuple[str, ...] = ()
    cwd: str = "."
    limit_s: float = QUICK_LIMIT_S
    codes: tuple[int, ...] = ()  # other exit codes that count as correct (SIGTERM: 130)
    not_said: str = ""  # a pattern the output must not contain
    server: str = ""  # "silent": a TCP server on 127.0.0.1 that accepts and never answers

    def __post_init__(self) -> None:
        assert self.expect in ("error", "ok"), self.id
        assert bool(self.argv) != (self.call is not None), self.id


CASES: list[Case] = []


def case(id: str, klass: str, expect: str, *argv: Any, family: str = "", **kw: Any) -> None:
    """Add a case; `family` picks its error pattern from EXPECT."""
    if family:
        kw.setdefault("match", EXPECT[family])
    CASES.append(Case(id, klass, expect, tuple(str(a) for a in argv), **kw))


# --------------------------------------------------------------------------- shared inputs


LIB: Path | None = None  # the shared inputs, built once per module run (see `lib` below)


def lib() -> Path:
    assert LIB is not None, "the module fixture builds the shared inputs"
    return LIB


def _build_lib(root: Path) -> None:
    """A rendered sequence, a video of its frames and a noisy detection stream."""
    from croptrack.data.synth import render_sequence

    seq = render_sequence("cotton", root / "data", n_frames=N_FRAMES, width=160, height=96, seed=0)
    assert seq.name == "cotton-0"
    frames = sorted((seq / "img1").glob("*.jpg"))
    _write_video(root / "field.mp4", [cv2.imread(str(f)) for f in frames], fps=30)
    (root / "noisy").mkdir()
    for seed in (0, 1):
        (root / "noisy" / f"det{seed}.txt").write_text(_noisy_stream(seed))


def _write_video(path: Path, frames: list[np.ndarray], fps: float) -> Path:
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    for frame in frames:
        writer.write(frame)
    writer.release()
    assert path.stat().st_size > 0
    return path


def _hd_video() -> Path:
    """200 grey 1920x1080 frames in a container that says 10,000 fps (1.2 GB decoded), made
    once and only when a case needs it (1.5 s)."""
    path = lib() / "hd10000.mp4"
    if not path.exists():
        frame = np.full((1080, 1920, 3), 90, np.uint8)
        _write_video(path, [frame] * 200, fps=10_000)
        rows = [
            f"{f},-1,{100 + 300 * k + f},{200 + 100 * k},80,90,0.9,-1,-1,-1"
            for f in range(1, 201)
            for k in range(4)
        ]
        (lib() / "hd-det.txt").write_text("\n".join(rows) + "\n")
    return path


def _noisy_stream(seed: int, n_frames: int = 40, n_objects: int = 8) -> str:
    """det.txt of objects crossing a 640x480 frame, with jitter, drops, occlusions, tiny and
    thin boxes and false positives: the noise that made fasttracker write negative widths."""
    rng = np.random.default_rng(seed)
    start = rng.uniform([0, 0], [600, 440], (n_objects, 2))
    speed = rng.uniform(-12, 12, (n_objects, 2))
    size = rng.uniform(6, 60, (n_objects, 2))
    rows = []
    for f in range(1, n_frames + 1):
        pos = start + speed * f
        for k in range(n_objects):
            if rng.random() < 0.2:  # missed
                continue
            x, y = pos[k] + rng.normal(0, 6, 2)
            w, h = np.maximum(size[k] * rng.uniform(0.3, 1.8, 2), 0.5)
            rows.append((f, x, y, w, h, rng.uniform(0.05, 1.0)))
        for _ in range(3):  # false positives, some tiny
            w, h = rng.choice([0.5, 2.0, 30.0], 2)
            rows.append((f, *rng.uniform(-20, 640, 2), w, h, rng.uniform(0.05, 0.9)))
    return "".join(
        f"{f},-1,{x:.2f},{y:.2f},{w:.2f},{h:.2f},{s:.3f},-1,-1,-1\n" for f, x, y, w, h, s in rows
    )


def put_seq(root: Path, parent: str = "in") -> Path:
    """A copy of the rendered sequence at root/<parent>/cotton-0 (a batch's IN is <parent>)."""
    return Path(shutil.copytree(lib() / "data" / "cotton-0", root / parent / "cotton-0"))


def put_video(root: Path) -> None:
    """root/field.mp4 and root/det.txt (its detections)."""
    shutil.copy(lib() / "field.mp4", root / "field.mp4")
    shutil.copy(lib() / "data" / "cotton-0" / "det" / "det.txt", root / "det.txt")


def put_images(
    root: Path, names: list[str], *, size: tuple[int, int] = (96, 160), det: str | None = None
) -> Path:
    """root/imgs/ with one image per name (grey level 20 x its position + 20) and root/det.txt."""
    folder = root / "imgs"
    folder.mkdir(parents=True)
    for i, name in enumerate(names):
        cv2.imwrite(str(folder / name), np.full((*size, 3), 20 + 20 * i, np.uint8))
    if det is None:
        h, w = size
        det = "".join(
            f"{f},-1,{w // 4 + f},{h // 4},{max(w // 8, 2)},{max(h // 4, 2)},0.9,-1,-1,-1\n"
            for f in range(1, len(names) + 1)
        )
    (root / "det.txt").write_text(det)
    return folder


def put_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def put_plugin(root: Path) -> None:
    (root / "mydet.py").write_text(PLUGIN)


def prerun(root: Path, *argv: Any, cwd: str = ".") -> None:
    """Run a CLI command in a child (an earlier run whose outputs the case starts from)."""
    report = _in_child(Case("prerun", "-", "ok", tuple(str(a) for a in argv), cwd=cwd), root)
    assert report["exit"] in (0, 130), f"setup run failed: {report}"


def seq_with(det: str | None = None, gt: str | None = None) -> Callable[[Path], None]:
    """Setup: the rendered sequence with its det.txt and/or gt.txt replaced."""

    def setup(root: Path) -> None:
        seq = put_seq(root)
        if det is not None:
            (seq / "det" / "det.txt").write_text(det)
        if gt is not None:
            (seq / "gt" / "gt.txt").write_text(gt)

    return setup


def steps(*funcs: Callable[[Path], Any]) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        for func in funcs:
            func(root)

    return setup


PLUGIN = """
import os, signal
import cv2
import numpy as np

calls = 0
NOT_CALLABLE = 3

def _box():
    return np.array([[10.0, 10.0, 50.0, 60.0, 0.9, 0.0]])

def _count():
    global calls
    calls += 1
    return calls

def detect(frame):
    return _box()

def seen(frame):
    os.makedirs("out", exist_ok=True)
    with open("out/seen.txt", "a") as fh:
        fh.write(f"{int(round(float(frame.mean())))}\\n")
    return _box()

def paint(frame):
    frame[:] = 255
    return _box()

def paint_add(frame):
    frame += 1
    return _box()

def paint_cv2(frame):
    cv2.rectangle(frame, (0, 0), (20, 20), (255, 255, 255), -1)
    return _box()

def nan_boxes(frame):
    return np.array([[np.nan, 10, 50, 60, 0.9, 0]])

def inf_boxes(frame):
    return np.array([[10, 10, np.inf, 60, 0.9, 0]])

def huge_boxes(frame):
    return np.array([[10, 10, 1e300, 60, 0.9, 0]])

def strings(frame):
    return np.array([["a", "b", "c", "d", "e", "f"]])

def three_columns(frame):
    return np.zeros((2, 3))

def returns_none(frame):
    return None

def empty(frame):
    return np.zeros((0, 6))

def many(frame):
    rng = np.random.default_rng(_count())
    xy = rng.uniform(0, 4000, (20_000, 2))
    return np.column_stack([xy, xy + 8, rng.uniform(0.5, 1, 20_000), np.zeros(20_000)])

def sigterm_at_3(frame):
    if _count() == 3:
        os.kill(os.getpid(), signal.SIGTERM)
    return _box()

def ctrl_c_at_3(frame):
    if _count() == 3:
        raise KeyboardInterrupt
    return _box()

def fails_at_4(frame):
    if _count() >= 4:
        raise RuntimeError("model exploded")
    return _box()
"""


# --------------------------------------------------------------------------- output checks


def _lines(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.strip()]


def read_table(path: Path) -> np.ndarray:
    text = path.read_text().strip()
    if not text:
        return np.zeros((0, 10))
    return np.atleast_2d(np.loadtxt(path, delimiter=",", ndmin=2))


def summary(root: Path, out: str = "out") -> dict[str, Any]:
    return json.loads((root / out / "summary.json").read_text())


def warned(family: str, out: str = "out") -> Callable[[Path, str], None]:
    """Check: the run's summary.json `warnings` has one matching WARNED[family]."""

    def check(root: Path, output: str) -> None:
        warnings = summary(root, out).get("warnings") or []
        assert any(re.search(WARNED[family], w, re.I) for w in warnings), (warnings, output)

    return check


def all_of(*checks: Callable[[Path, str], None]) -> Callable[[Path, str], None]:
    def check(root: Path, output: str) -> None:
        for c in checks:
            c(root, output)

    return check


def valid_boxes(path: str) -> Callable[[Path, str], None]:
    """Check: the results file has rows, every box finite with w > 0 and h > 0."""

    def check(root: Path, output: str) -> None:
        rows = read_table(root / path)
        assert len(rows), output
        boxes = rows[:, 2:6]
        assert np.isfinite(boxes).all()
        bad = rows[(boxes[:, 2] <= 0) | (boxes[:, 3] <= 0)]
        assert not len(bad), f"{len(bad)} boxes with w or h <= 0, e.g. {bad[:3].tolist()}"

    return check


def last_frame(path: str, frame: int) -> Callable[[Path, str], None]:
    def check(root: Path, output: str) -> None:
        assert read_table(root / path)[:, 0].max() == frame, output

    return check


def exists(*paths: str) -> Callable[[Path, str], None]:
    def check(root: Path, output: str) -> None:
        for p in paths:
            assert (root / p).is_file() and (root / p).stat().st_size > 0, (p, output)

    return check


def says(family: str) -> Callable[[Path, str], None]:
    def check(root: Path, output: str) -> None:
        assert re.search(SAYS[family], output, re.I), output

    return check


def no_temporary_files(out: str = "out") -> Callable[[Path, str], None]:
    def check(root: Path, output: str) -> None:
        left = [p.name for p in (root / out).rglob("*") if ".tmp" in p.name]
        assert not left, left

    return check


# =========================================================================== 1. writes

# `track field.mp4 --out .` beside the video: the annotated video would be field.mp4.
for flag in ("--overwrite", "--no-progress"):
    case(
        "writes-beside-video" + ("-overwrite" if flag == "--overwrite" else ""),
        "writes",
        "error",
        "track", "field.mp4", "--dets", "det.txt", "--out", ".", "--embedder", "hsv",
        "--no-progress", flag,
        setup=put_video, outs=(), family="beside-video", not_said=r"results of an earlier run",
    )  # fmt: skip
case(
    "writes-beside-video-name-field",
    "writes",
    "error",
    "track", "{root}/in/cotton-0", "--out", "{root}", "--name", "field", "--embedder", "hsv",
    "--no-progress", "--overwrite",
    setup=steps(put_seq, put_video), outs=(), family="beside-video",
)  # fmt: skip
case(
    "writes-beside-video-no-video-ok",
    "writes",
    "ok",
    "track", "field.mp4", "--dets", "det.txt", "--out", ".", *FAST,
    setup=put_video, outs=(".",), check=exists("field.txt", "summary.json"),
)  # fmt: skip

# Output folders inside an input: the image folder, the det/ and gt/ folders' files.
INSIDE = {
    "img1": ("{root}/in/cotton-0/img1", None),
    "img1-sub": ("{root}/in/cotton-0/img1/out", None),
    "det-name": ("{root}/in/cotton-0/det", "det"),
    "gt-name": ("{root}/in/cotton-0/gt", "gt"),
}
for label, (out, name) in INSIDE.items():
    for video in ((), ("--no-video",)):
        case(
            f"writes-inside-{label}{'-novideo' if video else ''}",
            "writes",
            "error",
            "track", "{root}/in/cotton-0", "--out", out, *(("--name", name) if name else ()),
            "--embedder", "hsv", "--no-progress", "--overwrite", *video,
            setup=put_seq, outs=(), family="inside-input",
        )  # fmt: skip
case(
    "writes-inside-images-folder",
    "writes",
    "error",
    "track", "imgs", "--dets", "det.txt", "--out", "imgs", *FAST, "--overwrite",
    setup=lambda r: put_images(r, [f"{i:06d}.png" for i in range(1, 5)]), outs=(),
    family="inside-input",
)  # fmt: skip
case(
    "writes-batch-out-inside-in",
    "writes",
    "error",
    "batch", "{root}/in", "--out", "{root}/in/out", *FAST, *THREADS,
    setup=put_seq, outs=(), family="inside-input",
)  # fmt: skip
case(
    "writes-perturb-out-inside-img1",
    "writes",
    "error",
    "perturb", "{root}/in/cotton-0", "--level", "A", "--out", "{root}/in/cotton-0/img1",
    setup=put_seq, outs=(), family="inside-input",
)  # fmt: skip
for opt, target in (
    ("--json", "{root}/in/cotton-0/gt/gt.txt"),
    ("--csv", "{root}/res/cotton-0.txt"),
    ("--counts", "{root}/in/cotton-0/seqinfo.ini"),
):
    case(
        f"writes-eval{opt[1:]}-onto-input",
        "writes",
        "error",
        "eval", "--gt", "{root}/in", "--results", "{root}/res", opt, target,
        setup=steps(put_seq, lambda r: shutil.copytree(lib() / "results", r / "res")),
        outs=(), family="inside-input",
    )  # fmt: skip

# Bad --name values, each on three kinds of source, with and without --overwrite. A file at
# the place the name points to (x.txt, x.mp4 beside OUT) must survive.
BAD_NAMES = {
    "dotdot-x": "../x",
    "absolute": "{root}/victim/x",
    "a-slash-b": "a/b",
    "empty": "",
    "x-dotdot-y": "x/../../y",
    "dot-slash-x": "./x",
    "nul": "x\x00y",
}
SOURCES = {
    "seq": ("{root}/in/cotton-0",),
    "video": ("field.mp4", "--dets", "det.txt"),
    "images": ("imgs", "--dets", "det.txt"),
}
SOURCE_SETUP = {
    "seq": put_seq,
    "video": put_video,
    "images": lambda r: put_images(r, [f"{i:06d}.png" for i in range(1, 5)]),
}


def _victims(root: Path) -> None:
    for folder in (root, root / "victim"):
        folder.mkdir(exist_ok=True)
        for ext in (".txt", ".mp4"):
            (folder / f"x{ext}").write_text("the user's own file\n")


for label, bad in BAD_NAMES.items():
    for source, spec in SOURCES.items():
        for over in ((), ("--overwrite",)):
            case(
                f"writes-name-{label}-{source}{'-overwrite' if over else ''}",
                "writes",
                "error",
                "track", *spec, "--out", "out", "--name", bad, "--embedder", "hsv",
                "--no-progress", *over,
                setup=steps(SOURCE_SETUP[source], _victims), family="name",
            )  # fmt: skip

# --out that is a file, or below a file, for every command that writes.
WRITERS = {
    "track": ("track", "{root}/in/cotton-0", *FAST, "--out"),
    "batch": ("batch", "{root}/in", *FAST, *THREADS, "--out"),
    "demo": ("demo", "--frames", "2", "--embedder", "hsv", "--out"),
    "synth": ("synth", "cotton", "--frames", "2", "--width", "64", "--height", "48", "--out"),
    "perturb": ("perturb", "{root}/in/cotton-0", "--level", "A", "--out"),
    "tune": ("tune", "{root}/in", "--trials", "1", "--embedder", "hsv", *THREADS, "--out"),
    "experiment": ("experiment", "compare", "{root}/in", "--embedder", "none", "--out"),
    "eval-json": ("eval", "--gt", "{root}/in", "--results", "{root}/res", "--json"),
}


def _out_file_setup(root: Path) -> None:
    put_seq(root)
    shutil.copytree(lib() / "results", root / "res")
    (root / "file.txt").write_text("not a folder\n")


for command, argv in WRITERS.items():
    for label, out in (("is-a-file", "file.txt"), ("below-a-file", "file.txt/sub")):
        if command == "eval-json" and label == "is-a-file":
            out = "file.txt/scores.json"
            label = "in-a-file"
        case(
            f"writes-out-{label}-{command}",
            "writes",
            "error",
            *argv, out,
            setup=_out_file_setup, outs=(), family="out-file", not_said=r"Errno",
        )  # fmt: skip

# --overwrite replaces only what an earlier croptrack run wrote.
NOT_OURS = {
    "results": "cotton-0.txt",
    "counts": "counts.csv",
    "summary": "summary.json",
    "video": "cotton-0.mp4",
}
for label, name in NOT_OURS.items():
    for over in ((), ("--overwrite",)):
        video = () if label == "video" else ("--no-video",)
        case(
            f"writes-not-ours-{label}{'-overwrite' if over else ''}",
            "writes",
            "error",
            "track", "{root}/in/cotton-0", "--out", "out", "--embedder", "hsv", "--no-progress",
            *video, *over,
            setup=steps(put_seq, lambda r, n=name: put_text(r / "out" / n, "{}\n")),
            family="not-ours", not_said=r"results of an earlier run",
        )  # fmt: skip


def _earlier_run(video: bool) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        put_seq(root)
        prerun(root, "track", root / "in" / "cotton-0", "--out", root / "out", *FAST[:2],
               "--no-progress", *(() if video else ("--no-video",)))  # fmt: skip
        (root / "out" / "notes.txt").write_text("the user's notes\n")

    return setup


OURS = ("out/cotton-0.txt", "out/counts.csv", "out/summary.json")
case(
    "writes-overwrite-earlier-run-ok",
    "writes",
    "ok",
    "track", "{root}/in/cotton-0", "--out", "out", *FAST, "--overwrite",
    setup=_earlier_run(video=False), changes=(*OURS, "out/report.html"), check=exists(*OURS),
)  # fmt: skip
case(
    "writes-overwrite-earlier-run-refused-without-flag",
    "writes",
    "error",
    "track", "{root}/in/cotton-0", "--out", "out", *FAST,
    setup=_earlier_run(video=False), family="again",
)  # fmt: skip
case(
    "writes-overwrite-video-the-earlier-run-did-not-write",
    "writes",
    "error",
    "track", "{root}/in/cotton-0", "--out", "out", "--embedder", "hsv", "--no-progress",
    "--overwrite",
    setup=steps(_earlier_run(video=False), lambda r: put_text(r / "out/cotton-0.mp4", "mine")),
    family="not-ours",
)  # fmt: skip
case(
    "writes-batch-overwrite-folder-not-in-manifest",
    "writes",
    "error",
    "batch", "{root}/in", "--out", "out", *FAST, *THREADS, "--overwrite",
    setup=steps(put_seq, lambda r: put_text(r / "out/cotton-0/cotton-0.txt", "mine\n")),
    family="not-ours",
)  # fmt: skip

# synth and demo into a folder with an earlier render / earlier results.
SYNTH = ("synth", "cotton", "--frames", "3", "--width", "64", "--height", "48", "--out", "out")
case(
    "writes-synth-again",
    "writes",
    "error",
    *SYNTH,
    setup=lambda r: prerun(r, *SYNTH), family="again",
)  # fmt: skip
case(
    "writes-synth-again-fewer-frames",
    "writes",
    "error",
    *SYNTH[:2], "--frames", "2", *SYNTH[4:],
    setup=lambda r: prerun(r, *SYNTH), family="again",
)  # fmt: skip
case(
    "writes-synth-beside-user-files-ok",
    "writes",
    "ok",
    *SYNTH,
    setup=lambda r: put_text(r / "out" / "notes.txt", "mine\n"),
    check=lambda r, o: None if any((r / "out").glob("*/img1/*")) else pytest.fail(o),
)  # fmt: skip
DEMO = ("demo", "--frames", "2", "--embedder", "hsv", "--out", "out")


def _earlier_demo(root: Path) -> None:
    """Setup: OUT holds an earlier demo's results (run once, copied)."""
    done = lib() / "demo-out"
    if not done.exists():
        prerun(lib(), *DEMO[:-1], done)
    shutil.copytree(done, root / "out")


case("writes-demo-twice", "writes", "error", *DEMO, setup=_earlier_demo,
     family="again", limit_s=TIME_LIMIT_S)  # fmt: skip
case("writes-demo-over-user-metrics", "writes", "error", *DEMO,
     setup=lambda r: put_text(r / "out" / "metrics.json", "{}\n"), family="again",
     limit_s=TIME_LIMIT_S)  # fmt: skip

# SIGTERM is Ctrl-C: the frames so far are kept, no temporary file is left.
for label, func, code in (("sigterm", "sigterm_at_3", 143), ("ctrl-c", "ctrl_c_at_3", 130)):
    for video in ((), ("--no-video",)):
        case(
            f"writes-{label}-keeps-frames{'-novideo' if video else ''}",
            "writes",
            "ok",
            "track", "{root}/in/cotton-0", "--detector", f"mydet:{func}", "--out", "out",
            "--embedder", "hsv", "--no-progress", *video,
            setup=steps(put_seq, put_plugin), codes=(code,),
            check=all_of(
                no_temporary_files(),
                lambda r, o: None if summary(r)["interrupted"] else pytest.fail(o),
            ),
        )  # fmt: skip


# =========================================================================== 2. silent


def _paired(expected_levels: list[int]) -> Callable[[Path, str], None]:
    """Check: the detector saw the frames in frame-number order (their grey levels)."""

    def check(root: Path, output: str) -> None:
        seen = [int(v) for v in (root / "out" / "seen.txt").read_text().split()]
        assert seen == expected_levels, (seen, output)

    return check


def _drop_image(index: int) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        (put_seq(root) / "img1" / f"{index:06d}.jpg").unlink()

    return setup


for missing in (1, 3, 5):
    case(
        f"silent-missing-image-{missing}",
        "silent",
        "ok",
        "track", "{root}/in/cotton-0", "--out", "out", *FAST,
        setup=_drop_image(missing),
        check=all_of(warned("missing-image"), last_frame("out/cotton-0.txt", N_FRAMES)),
    )  # fmt: skip
case(
    "silent-missing-image-3-default-embedder",
    "silent",
    "ok",
    "track", "{root}/in/cotton-0", "--out", "out", "--no-video", "--no-progress",
    setup=_drop_image(3), limit_s=TIME_LIMIT_S,
    check=all_of(warned("missing-image"), last_frame("out/cotton-0.txt", N_FRAMES)),
)  # fmt: skip
case(
    "silent-missing-image-3-with-video",
    "silent",
    "ok",
    "track", "{root}/in/cotton-0", "--out", "out", "--embedder", "hsv", "--no-progress",
    setup=_drop_image(3),
    check=all_of(warned("missing-image"), exists("out/cotton-0.mp4")),
)  # fmt: skip

# Images paired by the number in their names: 1.png ... 12.png sort as text 1, 10, 11, 12, 2.
UNPADDED = [f"{i}.png" for i in range(1, 13)]
LEVELS = [20 + 20 * i for i in range(12)]  # put_images paints image k (0-based) 20 + 20 k
case(
    "silent-unpadded-names-detector-order",
    "silent",
    "ok",
    "track", "imgs", "--detector", "mydet:seen", "--out", "out", *FAST,
    setup=steps(lambda r: put_images(r, UNPADDED), put_plugin), check=_paired(LEVELS),
)  # fmt: skip
case(
    "silent-gap-in-numbers-detector-order",
    "silent",
    "ok",
    "track", "imgs", "--detector", "mydet:seen", "--out", "out", *FAST,
    setup=steps(lambda r: put_images(r, [f"frame_{i:03d}.png" for i in (1, 2, 4, 5)]),
                put_plugin),
    check=all_of(_paired(LEVELS[:4]), warned("missing-image")),
)  # fmt: skip
case(
    "silent-unpadded-names-dets-last-frame",
    "silent",
    "ok",
    "track", "imgs", "--dets", "det.txt", "--out", "out", *FAST,
    setup=lambda r: put_images(r, UNPADDED), check=last_frame("out/imgs.txt", 12),
)  # fmt: skip

# Every preset writes valid boxes on noisy streams (fasttracker wrote negative widths).
for preset in PRESETS:
    for seed in (0, 1):
        case(
            f"silent-valid-boxes-{preset}-{seed}",
            "silent",
            "ok",
            "track", "{root}/s", "--no-images", "--width", "640", "--height", "480", "--config",
            preset, "--out", "out", "--name", "r", "--min-track-length", "1", *FAST,
            setup=lambda r, s=seed: put_text(r / "s/det/det.txt",
                                             (lib() / "noisy" / f"det{s}.txt").read_text()),
            check=valid_boxes("out/r.txt"),
        )  # fmt: skip

# A singular, zero, NaN or absurd warp is refused; a plausible one keeps the ids.
DETS = [[10, 10, 50, 60, 0.9], [100, 100, 140, 160, 0.8], [200, 40, 230, 90, 0.85]]


def _warp_call(warp: Any, expect_ids: bool = False) -> Callable[[Path], None]:
    def call(root: Path) -> None:
        from croptrack import CropTrack, TrackerConfig

        tracker = CropTrack(TrackerConfig(camera_motion="none"))
        dets = np.array(DETS, float)
        for _ in range(5):
            before = tracker.update(dets)
        after = tracker.update(dets, warp=np.array(warp, float))
        if expect_ids:
            assert sorted(after[:, 4]) == sorted(before[:, 4]), (before, after)

    return call


BAD_WARPS = {
    "zeros-2x3": np.zeros((2, 3)),
    "zeros-3x3": np.zeros((3, 3)),
    "nan": np.full((2, 3), np.nan),
    "inf": [[np.inf, 0, 0], [0, 1, 0]],
    "singular": [[1, 2, 0], [2, 4, 0]],
    "scale-1e6": [[1e6, 0, 0], [0, 1e6, 0]],
    "scale-1e-9": [[1e-9, 0, 0], [0, 1e-9, 0]],
    "shift-1e300": [[1, 0, 1e300], [0, 1, 0]],
    "projective-nan": [[1, 0, 0], [0, 1, 0], [np.nan, 0, 1]],
    "shape-2x2": np.eye(2),
    "shape-4x4": np.eye(4),
}
for label, warp in BAD_WARPS.items():
    case(f"silent-warp-{label}", "silent", "error", call=_warp_call(warp), family="warp")
case("silent-warp-identity-ok", "silent", "ok", call=_warp_call(np.eye(3), expect_ids=True))
case("silent-warp-shift-ok", "silent", "ok",
     call=_warp_call([[1, 0, 2], [0, 1, -1]], expect_ids=True))  # fmt: skip

# Boxes of 1e300 in a det.txt (and gt, results) are refused naming the file and line.
BASE_ROW = [1, -1, 10, 20, 30, 40, 0.9, -1, -1, -1]
for column, label in ((2, "x"), (3, "y"), (4, "w"), (5, "h")):
    for value in ("1e300", "-1e300"):
        row = list(BASE_ROW)
        row[column] = value
        det = "1,-1,5,5,20,20,0.9,-1,-1,-1\n" + ",".join(map(str, row)).replace("1,", "2,", 1)
        case(
            f"silent-det-{label}-{value}",
            "silent",
            "error",
            "track", "{root}/in/cotton-0", "--out", "out", *FAST,
            setup=seq_with(det=det + "\n"), family="det-line",
        )  # fmt: skip


def _huge_update(root: Path) -> None:
    from croptrack import CropTrack

    CropTrack().update(np.array([[10, 10, 1e300, 60, 0.9], [10, 10, 50, 60, 0.9]]))


case("silent-update-box-1e300", "silent", "error", call=_huge_update, match=r"box|dets|finite")
GT_1E300 = "1,1,10,10,20,20,1,1,1\n2,1,1e300,10,20,20,1,1,1\n"
case("silent-eval-gt-1e300", "silent", "error",
     "eval", "--gt", "{root}/in", "--results", "{root}/res",
     setup=steps(seq_with(gt=GT_1E300), lambda r: shutil.copytree(lib() / "results", r / "res")),
     outs=(), family="gt-line")  # fmt: skip
case("silent-eval-results-1e300", "silent", "error",
     "eval", "--gt", "{root}/in", "--results", "{root}/res",
     setup=steps(put_seq, lambda r: put_text(r / "res/cotton-0.txt",
                                             "1,1,10,10,1e300,20,1,-1,-1,-1\n")),
     outs=(), family="results-line")  # fmt: skip


# The feature cache keys on the model's content.
def _cache_after_model_change(root: Path) -> None:
    from croptrack.experiments import cached_features
    from croptrack.experiments.sequences import compute_features
    from test_appearance_onnx import save_model

    seq, model = root / "in" / "cotton-0", root / "model.onnx"
    first = cached_features(seq, f"onnx:{model}", root / "out")[0]
    save_model(model, ["N", 3, 16, 16], pool=True)  # another model under the same name
    fresh = compute_features(seq, f"onnx:{model}")
    again = cached_features(seq, f"onnx:{model}", root / "out")[0]
    assert not np.allclose(first, fresh), "the two models should give other features"
    np.testing.assert_allclose(again, fresh, atol=1e-6)


def _save_flipping_model(root: Path) -> None:
    """A 'Re-ID model' (mean of each channel, reversed): other features than save_model's."""
    from onnx import TensorProto, helper, save

    nodes = [
        helper.make_node("GlobalAveragePool", ["images"], ["pooled"]),
        helper.make_node("Flatten", ["pooled"], ["flat"], axis=1),
        helper.make_node("Neg", ["flat"], ["negated"]),
        helper.make_node("Exp", ["negated"], ["embedding"]),
    ]
    graph = helper.make_graph(
        nodes,
        "flip",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["N", 3, 16, 16])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", 3])],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    save(model, str(root / "model.onnx"))


case("silent-feature-cache-model-replaced", "silent", "ok", call=_cache_after_model_change,
     setup=steps(put_seq, _save_flipping_model), changes=("model.onnx",),
     limit_s=TIME_LIMIT_S)  # fmt: skip


def _with_npy(values: Any = None, dtype: Any = np.float32, rows: int | None = None) -> Callable:
    """Setup: the sequence with det/det.npy (features for precomputed), `values` filling it."""

    def setup(root: Path) -> None:
        seq = put_seq(root)
        n = len((seq / "det" / "det.txt").read_text().splitlines()) if rows is None else rows
        feats = np.random.default_rng(0).random((n, 8)).astype(dtype)
        if values is not None:
            feats[n // 2, 0] = values
        np.save(seq / "det" / "det.npy", feats, allow_pickle=False)

    return setup


case(
    "silent-precomputed-no-images",
    "silent",
    "ok",
    "track", "{root}/in/cotton-0", "--embedder", "precomputed", "--no-images", "--out", "out",
    "--no-video", "--no-progress",
    setup=_with_npy(),
    check=lambda r, o: None if summary(r)["embedder"] == "precomputed"
    or any(re.search(WARNED["precomputed"], w, re.I) for w in summary(r).get("warnings", []))
    else pytest.fail(f"det.npy dropped without a word: {summary(r)['embedder']}"),
)  # fmt: skip
case("silent-precomputed-with-images-ok", "silent", "ok",
     "track", "{root}/in/cotton-0", "--embedder", "precomputed", "--out", "out", "--no-video",
     "--no-progress", setup=_with_npy(), check=exists("out/cotton-0.txt"))  # fmt: skip

# A plug-in detector cannot draw on the frame it is given.
for func in ("paint", "paint_add", "paint_cv2"):
    case(
        f"silent-plugin-writes-frame-{func}",
        "silent",
        "error",
        "track", "{root}/in/cotton-0", "--detector", f"mydet:{func}", "--out", "out",
        "--embedder", "hsv", "--no-progress",
        setup=steps(put_seq, put_plugin), family="read-only",
    )  # fmt: skip

# frame_rate in a YAML configuration is refused (as --set frame_rate is), not replaced: by
# track as its error, by batch as each source's failure (exit code 1, said in the manifest).
YAML_RATE = "frame_rate: 10\n"


def _source_failed(family: str) -> Callable[[Path, str], None]:
    def check(root: Path, output: str) -> None:
        entry = json.loads((root / "out" / "manifest.json").read_text())["sources"]["cotton-0"]
        assert entry["status"] == "failed" and re.search(EXPECT[family], entry["error"]), entry

    return check


case("silent-yaml-frame-rate-track", "silent", "error",
     "track", "{root}/in/cotton-0", *FAST, "--out", "out", "--config", "{root}/my.yaml",
     setup=steps(put_seq, lambda r: put_text(r / "my.yaml", YAML_RATE)),
     family="frame_rate")  # fmt: skip
case("silent-yaml-frame-rate-batch", "silent", "ok",
     "batch", "{root}/in", *FAST, *THREADS, "--out", "out", "--config", "{root}/my.yaml",
     setup=steps(put_seq, lambda r: put_text(r / "my.yaml", YAML_RATE)), codes=(1,),
     check=_source_failed("frame_rate"))  # fmt: skip


# --classes on an ONNX detector whose classes are {0: cotton, 1: weed}.
def _put_model(root: Path, **kw: Any) -> None:
    from test_onnx_detector import NAMES, save_model, v8_output

    kw.setdefault("names", NAMES)
    save_model(root / "det.onnx", v8_output(), **kw)


ONNX_TRACK = ("track", "{root}/in/cotton-0", "--out", "out", *FAST)
for label, classes in {"7": "7", "2": "2", "minus-1": "-1", "tractor": "tractor",
                       "0-and-7": "0,7", "empty": ""}.items():  # fmt: skip
    case(
        f"silent-classes-{label}",
        "silent",
        "error",
        *ONNX_TRACK, "--detector", "onnx:{root}/det.onnx", "--classes", classes,
        setup=steps(put_seq, _put_model), family="classes", limit_s=TIME_LIMIT_S,
    )  # fmt: skip
for label, classes in {"1": "1", "weed": "weed", "0-1": "0,1"}.items():
    case(
        f"silent-classes-{label}-ok",
        "silent",
        "ok",
        *ONNX_TRACK, "--detector", "onnx:{root}/det.onnx", "--classes", classes,
        setup=steps(put_seq, _put_model), check=exists("out/cotton-0.txt"), limit_s=TIME_LIMIT_S,
    )  # fmt: skip

# Quiet zeros: an empty det.txt, a detector that never finds anything.
for label, det in (("empty", ""), ("blank-lines", "\n\n\n"), ("spaces", "  \n")):
    case(f"silent-empty-det-{label}", "silent", "ok", "track", "{root}/in/cotton-0",
         "--out", "out", *FAST, setup=seq_with(det=det),
         check=warned("empty-det"))  # fmt: skip
case("silent-detector-finds-nothing", "silent", "ok",
     "track", "{root}/in/cotton-0", "--detector", "mydet:empty", "--out", "out", *FAST,
     setup=steps(put_seq, put_plugin), check=warned("no-detections"))  # fmt: skip


# eval: names that match no sequence are an error; a partial result is said.
def _results(root: Path, names: tuple[str, ...] = ("cotton-0",)) -> None:
    (root / "res").mkdir()
    for name in names:
        shutil.copy(lib() / "results" / "cotton-0.txt", root / "res" / f"{name}.txt")


EVAL = ("eval", "--gt", "{root}/in", "--results", "{root}/res")
case("silent-eval-no-name-matches", "silent", "error", *EVAL,
     setup=steps(put_seq, lambda r: _results(r, ("other",))), outs=(),
     family="eval-match")  # fmt: skip
case("silent-eval-seqs-match-nothing", "silent", "error", *EVAL, "--seqs", "nope",
     setup=steps(put_seq, _results), outs=(), family="eval-match")  # fmt: skip
case("silent-eval-empty-results", "silent", "error", *EVAL,
     setup=steps(put_seq, lambda r: _results(r, ())), outs=(), family="eval-match")  # fmt: skip
case("silent-eval-empty-gt", "silent", "error", *EVAL,
     setup=steps(lambda r: (r / "in").mkdir(), _results), outs=(),
     family="eval-match")  # fmt: skip
case("silent-eval-ok", "silent", "ok", *EVAL, setup=steps(put_seq, _results), outs=(),
     check=lambda r, o: None if "cotton-0" in o else pytest.fail(o))  # fmt: skip


def _partial(func: str) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        put_seq(root)
        put_plugin(root)
        (root / "res").mkdir()
        report = _in_child(
            Case("prerun", "-", "ok", tuple(map(str, (
                "track", root / "in" / "cotton-0", "--detector", f"mydet:{func}", "--out",
                root / "res", *FAST)))),
            root,
        )  # fmt: skip
        assert report["exit"] != 0, report

    return setup


for label, func in (("interrupted", "ctrl_c_at_3"), ("failed", "fails_at_4")):
    case(f"silent-eval-partial-{label}", "silent", "ok", *EVAL, setup=_partial(func), outs=(),
         check=says("eval-partial"))  # fmt: skip


# =========================================================================== 3. bounded

for option, values in {
    "--fp-rate": ("1e6", "inf", "nan", "-1", "1e300"),
    "--fn-rate": ("2", "-0.1", "nan"),
    "--ln-prob": ("1.5", "nan", "-1"),
}.items():
    for value in values:
        case(
            f"bounded-perturb{option[1:]}-{value}",
            "bounded",
            "error",
            "perturb", "{root}/in/cotton-0", "--level", "A", "--out", "out", option, value,
            setup=put_seq, family="rate",
        )  # fmt: skip


def _many_boxes(n: int, frames: int = 3) -> str:
    rng = np.random.default_rng(0)
    rows = []
    for f in range(1, frames + 1):
        xy = rng.uniform(0, 3990, (n, 2))
        rows += [f"{f},-1,{x:.1f},{y:.1f},8,8,{s:.2f},-1,-1,-1" for (x, y), s in
                 zip(xy, rng.uniform(0.2, 1, n), strict=True)]  # fmt: skip
    return "\n".join(rows) + "\n"


for preset in ("default", "bytetrack", "hungarian"):
    case(
        f"bounded-10000-boxes-a-frame-{preset}",
        "bounded",
        "ok",
        "track", "{root}/s", "--no-images", "--width", "4000", "--height", "4000", "--config",
        preset, "--out", "out", "--name", "r", *FAST,
        setup=lambda r: put_text(r / "s/det/det.txt", _many_boxes(10_000)), limit_s=TIME_LIMIT_S,
        check=warned("many-boxes"),
    )  # fmt: skip
# One far box makes --no-images guess 16k x 16k blank frames (800 MB each if they were made):
# tracked without them, the video drawn at most 1920 px a side. Before: 3 GB and 20 s.
for video in ((), ("--no-video",)):
    case(f"bounded-blank-frames-16k{'-novideo' if video else ''}", "bounded", "ok",
         "track", "{root}/s", "--no-images", "--out", "out", "--name", "r", "--embedder", "hsv",
         "--no-progress", *video,
         setup=lambda r: put_text(r / "s/det/det.txt", "1,-1,16000,16000,300,300,0.9,-1,-1,-1\n"
                                  "2,-1,16002,16001,300,300,0.9,-1,-1,-1\n"),
         limit_s=TIME_LIMIT_S, check=exists("out/r.txt"))  # fmt: skip
case("bounded-20000-boxes-from-a-detector", "bounded", "ok",
     "track", "imgs", "--detector", "mydet:many", "--out", "out", *FAST,
     setup=steps(lambda r: put_images(r, ["1.png", "2.png", "3.png"]), put_plugin),
     limit_s=TIME_LIMIT_S, check=warned("many-boxes"))  # fmt: skip


def _update_many(root: Path) -> None:
    from croptrack import CropTrack

    tracker = CropTrack()
    rng = np.random.default_rng(0)
    for _ in range(3):
        xy = rng.uniform(0, 4000, (10_000, 2))
        tracker.update(np.column_stack([xy, xy + 8, rng.uniform(0.5, 1, 10_000)]))


case("bounded-update-10000-boxes", "bounded", "ok", call=_update_many, limit_s=TIME_LIMIT_S)


def _hd_setup(root: Path) -> None:
    video = _hd_video()
    os.link(video, root / "hd.mp4")
    os.link(lib() / "hd-det.txt", root / "det.txt")


HD = ("track", "hd.mp4", "--dets", "det.txt", "--out", "out", "--set", "camera_motion=none",
      "--embedder", "hsv", "--no-video", "--no-progress")  # fmt: skip
for label, extra in {
    "container-10000fps": (),
    "fps-3000": ("--fps", "3000"),
    "min-hits-1000": ("--fps", "30", "--set", "min_hits=1000"),
}.items():
    case(f"bounded-backfill-{label}", "bounded", "ok", *HD, *extra, setup=_hd_setup,
         limit_s=TIME_LIMIT_S, check=exists("out/hd.txt"))  # fmt: skip


def png(width: int, height: int) -> bytes:
    """A PNG whose header says width x height, with a tiny (truncated) image payload."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    payload = zlib.compress(b"\x00" * 4096)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", payload)
        + chunk(b"IEND", b"")
    )


PNG_SIZES = {"20000x20000": (20000, 20000), "65535x65535": (65535, 65535),
             "100000x4000": (100_000, 4000), "4000x100000": (4000, 100_000)}  # fmt: skip
for label, (w, h) in PNG_SIZES.items():
    case(
        f"bounded-png-{label}-alone",
        "bounded",
        "error",
        "track", "imgs", "--dets", "det.txt", "--out", "out", *FAST,
        setup=lambda r, w=w, h=h: (
            put_images(r, [], det="1,-1,10,10,20,20,0.9,-1,-1,-1\n"),
            (r / "imgs" / "000001.png").write_bytes(png(w, h)),
        ),
        family="png-size",
    )  # fmt: skip
case(
    "bounded-png-20000x20000-among-frames",
    "bounded",
    "error",
    "track", "imgs", "--dets", "det.txt", "--out", "out", *FAST,
    setup=lambda r: (put_images(r, [f"{i:06d}.png" for i in range(1, 6)]),
                     (r / "imgs" / "000003.png").write_bytes(png(20000, 20000))),
    family="png-size",
)  # fmt: skip
case(
    "bounded-png-20000x20000-named-jpg-in-seq",
    "bounded",
    "error",
    "track", "{root}/in/cotton-0", "--out", "out", *FAST,
    setup=lambda r: (put_seq(r) / "img1" / "000003.jpg").write_bytes(png(20000, 20000)),
    family="png-size",
)  # fmt: skip


def _fixed_input_detector(shape: list[int]) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        from test_onnx_detector import save_model, v8_output

        put_seq(root)
        save_model(root / "det.onnx", v8_output(), size=tuple(shape))

    return setup


for label, shape in (("20000x20000", [20000, 20000]), ("1x100000000", [1, 100_000_000])):
    case(f"bounded-onnx-detector-input-{label}", "bounded", "error",
         *ONNX_TRACK, "--detector", "onnx:{root}/det.onnx",
         setup=_fixed_input_detector(shape), family="model-size")  # fmt: skip


def _fixed_input_embedder(root: Path) -> None:
    from test_appearance_onnx import save_model

    put_seq(root)
    save_model(root / "emb.onnx", ["N", 3, 20000, 20000])


case("bounded-onnx-embedder-input-20000x20000", "bounded", "error",
     "track", "{root}/in/cotton-0", "--embedder", "onnx:{root}/emb.onnx", "--out", "out",
     "--no-video", "--no-progress", setup=_fixed_input_embedder,
     family="model-size")  # fmt: skip

SPEC_VALUES = {
    "size": ("100000", "0", "-1", "nan", "1e300", "99999999999999999999", "abc"),
    "conf": ("nan", "2", "-1", "inf"),
    "iou": ("nan", "2", "-0.5"),
    "max_det": ("0", "-1", "1000000000000"),
    "threads": ("0", "-1", "100000"),
}
for key, values in SPEC_VALUES.items():
    for value in values:
        case(
            f"bounded-onnx-spec-{key}-{value}",
            "bounded",
            "error",
            *ONNX_TRACK, "--detector", f"onnx:{{root}}/det.onnx?{key}={value}",
            setup=steps(put_seq, lambda r: _put_model(r, size=("H", "W"))), family="spec",
        )  # fmt: skip


def _legacy_call(tensors: dict[str, tuple[Any, ...]]) -> Callable[[Path], None]:
    def call(root: Path) -> None:
        from croptrack.appearance.torch_weights import read_legacy_state_dict

        state = read_legacy_state_dict(root / "w.pt")
        total = sum(v.nbytes for v in state.values())
        assert total < 2**20, f"a {os.path.getsize(root / 'w.pt')}-byte file became {total} bytes"

    return call


def _legacy_setup(tensors: dict[str, tuple[Any, ...]]) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        from test_appearance import write_legacy_torch

        write_legacy_torch(root / "w.pt", tensors, pytest.MonkeyPatch())

    return setup


ONE = np.ones(4, np.float32)
LEGACY = {
    "stride-0": {"w": (ONE, 0, (20000, 20000), (0, 0))},
    "stride-0-one-axis": {"w": (ONE, 0, (4, 50_000_000), (1, 0))},
    "size-beyond-storage": {"w": (ONE, 0, (20000, 20000), (20000, 1))},
    "offset-beyond-storage": {"w": (ONE, 1_000_000, (2,), (1,))},
    "negative-stride": {"w": (ONE, 3, (4,), (-1,))},
    "negative-size": {"w": (ONE, 0, (-4,), (1,))},
}
for label, tensors in LEGACY.items():
    case(f"bounded-legacy-pt-{label}", "bounded", "error", call=_legacy_call(tensors),
         setup=_legacy_setup(tensors), family="weights")  # fmt: skip


# A FIFO where a file is read: an error or skip, never a hang.
def _fifo(where: str) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        put_images(root, [f"{i:06d}.png" for i in range(1, 5)])
        put_seq(root)
        (root / where).unlink(missing_ok=True)
        os.mkfifo(root / where)

    return setup


for label, argv, where in (
    ("x-jpg-in-images", ("track", "imgs", "--dets", "det.txt"), "imgs/x.jpg"),
    ("frame-in-img1", ("track", "{root}/in/cotton-0"), "in/cotton-0/img1/000003.jpg"),
    ("as-dets", ("track", "imgs", "--dets", "fifo.txt"), "fifo.txt"),
    ("as-config", ("track", "{root}/in/cotton-0", "--config", "{root}/fifo.yaml"), "fifo.yaml"),
    ("as-video", ("track", "{root}/fifo.mp4", "--dets", "det.txt"), "fifo.mp4"),
):
    case(f"bounded-fifo-{label}", "bounded", "error", *argv, "--out", "out", *FAST,
         setup=_fifo(where), family="fifo")  # fmt: skip
case("bounded-fifo-as-gt", "bounded", "error", *EVAL,
     setup=steps(put_seq, _results, lambda r: (
         (r / "in/cotton-0/gt/gt.txt").unlink(), os.mkfifo(r / "in/cotton-0/gt/gt.txt"))),
     outs=(), family="fifo")  # fmt: skip

# Every numeric option of track, synth, tune, eval and demo checked.
TRACK = ("track", "{root}/in/cotton-0", "--out", "out", *FAST)
BLANK = ("track", "{root}/in/cotton-0", "--out", "out", "--no-images", *FAST)
NUMERIC = {
    (TRACK, "--fps"): ("0", "-1", "nan", "inf", "-inf", "1e300"),
    (BLANK + ("--height", "480"), "--width"): ("0", "-1", "100000", "1" + "0" * 30),
    (BLANK + ("--width", "640"), "--height"): ("0", "-1", "100000"),
    (TRACK, "--min-track-length"): ("0", "-1"),
    (TRACK, "--crop-size"): ("0x0", "100000x100000", "-1x5", "nanxnan", "1e300x1", "64x64x3"),
    (("track", "{root}/in/cotton-0", "--out", "out", "--embedder", "hsv", "--no-progress"),
     "--video-width"): ("-1", "nan"),
    (SYNTH[:-2] + ("--out", "out"), "--sequences"): ("0", "-1"),
    (("synth", "cotton", "--width", "64", "--height", "48", "--out", "out"), "--frames"):
        ("0", "-1"),
    (("synth", "cotton", "--frames", "2", "--height", "48", "--out", "out"), "--width"):
        ("0", "-1", "100000"),
    (("synth", "cotton", "--frames", "2", "--width", "64", "--out", "out"), "--height"):
        ("0", "100000"),
    (SYNTH, "--density"): ("nan", "-1", "1e6", "inf"),
    (SYNTH, "--difficulty"): ("nan", "2", "-1"),
    (SYNTH, "--fps"): ("0", "nan", "-1"),
    (SYNTH, "--frame-step"): ("0", "-1"),
    (("tune", "{root}/in", "--embedder", "hsv", *THREADS, "--out", "out"), "--trials"):
        ("0", "-1"),
    (("tune", "{root}/in", "--grid", "--embedder", "hsv", *THREADS, "--out", "out"),
     "--grid-points"): ("0", "-1", "1000000"),
    (EVAL, "--min-track-length"): ("0", "-1"),
    (DEMO, "--frames"): ("0", "1"),
}  # fmt: skip
for (argv, option), values in NUMERIC.items():
    command = argv[0]
    for value in values:
        case(
            f"bounded-{command}{option[1:]}-{value[:12]}",
            "bounded",
            "error",
            *argv, option, value,
            setup=put_seq, match=option[2:].replace("-", "[-_ ]"),
            outs=("out",) if command != "eval" else (),
        )  # fmt: skip


# Every numeric tracker parameter: NaN, -1 and an absurd size are refused naming the key.
def _numeric_fields() -> dict[str, type]:
    from croptrack.config import _TYPES  # top-level fields and SECTION.key

    numeric = {int: int, float: float, float | None: float}  # None: the section's "off"
    return {
        key: numeric[kind]
        for key, kind in _TYPES.items()
        if kind in numeric and key != "frame_rate"
    }


for key, kind in _numeric_fields().items():
    values = ["nan", "-1"] + (["1" + "0" * 30] if kind is int else ["inf"])
    if key in ("first.delta", "second.delta"):
        values = ["nan", "-1"]  # inf is a valid 'no gate'
    for value in values:
        case(
            f"bounded-set-{key}-{value[:8]}",
            "bounded",
            "error",
            *TRACK, "--set", f"{key}={value}",
            setup=put_seq, match=key,
        )  # fmt: skip

BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{b}: &{b} [{', '.join(['*' + a] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)
for label, text in (
    ("alias-bomb", BOMB + "lifecycle: {track_buffer: 30}\n"),
    ("track-buffer-nan", "lifecycle:\n  track_buffer: .nan\n"),
    ("track-buffer-inf", "lifecycle:\n  track_buffer: .inf\n"),
    ("min-hits-huge", "lifecycle:\n  min_hits: 1" + "0" * 40 + "\n"),
):
    case(f"bounded-yaml-{label}", "bounded", "error", *TRACK, "--config", "{root}/my.yaml",
         setup=steps(put_seq, lambda r, t=text: put_text(r / "my.yaml", t)),
         family="config")  # fmt: skip


# =========================================================================== 4. tracebacks


def _wide_images(w: int, h: int) -> Callable[[Path], None]:
    """Setup: three w x h images, one still box a frame centred at (w / 2, h / 2)."""

    def setup(root: Path) -> None:
        bw, bh = max(w // 4, 2), max(h // 4, 2)
        box = f"{w / 2 - bw / 2},{h / 2 - bh / 2},{bw},{bh}"
        det = "".join(f"{f},-1,{box},0.9,-1,-1,-1\n" for f in (1, 2, 3))
        put_images(root, ["1.png", "2.png", "3.png"], size=(h, w), det=det)

    return setup


def _full_size(w: int, h: int) -> Callable[[Path, str], None]:
    """Check: the tracks' box centres are the frame's centre in full-size pixels (2 %)."""

    def check(root: Path, output: str) -> None:
        rows = read_table(root / "out" / "imgs.txt")
        cx, cy = rows[:, 2] + rows[:, 4] / 2, rows[:, 3] + rows[:, 5] / 2
        assert np.allclose(cx, w / 2, atol=0.02 * w + 1), cx
        assert np.allclose(cy, h / 2, atol=0.02 * h + 1), cy

    return check


for w, h in ((8200, 16), (16, 8200), (8192, 16), (10000, 10)):
    case(
        f"traceback-video-frame-{w}x{h}",
        "traceback",
        "ok",
        "track", "imgs", "--dets", "det.txt", "--out", "out", "--embedder", "hsv",
        "--no-progress", "--min-track-length", "1", "--set", "min_hits=1",
        setup=_wide_images(w, h), limit_s=TIME_LIMIT_S,
        check=all_of(exists("out/imgs.mp4"), warned("wide-video"), no_temporary_files(),
                     _full_size(w, h)),
    )  # fmt: skip

case("traceback-tune-grid-points-10", "traceback", "error",
     "tune", "{root}/in", "--grid", "--grid-points", "10", "--embedder", "hsv", *THREADS,
     "--out", "out", setup=put_seq, family="grid", limit_s=TIME_LIMIT_S)  # fmt: skip
case("traceback-tune-grid-points-2-params-ok", "traceback", "ok",
     "tune", "{root}/in", "--grid", "--grid-points", "2", "--params", "track_high_thresh",
     "--embedder", "hsv", *THREADS, "--no-progress", "--out", "out", setup=put_seq,
     limit_s=TIME_LIMIT_S, check=exists("out/best.yaml"))  # fmt: skip


def _batch_out() -> Path:
    """A batch's OUT over the shared sequence (made once): its manifest is edited by cases."""
    out = lib() / "batch-out"
    if not out.exists():
        prerun(lib(), "batch", lib() / "data", "--out", out, *FAST, *THREADS)
    return out


def _manifest(edit: Callable[[dict], Any] | str) -> Callable[[Path], None]:
    """Setup: an earlier batch whose source failed, its manifest.json then edited by `edit`."""

    def setup(root: Path) -> None:
        put_seq(root)
        shutil.copytree(_batch_out(), root / "out")
        path = root / "out" / "manifest.json"
        data = json.loads(path.read_text())
        data["sources"]["cotton-0"].update(status="failed", error="RuntimeError: x")
        if isinstance(edit, str):
            path.write_text(edit)
        else:
            edit(data)
            path.write_text(json.dumps(data))

    return setup


MANIFESTS = {
    "runs-a-string": lambda d: d["sources"]["cotton-0"].update(runs="x"),
    "runs-null": lambda d: d["sources"]["cotton-0"].update(runs=None),
    "entry-a-list": lambda d: d["sources"].update({"cotton-0": []}),
    "sources-a-list": lambda d: d.update(sources=[]),
    "status-unknown": lambda d: d["sources"]["cotton-0"].update(status="weird"),
    "truncated": '{"sources": {"cotton-0": ',
    "a-list": "[]",
}
for label, edit in MANIFESTS.items():
    case(f"traceback-manifest-{label}", "traceback", "error",
         "batch", "{root}/in", "--out", "out", *FAST, *THREADS,
         setup=_manifest(edit), family="manifest")  # fmt: skip
case("traceback-manifest-entry-without-runs-ok", "traceback", "ok",
     "batch", "{root}/in", "--out", "out", *FAST, *THREADS,
     setup=_manifest(lambda d: d["sources"]["cotton-0"].pop("runs")),
     changes=("out/manifest.json", "out/cotton-0/cotton-0.txt", "out/cotton-0/counts.csv",
              "out/cotton-0/summary.json", "out/cotton-0/report.html", "out/report.html"),
     check=lambda r, o: None if json.loads((r / "out/manifest.json").read_text())["sources"][
         "cotton-0"]["status"] == "done" else pytest.fail(o))  # fmt: skip


def _bad_embedder(op: str) -> Callable[[Path], None]:
    """An ONNX 'Re-ID model' whose features are NaN (0/0), inf (1/0) or overflow float32."""

    def setup(root: Path) -> None:
        from onnx import TensorProto, helper, numpy_helper, save

        put_seq(root)
        k = numpy_helper.from_array(np.array(0.0 if op != "big" else 1e30, np.float32), "k")
        nodes = [
            helper.make_node("GlobalAveragePool", ["images"], ["pooled"]),
            helper.make_node("Flatten", ["pooled"], ["flat"], axis=1),
            helper.make_node("Mul", ["flat", "k"], ["zero"]),
            {"nan": helper.make_node("Div", ["zero", "zero"], ["embedding"]),
             "inf": helper.make_node("Div", ["flat", "zero"], ["embedding"]),
             "big": helper.make_node("Mul", ["zero", "zero"], ["embedding"])}[op],
        ]  # fmt: skip
        graph = helper.make_graph(
            nodes,
            op,
            [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["N", 3, 16, 16])],
            [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", 3])],
            initializer=[k],
        )
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
        model.ir_version = 8
        save(model, str(root / "emb.onnx"))

    return setup


for op in ("nan", "inf", "big"):
    case(f"traceback-onnx-embedder-{op}-features", "traceback", "error",
         "track", "{root}/in/cotton-0", "--embedder", "onnx:{root}/emb.onnx", "--out", "out",
         "--no-video", "--no-progress", setup=_bad_embedder(op), family="features",
         limit_s=TIME_LIMIT_S)  # fmt: skip

NPY = {
    "above-float32": _with_npy(3.5e38, np.float64),
    "nan": _with_npy(np.nan),
    "inf": _with_npy(np.inf),
    "complex": _with_npy(1j, np.complex64),
    "rows-short": _with_npy(rows=3),
}
for label, setup in NPY.items():
    case(f"traceback-npy-{label}", "traceback", "error",
         "track", "{root}/in/cotton-0", "--embedder", "precomputed", "--out", "out", *FAST[2:],
         setup=setup, family="npy")  # fmt: skip


def _pickled_npy(root: Path) -> None:
    seq = put_seq(root)
    np.save(seq / "det" / "det.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)


case("traceback-npy-object-pickle", "traceback", "error",
     "track", "{root}/in/cotton-0", "--embedder", "precomputed", "--out", "out", *FAST[2:],
     setup=_pickled_npy, family="npy")  # fmt: skip

DETECTORS = (
    ".mydet:detect", "mydet:", ":detect", "mydet:nope", "..x:y", "no_such_module:detect",
    "mydet:NOT_CALLABLE", "os:system", "mydet:returns_none", "mydet:nan_boxes",
    "mydet:inf_boxes", "mydet:huge_boxes", "mydet:strings", "mydet:three_columns",
)  # fmt: skip
for spec in DETECTORS:
    label = re.sub(r"[^a-z0-9_]+", "-", spec.lower()).strip("-") or "colon"
    case(f"traceback-detector-{label}", "traceback", "error",
         "track", "{root}/in/cotton-0", "--detector", spec, "--out", "out", *FAST,
         setup=steps(put_seq, put_plugin), family="detector")  # fmt: skip
case("traceback-detector-plugin-ok", "traceback", "ok",
     "track", "{root}/in/cotton-0", "--detector", "mydet:detect", "--out", "out", *FAST,
     setup=steps(put_seq, put_plugin), check=exists("out/cotton-0.txt"))  # fmt: skip


# =========================================================================== 5. habits


def _habit(frame_shape: tuple[int, ...], as_keyword: str = "") -> Callable[[Path], None]:
    def call(root: Path) -> None:
        from croptrack import CropTrack

        frame = np.zeros(frame_shape, np.uint8)
        dets = np.array(DETS, float)
        if as_keyword:
            CropTrack().update(dets, **{as_keyword: frame})
        else:
            CropTrack().update(dets, frame)  # BoxMOT's tracker.update(dets, img)

    return call


for shape in ((540, 960, 3), (96, 160), (96, 160, 4)):
    label = "x".join(map(str, shape))
    case(f"habits-update-dets-frame-{label}", "habits", "error", call=_habit(shape),
         family="habit-frame")  # fmt: skip
case("habits-update-features-is-a-frame", "habits", "error",
     call=_habit((540, 960, 3), "features"), family="habit-frame")  # fmt: skip


def _frame_keyword_ok(root: Path) -> None:
    from croptrack import CropTrack
    from croptrack.appearance import get_embedder

    tracker = CropTrack(embedder=get_embedder("hsv"))
    for _ in range(4):
        out = tracker.update(np.array(DETS, float), frame=np.zeros((300, 300, 3), np.uint8))
    assert len(out) == 3, out


case("habits-update-frame-keyword-ok", "habits", "ok", call=_frame_keyword_ok)

for index in ("7", "42"):
    case(f"habits-missing-webcam-{index}", "habits", "error", "track", index, "--detector",
         "mydet:detect", "--out", "out", *FAST, setup=put_plugin, family="webcam")  # fmt: skip

for scheme in ("rtsp", "http"):
    case(f"habits-silent-{scheme}-server-timeout-1", "habits", "error",
         "track", f"{scheme}://127.0.0.1:{{port}}/stream", "--timeout", "1", "--detector",
         "mydet:detect", "--out", "out", *FAST, setup=put_plugin, server="silent",
         family="stream", limit_s=6)  # fmt: skip
case("habits-refused-rtsp-timeout-1", "habits", "error",
     "track", "rtsp://127.0.0.1:1/stream", "--timeout", "1", "--detector", "mydet:detect",
     "--out", "out", *FAST, setup=put_plugin, family="stream", limit_s=6)  # fmt: skip
for value in ("0", "-1", "nan", "inf"):
    case(f"habits-stream-timeout-{value}", "habits", "error",
         "track", "rtsp://127.0.0.1:1/stream", "--timeout", value, "--detector",
         "mydet:detect", "--out", "out", *FAST, setup=put_plugin,
         family="timeout-option", limit_s=6)  # fmt: skip


# --------------------------------------------------------------------------- the harness


def _status(key: str) -> int:
    """A /proc/self/status field in bytes (VmSize, VmHWM, VmRSS)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(key)


def _silent_server(port_holder: list[int], stop_after: float) -> None:
    """A TCP server on 127.0.0.1 that accepts and never answers; it stops itself."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    port_holder.append(server.getsockname()[1])
    held, end = [], time.monotonic() + stop_after
    while time.monotonic() < end:
        try:
            held.append(server.accept()[0])
        except TimeoutError:
            continue
    for conn in held:
        conn.close()
    server.close()


def _fill(text: str, root: Path, port: int | None) -> str:
    text = text.replace("{root}", str(root)).replace("{lib}", str(lib()))
    return text.replace("{port}", str(port)) if port is not None else text


def _child(case: Case, root: Path, log: Path) -> dict[str, Any]:
    """Run `case` in this (forked) process; return its report."""
    signal.signal(signal.SIGALRM, signal.SIG_DFL)  # a stuck case is killed, not caught
    signal.alarm(int(math.ceil(case.limit_s)) + 1)
    try:  # reset the peak RSS the fork inherited (Linux >= 4.0)
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass
    rss0 = _status("VmRSS")
    limit = _status("VmSize") + MEMORY_LIMIT
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    sys.dont_write_bytecode = True  # a plug-in's __pycache__ is Python's, not croptrack's
    os.environ.pop("CROPTRACK_DEBUG", None)
    stop_on_sigterm()  # what the `croptrack` script's main() installs before any command
    os.environ["CROPTRACK_CACHE"] = str(lib() / "cache")
    os.chdir(root / case.cwd)
    sys.path.insert(0, str(root))
    port = None
    if case.server:
        holder: list[int] = []
        threading.Thread(target=_silent_server, args=(holder, case.limit_s), daemon=True).start()
        while not holder:
            time.sleep(0.01)
        port = holder[0]
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    saved = os.dup(1), os.dup(2)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    start = time.monotonic()
    try:
        code, output = _invoke(case, root, port)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
    seconds = time.monotonic() - start
    output += Path(log).read_text(errors="replace")
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return {
        "exit": code,
        "output": output,
        "seconds": seconds,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "peak_mb": (_status("VmHWM") - rss0) / 2**20,
    }


@functools.cache
def command() -> click.Command:
    """The app's Click command, built once (Typer's CliRunner rebuilds it every call: 50 ms)."""
    return typer.main.get_command(app)


def _invoke(case: Case, root: Path, port: int | None) -> tuple[int, str]:
    """(exit code, output) of the case's command or library call."""
    if case.call is not None:
        try:
            case.call(root)
        except (CropTrackError, ValueError, TypeError) as exc:
            return 2, f"error: {exc}\n"
        except BaseException:  # noqa: BLE001 (any other exception is the failure reported)
            return 1, traceback.format_exc()
        return 0, ""
    argv = [_fill(a, root, port) for a in case.argv]
    result = CliRunner().invoke(command(), argv, prog_name="croptrack")
    output = result.output
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        output += "".join(traceback.format_exception(result.exception))
    return result.exit_code, output


@dataclasses.dataclass
class _Job:
    """A case running in a forked child: its pid, the pipe its report comes through."""

    case: Case
    pid: int
    pipe: int
    deadline: float
    start: float
    chunks: list[bytes] = dataclasses.field(default_factory=list)


def _start(case: Case, root: Path) -> _Job:
    """Fork; the child runs `case` and writes its JSON report to a pipe, then exits."""
    log = root.parent / f"{root.name}.fd.log"
    read_fd, write_fd = os.pipe()
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        os.close(read_fd)
        try:
            report = _child(case, root, log)
        except BaseException:  # noqa: BLE001
            report = {"exit": -1, "output": traceback.format_exc(), "seconds": 0, "peak_mb": 0}
        data = json.dumps(report).encode()
        while data:
            data = data[os.write(write_fd, data) :]
        os._exit(0)
    os.close(write_fd)
    return _Job(case, pid, read_fd, start + case.limit_s + 5, start)


def _finish(job: _Job, killed: bool) -> dict[str, Any]:
    os.close(job.pipe)
    if killed:
        os.kill(job.pid, signal.SIGKILL)
    _, status = os.waitpid(job.pid, 0)
    wall = time.monotonic() - job.start
    if not job.chunks:
        why = f"killed by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else "no report"
        return {"exit": None, "output": f"({why} after {wall:.1f} s)", "seconds": wall,
                "peak_mb": None}  # fmt: skip
    return json.loads(b"".join(job.chunks))


def run_cases(cases: list[tuple[Case, Path]], workers: int = WORKERS) -> dict[str, dict]:
    """Reports of `cases` (each with its folder), `workers` children at a time."""
    todo, running, reports = list(cases), {}, {}
    while todo or running:
        while todo and len(running) < workers:
            job = _start(*todo.pop(0))
            running[job.pipe] = job
        ready, _, _ = select.select(list(running), [], [], 0.5)
        for fd in ready:
            chunk = os.read(fd, 1 << 16)
            if chunk:
                running[fd].chunks.append(chunk)
            else:
                job = running.pop(fd)
                reports[job.case.id] = _finish(job, killed=False)
        for fd, job in list(running.items()):
            if time.monotonic() > job.deadline:
                reports[job.case.id] = _finish(running.pop(fd), killed=True)
    return reports


def _in_child(case: Case, root: Path) -> dict[str, Any]:
    """The report of one case run alone (a setup's earlier run)."""
    return run_cases([(case, root)], workers=1)[case.id]


def snapshot(root: Path) -> dict[str, str]:
    """Every path under root -> a digest of what it is (file content, link target, FIFO)."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = str(path.relative_to(root))
        if path.is_symlink():
            out[rel] = "link:" + os.readlink(path)
        elif path.is_fifo():
            out[rel] = "fifo"
        elif path.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = hashlib.sha1(path.read_bytes()).hexdigest()
    return out


def _inside(rel: str, folders: tuple[str, ...]) -> bool:
    return any(f in (".", "") or rel == f or rel.startswith(f + "/") for f in folders)


def check_tree(case: Case, before: dict[str, str], after: dict[str, str]) -> list[str]:
    """What changed that may not: an existing file changed or gone, a new path outside OUT."""
    problems = []
    for rel, digest in before.items():
        if rel in case.changes or digest == "dir" and rel in after:
            continue
        if after.get(rel) != digest:
            problems.append(f"{rel} {'changed' if rel in after else 'removed'}")
    new = after.keys() - before.keys()
    for rel in new:
        empty_dir = after[rel] == "dir" and not any(n.startswith(rel + "/") for n in new)
        if not empty_dir and not _inside(rel, case.outs):
            problems.append(f"{rel} appeared outside OUT")
    return problems


def check_output(case: Case, report: dict[str, Any], root: Path) -> None:
    code, output = report["exit"], report["output"]
    if case.not_said:
        assert not re.search(case.not_said, output, re.I), output
    if case.expect == "ok":
        assert code == 0 or code in case.codes, f"exit {code}, expected 0:\n{output}"
        if case.check is not None:
            case.check(root, output)
        return
    assert code == 2, f"exit {code}, expected 2 and one line:\n{output}"
    assert "No such option" not in output, output  # the case never reached what it tests
    lines = _lines(output)
    if CLICK_USAGE_IS_ONE_PROBLEM and any(line.startswith("Error: ") for line in lines):
        lines = [line for line in lines if not line.startswith(("Usage: ", "Try '"))]
    assert len(lines) == 1, f"{len(lines)} lines, expected one:\n{output}"
    assert re.search(case.match, lines[0], re.I), f"{lines[0]!r} does not match {case.match!r}"


def _build_shared(root: Path) -> dict[str, str]:
    """The inputs every case copies from, the results of the rendered sequence (for eval),
    warm caches; returns the snapshot of the shared data that no case may change."""
    global LIB
    LIB = root
    for module in WARM_MODULES:  # imported here, so that no child pays for them
        importlib.import_module(module)
    # A command that fails at its options warms the caches (presets) and starts no thread.
    CliRunner().invoke(command(), ["track", ".", "--set", "k1=nan"], prog_name="croptrack")
    gc.freeze()  # children then never touch (copy) these objects when they collect
    _build_lib(root)
    (root / "cache").mkdir()
    (root / "results").mkdir()
    seq = root / "data" / "cotton-0"
    report = _in_child(Case("warm", "-", "ok", ("track", str(seq), "--out", "warm", *FAST)), root)
    assert report["exit"] == 0, report["output"]
    shutil.copy(root / "warm" / "cotton-0.txt", root / "results" / "cotton-0.txt")
    return snapshot(root / "data")


def serve(request: str, reply: str) -> None:
    """The case server, a fresh process started by the `outcomes` fixture: builds the shared
    inputs and each requested case's folder, runs the cases (WORKERS forked children at a
    time) and writes each one's report and tree problems (or its setup's traceback) as JSON.

    A fresh process, not pytest's: forking a process whose earlier tests started Dask or
    onnxruntime threads gives children that hang on the locks those threads held."""
    asked = json.loads(Path(request).read_text())
    shared = _build_shared(Path(asked["lib"]))
    by_id = {case.id: case for case in CASES}
    built, out = [], {}
    for case_id, folder in asked["cases"]:
        case, root = by_id[case_id], Path(folder)
        root.mkdir(parents=True)
        try:
            if case.setup is not None:
                case.setup(root)
        except Exception:  # noqa: BLE001 (reported by the case's own test)
            out[case_id] = {"setup_error": traceback.format_exc()}
            continue
        built.append((case, root, snapshot(root)))
    slow_first = sorted(built, key=lambda b: -b[0].limit_s)  # the long ones overlap the rest
    reports = run_cases([(case, root) for case, root, _ in slow_first])
    for case, root, before in built:
        out[case.id] = {
            "report": reports[case.id],
            "problems": check_tree(case, before, snapshot(root)),
        }
    unchanged = snapshot(LIB / "data") == shared
    Path(reply).write_text(json.dumps({"cases": out, "shared_unchanged": unchanged}))


@pytest.fixture(scope="module")
def outcomes(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Every selected case run by a case server (`serve`): its reply, and each case's root."""
    selected = []
    for item in request.session.items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        if getattr(item, "module", None) is sys.modules[__name__] and "case" in params:
            selected.append(params["case"])
    base = tmp_path_factory.mktemp("crafted")
    roots = {case.id: base / case.id / "case" for case in selected}
    asked = {"lib": str(base / "_lib"), "cases": [[i, str(r)] for i, r in roots.items()]}
    (base / "request.json").write_text(json.dumps(asked))
    here = Path(__file__)
    code = (
        f"import sys; sys.path.insert(0, {str(here.parent)!r}); "
        f"import {here.stem} as m; m.serve(sys.argv[1], sys.argv[2])"
    )
    budget = 120 + sum(case.limit_s + 5 for case in selected) / WORKERS
    argv = [sys.executable, "-c", code, str(base / "request.json"), str(base / "reply.json")]
    subprocess.run(argv, check=True, timeout=budget)
    reply = json.loads((base / "reply.json").read_text())
    return {"roots": roots, **reply}


def test_the_table_is_large_and_every_class_has_cases() -> None:
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids)), [i for i in ids if ids.count(i) > 1]
    classes = {c.klass for c in CASES}
    assert classes == {"writes", "silent", "bounded", "traceback", "habits"}
    assert len(CASES) >= 300


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(case: Case, outcomes: dict) -> None:
    outcome = outcomes["cases"][case.id]
    assert "setup_error" not in outcome, outcome.get("setup_error")
    report, problems = outcome["report"], outcome["problems"]
    assert report["exit"] is not None, f"no result within {case.limit_s} s: {report['output']}"
    assert report["seconds"] <= case.limit_s, f"took {report['seconds']:.1f} s"
    assert report["peak_mb"] < MEMORY_LIMIT / 2**20, f"peak {report['peak_mb']:.0f} MB"
    try:
        check_output(case, report, outcomes["roots"][case.id])
    except AssertionError as exc:
        raise AssertionError(f"{exc}\nfiles: {problems or 'unchanged'}") from None
    assert not problems, f"{problems}\noutput: {report['output']}"
    assert outcomes["shared_unchanged"], "a case changed the shared inputs"
