"""External trackers (optional extra `croptrack[compare]`) behind the frame loop's protocol.

Each adapter is a `croptrack.loop.FrameTracker`: it is fed exactly what CropTrack gets (the
same det.txt boxes and scores, the same BGR frame when the sequence has images and, where the
tracker takes them, the same cached features; BoxMOT's appearance trackers get them as
`Detections.embeddings`, so no Re-ID weights are loaded) and returns (M, 8) tracks like
CropTrack's. Camera-motion compensation is on, with each package's own method, exactly when
frames are given, and off on sequences without images (BoxMOT then gets a blank image). The
packages are only imported when a tracker of theirs is made, so the project works without
them.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from croptrack.errors import ConfigError
from croptrack.experiments.trackers import SequenceContext
from croptrack.loop import NO_TRACKS, FrameTracker


@dataclass(frozen=True)
class External:
    """An external tracker: its package, whether it takes features, and how to build it."""

    package: str
    features: bool  # takes appearance features (run without them when there are none)
    build: Callable[[SequenceContext], FrameTracker]
    needs_features: bool = False  # cannot run without them (StrongSORT)
    cmc: bool = False  # has camera-motion compensation (on when the sequence has frames)


def _tracks(
    xyxy: np.ndarray, ids: np.ndarray, scores: np.ndarray, cls: np.ndarray, det_index: np.ndarray
) -> np.ndarray:
    """(M, 8) x1 y1 x2 y2 id score cls det_index; the packages' 0-based ids made 1-based."""
    if not len(ids):
        return NO_TRACKS
    columns = [xyxy.reshape(-1, 4), ids + 1, scores, cls, det_index]
    return np.column_stack(columns).astype(np.float64)


class _Roboflow:
    """roboflow `trackers`: supervision Detections in, tracker_id out (-1 = not yet a track).

    The input rows' indices ride along in `Detections.data`, so det_index is exact. Only
    trackers with CMC get the frame (the others warn that they ignore one).
    """

    def __init__(self, cls_name: str, ctx: SequenceContext, **kwargs: Any) -> None:
        import trackers

        self.sv = importlib.import_module("supervision")
        self.tracker = getattr(trackers, cls_name)(frame_rate=ctx.frame_rate, **kwargs)
        self.takes_frame = cls_name in _ROBOFLOW_CMC

    def update(
        self,
        dets: np.ndarray,
        features: np.ndarray | None = None,  # noqa: ARG002 (FrameTracker protocol)
        frame: np.ndarray | None = None,
    ) -> np.ndarray:
        d = self.sv.Detections(
            xyxy=dets[:, :4].astype(np.float32).reshape(-1, 4),
            confidence=dets[:, 4].astype(np.float32),
            class_id=dets[:, 5].astype(int),
            data={"det_index": np.arange(len(dets))},
        )
        out = self.tracker.update(d, frame=frame if self.takes_frame else None)
        if out.tracker_id is None or not len(out):
            return NO_TRACKS
        keep = out.tracker_id >= 0
        n = len(out)
        conf = out.confidence if out.confidence is not None else np.ones(n)
        cls = out.class_id if out.class_id is not None else np.zeros(n)
        index = out.data.get("det_index", np.full(n, -1))
        return _tracks(out.xyxy[keep], out.tracker_id[keep], conf[keep], cls[keep], index[keep])

    def reset(self) -> None:
        self.tracker.reset()


class _BoxMOT:
    """BoxMOT: its `Detections` with our features as embeddings; no Re-ID weights.

    BoxMOT trackers may insist on an image: sequences without frames give a blank one of the
    sequence's size (their CMC is off then, see `_boxmot`).
    """

    def __init__(self, cls_name: str, ctx: SequenceContext, **kwargs: Any) -> None:
        logging.getLogger("boxmot").setLevel(logging.WARNING)
        import boxmot
        import torch

        self.torch = torch
        self.structures = importlib.import_module("boxmot.structures")
        self.tracker = getattr(boxmot, cls_name)(**kwargs)
        if not ctx.frames and getattr(self.tracker, "cmc", None) is not None:
            self.tracker.cmc = None  # StrongSORT always builds ECC, with no argument to stop it
        self.blank = np.zeros((ctx.height, ctx.width, 3), dtype=np.uint8)
        self.frame_no = 0

    def update(
        self,
        dets: np.ndarray,
        features: np.ndarray | None = None,
        frame: np.ndarray | None = None,
    ) -> np.ndarray:
        torch, s = self.torch, self.structures
        self.frame_no += 1
        ok = np.flatnonzero((dets[:, 2] > dets[:, 0]) & (dets[:, 3] > dets[:, 1]))
        dets = dets[ok]
        emb = None
        if features is not None:
            emb = torch.from_numpy(np.ascontiguousarray(features[ok], dtype=np.float32))
        d = s.Detections(
            geometry=s.Boxes(torch.from_numpy(dets[:, :4].astype(np.float32).reshape(-1, 4))),
            scores=torch.from_numpy(np.clip(dets[:, 4], 0, 1).astype(np.float32)),
            class_ids=torch.from_numpy(dets[:, 5].astype(np.int64)),
            sample_id=str(self.frame_no),
            embeddings=emb,
        )
        out = self.tracker.update(d, frame if frame is not None else self.blank)
        index = out.detection_indices.numpy()
        det_index = np.full(len(index), -1)
        hit = index >= 0
        det_index[hit] = ok[index[hit]]  # back to the rows of the unfiltered input
        return _tracks(
            out.geometry.values.numpy().astype(np.float64),
            out.track_ids.numpy(),
            out.scores.numpy(),
            out.class_ids.numpy(),
            det_index,
        )

    def reset(self) -> None:
        self.tracker.reset()
        self.frame_no = 0


