"""End-to-end speed of `croptrack track`: frames/s, the per-stage split, against the serial loop.

Renders a cotton sequence (default 1920x1080, about 20 objects a frame), writes it as an mp4v
video, and runs what `croptrack track VIDEO --dets det.txt --out OUT` runs (default embedder,
annotated video on) in this process, three ways per repeat, in turn:

- serial: every stage in turn on one thread, the embedder on 2 onnxruntime threads: the loop
  as it was before the pipeline (issue 12: 25.5 frames/s when that issue was filed), today's
  code otherwise;
- pipelined: `track_to_folder`'s defaults: decoding, then detections + embedding, on reader
  threads ahead of tracking, encoding on a writer thread behind it, the embedder on
  `EMBEDDER_THREADS` onnxruntime threads;
- pipelined, OpenCV writer: the same with the video written by OpenCV's own mp4v writer
  (cv2.VideoWriter, the writer before `sinks.video.Mpeg4Writer`), to show what the writer gains.

It also reads the video alone (decode-only frames/s), a yardstick of the machine's speed at
the time, measures how many cores are free before each run (2.0 on an idle 2-core machine),
and checks that both runs wrote the same tracks and the same video frames. The shared machines
this runs on are often busy: the ratio to the serial run in the same process is the figure to
compare; the best of `--repeats` runs of each is reported.

Per stage, ms/frame is the time spent in that stage's calls on its own thread (with threads,
stages overlap: their sum exceeds the wall time per frame; a stage waiting for the CPU or the
GIL counts as busy). track is CropTrack.update without the embedding inside it (camera
motion included); decode is the wait for the next frame (FFmpeg's own threads decode ahead
even in the serial loop).

    .venv/bin/python benchmarks/pipeline_speed.py [--frames 150] [--width 1920 --height 1080]
        [--density 22] [--repeats 2] [--data DIR] [--embedder NAME] [--video-width W]

`--data DIR` keeps the rendered sequence and video there for the next run (else a temporary
folder). 3840x2160 (TexCot22's frame size): `--width 3840 --height 2160 --frames 40`.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from croptrack import CropTrack, TrackerConfig
from croptrack import pipeline as pipeline_module
from croptrack.appearance import DEFAULT_EMBEDDER, get_embedder
from croptrack.data.synth import render_sequence
from croptrack.io.frames import FrameSource
from croptrack.pipeline import EMBEDDER_THREADS, open_source, track_source
from croptrack.sinks import VideoSink, output_sinks

MODES = {"serial": "serial loop", "pipelined": "pipelined", "opencv": "pipelined, OpenCV writer"}
STAGES = ("decode", "detect-read", "embed", "track", "draw", "encode")
THREAD_OF = {  # where each stage runs in the pipelined loop
    "decode": "reader 1",
    "detect-read": "reader 2",
    "embed": "reader 2",
    "track": "main",
    "draw": "main",
    "encode": "writer",
}


class Clock:
    """Seconds spent in each stage's calls, added up per stage."""

    def __init__(self) -> None:
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self._inside = threading.local()  # embed time spent inside the current update

    def timed(self, stage: str, func: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return func(*args, **kwargs)
            finally:
                spent = time.perf_counter() - start
                self.seconds[stage] += spent
                if stage == "embed":
                    self._inside.embed = getattr(self._inside, "embed", 0.0) + spent

        return call

    def timed_update(self, update: Callable[..., Any]) -> Callable[..., Any]:
        """CropTrack.update, less the embedding it ran itself (the serial loop embeds there)."""

        def call(*args: Any, **kwargs: Any) -> Any:
            self._inside.embed = 0.0
            start = time.perf_counter()
            try:
                return update(*args, **kwargs)
            finally:
                self.seconds["track"] += time.perf_counter() - start - self._inside.embed

        return call

    def timed_iter(self, stage: str, items: Iterator[Any]) -> Iterator[Any]:
        while True:
            start = time.perf_counter()
            try:
                item = next(items)
            except StopIteration:
                self.seconds[stage] += time.perf_counter() - start
                return
            self.seconds[stage] += time.perf_counter() - start
            yield item


class TimedFrames(FrameSource):
    """A frame source whose reads are timed as "decode"."""

    def __init__(self, inner: FrameSource, clock: Clock) -> None:
        self.inner, self.clock = inner, clock
        self.width, self.height = inner.width, inner.height
        self.fps, self.n_frames = inner.fps, inner.n_frames

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        return self.clock.timed_iter("decode", iter(self.inner))

    def close(self) -> None:
        self.inner.close()


class TimedWriter:
    """A video writer whose writes are timed as "encode"."""

    def __init__(self, writer: Any, clock: Clock) -> None:
        self.writer = writer
        self.write = clock.timed("encode", writer.write)

    def release(self) -> None:
        self.writer.release()


def opencv_writer(
    sink: VideoSink, open_writer: Callable[[int, int], Any], width: int, height: int
) -> cv2.VideoWriter:
    """OpenCV's own mp4v writer (BGR -> YUV in swscale, about 30 Mbit/s at 1080p) on the
    sink's temporary file, in place of the writer the sink opens there."""
    open_writer(width, height).release()  # the sink's own bookkeeping (file, sizes)
    assert sink._file is not None and sink._scaled is not None
    fourcc = cv2.VideoWriter_fourcc(*"mp4v")
    return cv2.VideoWriter(str(sink._file.tmp), fourcc, sink.fps, sink._scaled)


def make_video(args: argparse.Namespace, data: Path) -> tuple[Path, Path]:
    """The rendered sequence's frames as an mp4v video, and its det.txt (cached in `data`)."""
    name = f"cotton-{args.width}x{args.height}-{args.frames}-d{args.density:g}"
    video, det = data / f"{name}.mp4", data / name / "det" / "det.txt"
    if video.is_file() and det.is_file():
        return video, det
    print(f"rendering {args.frames} frames of {args.width}x{args.height} cotton into {data} ...")
    seq = render_sequence(
        "cotton",
        data,
        name=name,
        width=args.width,
        height=args.height,
        n_frames=args.frames,
        density=args.density,
    )
    tmp = video.with_name(f".{video.name}")
    writer = cv2.VideoWriter(
        str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (args.width, args.height)
    )
    for image in sorted((seq / "img1").iterdir()):
        writer.write(cv2.imread(str(image)))
    writer.release()
    os.replace(tmp, video)
    return video, det


def decode_only(video: Path) -> float:
    """Frames/s of reading the video and nothing else."""
    cap = cv2.VideoCapture(str(video))
    start, n = time.perf_counter(), 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n / (time.perf_counter() - start)


def run(
    video: Path, det: Path, out: Path, *, mode: str, embedder_name: str, video_width: int
) -> dict[str, Any]:
    """One `croptrack track` run as track_to_folder builds it, in one of MODES."""
    pipelined = mode != "serial"
    clock = Clock()
    src = open_source(video, dets=det)
    src = dataclasses.replace(src, frames=TimedFrames(src.frames, clock))
    embedder = get_embedder(embedder_name, threads=EMBEDDER_THREADS if pipelined else 2)
    embedder.embed = clock.timed("embed", embedder.embed)  # type: ignore[method-assign]
    tracker = CropTrack(TrackerConfig().replace(frame_rate=src.fps), embedder=embedder)
    tracker.update = clock.timed_update(tracker.update)  # type: ignore[method-assign]
    sinks = output_sinks(
        out, video.stem, fps=src.fps, min_track_length=5, summary={}, video_width=video_width
    )
    for sink in sinks:
        if isinstance(sink, VideoSink):
            sink.threaded = pipelined
            sink.draw = clock.timed("draw", sink.draw)  # type: ignore[method-assign]
            open_writer = sink._open
            if mode == "opencv":
                open_writer = partial(opencv_writer, sink, open_writer)
            sink._open = lambda w, h, o=open_writer: TimedWriter(o(w, h), clock)  # type: ignore[method-assign]
    detections = pipeline_module.frame_detections
    pipeline_module.frame_detections = lambda *a: clock.timed_iter("detect-read", detections(*a))
    cpu, start = time.process_time(), time.perf_counter()
    try:
        stats = track_source(src, tracker, sinks, read_ahead=pipelined)  # closes every sink
    finally:
        pipeline_module.frame_detections = detections
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return {
        "frames": stats.frames,
        "fps": stats.frames / wall,  # to the end: the video written and closed
        "cpu_ms": 1000 * cpu / stats.frames,
        "stages": {s: 1000 * clock.seconds[s] / stats.frames for s in STAGES},
        "tracks": hashlib.sha256((out / f"{video.stem}.txt").read_bytes()).hexdigest(),
        "video": _video_digest(out / f"{video.stem}.mp4"),
    }


def _video_digest(path: Path) -> tuple[int, str]:
    """(frames, hash of the decoded frames) of a video."""
    cap, digest, n = cv2.VideoCapture(str(path)), hashlib.sha256(), 0
    while True:
        ok, image = cap.read()
        if not ok:
            break
        digest.update(image.tobytes())
        n += 1
    cap.release()
    return n, digest.hexdigest()


def free_cores(seconds: float = 0.5) -> float:
    """How many cores this process gets now: SHA-256 (C, GIL released) on every CPU at once
    against one thread alone. 2.0 on an idle 2-core machine; near 1 when others load it."""
    data = bytes(1 << 22)

    def work(out: list[float], rounds: int) -> None:
        start = time.perf_counter()
        for _ in range(rounds):
            hashlib.sha256(data).digest()
        out.append(time.perf_counter() - start)

    timing: list[float] = []
    work(timing, 1)
    rounds = max(1, int(seconds / timing[0]))
    alone: list[float] = []
    work(alone, rounds)
    work(alone, rounds)
    together: list[float] = []
    threads = [
        threading.Thread(target=work, args=(together, rounds)) for _ in range(os.cpu_count() or 1)
    ]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return min(len(threads), len(threads) * min(alone) / (time.perf_counter() - start))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--density", type=float, default=22.0, help="mean objects per frame")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--data", type=Path, default=None, help="keep the test video here")
    parser.add_argument("--embedder", default=DEFAULT_EMBEDDER, help="as `track --embedder`")
    parser.add_argument("--video-width", type=int, default=0, help="as `track --video-width`")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="croptrack-pipeline-") as tmp:
        data = args.data or Path(tmp) / "data"
        video, det = make_video(args, data)
        per_frame = len(np.loadtxt(det, delimiter=",", ndmin=2)) / args.frames
        print(
            f"{video.name}: {args.frames} frames, {per_frame:.1f} boxes/frame, embedder "
            f"{args.embedder}, video width {args.video_width or 'as the frames'}"
        )
        best: dict[str, dict[str, Any]] = {}
        decode, cores = 0.0, []
        for repeat in range(args.repeats):
            decode = max(decode, decode_only(video))
            for mode in MODES:
                cores.append(free_cores())
                out = Path(tmp) / f"{mode}-{repeat}"
                result = run(
                    video,
                    det,
                    out,
                    mode=mode,
                    embedder_name=args.embedder,
                    video_width=args.video_width,
                )
                print(f"  {MODES[mode]:25s} run {repeat + 1}: {result['fps']:5.1f} frames/s")
                if mode not in best or result["fps"] > best[mode]["fps"]:
                    best[mode] = result
    serial, piped, opencv = best["serial"], best["pipelined"], best["opencv"]
    same_tracks = "yes" if serial["tracks"] == piped["tracks"] else "NO"
    same_video = "yes" if serial["video"] == piped["video"] else "NO"
    print()
    print(
        f"free cores        {min(cores):.1f}-{max(cores):.1f} of {os.cpu_count()} (before each run)"
    )
    print(f"decode only       {decode:6.1f} frames/s (the machine's yardstick)")
    for mode, r in best.items():
        print(f"{MODES[mode]:25s} {r['fps']:6.1f} frames/s, CPU {r['cpu_ms']:5.1f} ms/frame")
    print(f"ratio                     {piped['fps'] / serial['fps']:6.2f} x the serial loop")
    print(f"writer                    {piped['fps'] / opencv['fps']:6.2f} x with OpenCV's writer")
    print(f"same tracks: {same_tracks}; same video frames: {same_video} ({piped['video'][0]})")
    print()
    print("ms/frame per stage (pipelined: on its own thread, stages overlap)")
    head = f"{'stage':12s} {'serial':>8s} {'share':>6s} {'pipelined':>10s} {'OpenCV writer':>14s}"
    print(f"{head}  thread")
    total = sum(serial["stages"].values())
    for stage in STAGES:
        s, p, o = (r["stages"][stage] for r in (serial, piped, opencv))
        share = 100 * s / total
        print(f"{stage:12s} {s:8.1f} {share:5.0f}% {p:10.1f} {o:14.1f}  {THREAD_OF[stage]}")
    walls = (1000 / r["fps"] for r in (serial, piped, opencv))
    print(f"{'wall':12s} {next(walls):8.1f} {'':6s} {next(walls):10.1f} {next(walls):14.1f}")


if __name__ == "__main__":
    main()