def _roboflow(cls_name: str, **kw: Any) -> Callable[[SequenceContext], FrameTracker]:
    def build(ctx: SequenceContext) -> FrameTracker:
        args = dict(kw)
        if cls_name in _ROBOFLOW_CMC:
            args["enable_cmc"] = ctx.frames  # default method: sparse optical flow
        return _Roboflow(cls_name, ctx, **args)

    return build


def _boxmot(cls_name: str, **kw: Any) -> Callable[[SequenceContext], FrameTracker]:
    def build(ctx: SequenceContext) -> FrameTracker:
        args = dict(kw)
        if cls_name in _BOXMOT_RATE:
            args["frame_rate"] = int(round(ctx.frame_rate))
        if not ctx.features and cls_name in _BOXMOT_OPTIONAL_EMB:
            args["use_embeddings"] = False  # else BoxMOT would load Re-ID weights
        if cls_name == "BotSort":
            args["use_cmc"] = ctx.frames  # default method: ECC
        elif cls_name == "DeepOcSort":
            args["cmc_off"] = not ctx.frames  # its method: sparse optical flow
        return _BoxMOT(cls_name, ctx, **args)

    return build


_ROBOFLOW_CMC = {"BoTSORTTracker"}
_BOXMOT_RATE = {"ByteTrack", "BotSort"}
_BOXMOT_OPTIONAL_EMB = {"BotSort", "DeepOcSort"}

EXTERNAL: dict[str, External] = {
    "roboflow:sort": External("trackers", False, _roboflow("SORTTracker")),
    "roboflow:bytetrack": External("trackers", False, _roboflow("ByteTrackTracker")),
    "roboflow:ocsort": External("trackers", False, _roboflow("OCSORTTracker")),
    "roboflow:botsort": External("trackers", False, _roboflow("BoTSORTTracker"), cmc=True),
    "boxmot:bytetrack": External("boxmot", False, _boxmot("ByteTrack")),
    "boxmot:botsort": External("boxmot", True, _boxmot("BotSort"), cmc=True),
    "boxmot:strongsort": External(
        "boxmot", True, _boxmot("StrongSort"), needs_features=True, cmc=True
    ),
    "boxmot:deepocsort": External("boxmot", True, _boxmot("DeepOcSort"), cmc=True),
}


def installed(name: str) -> bool:
    """Whether external tracker `name`'s package can be imported here."""
    return importlib.util.find_spec(EXTERNAL[name].package) is not None


def check_external(name: str) -> None:
    """ConfigError unless `name` is a known external tracker whose package is installed."""
    if name not in EXTERNAL:
        raise ConfigError(
            f"unknown tracker {name!r}; choose a preset or one of {', '.join(EXTERNAL)}"
        )
    if not installed(name):
        raise ConfigError(
            f"tracker {name!r} needs the package {EXTERNAL[name].package!r} "
            "(pip install 'croptrack[compare]')"
        )


def external_uses_features(name: str) -> bool:
    return EXTERNAL[name].features


def external_has_cmc(name: str) -> bool:
    """Whether external tracker `name` compensates camera motion (when given frames)."""
    return EXTERNAL[name].cmc


def external_needs_features(name: str) -> bool:
    return EXTERNAL[name].needs_features


def make_external(name: str, ctx: SequenceContext) -> FrameTracker:
    """A fresh external tracker for one sequence."""
    check_external(name)
    if EXTERNAL[name].needs_features and not ctx.features:
        raise ConfigError(f"tracker {name!r} needs appearance features (not --embedder none)")
    return EXTERNAL[name].build(ctx)
