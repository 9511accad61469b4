"""External trackers (optional extra `croptrack[compare]`) behind CropTrack's runner protocol.

Each adapter is fed exactly what CropTrack gets: the same det.txt boxes and scores and, where
the tracker takes them, the same cached features (BoxMOT's appearance trackers get them as
`Detections.embeddings`, so no Re-ID weights are loaded). Camera-motion compensation is off
everywhere, because CropTrack has none and no tracker sees the images. The packages are only
imported when a tracker of theirs is made, so the project works without them.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from croptrack.errors import ConfigError
from croptrack.experiments.runner import FrameTracker, SequenceContext
from croptrack.io.mot import xyxy_to_tlwh


@dataclass(frozen=True)
class External:
    """An external tracker: its package, whether it takes features, and how to build it."""

    package: str
    features: bool  # takes appearance features (run without them when there are none)
    build: Callable[[SequenceContext], FrameTracker]
    needs_features: bool = False  # cannot run without them (StrongSORT)


def _rows(frame: int, ids: np.ndarray, xyxy: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """MOT rows (frame, id, x, y, w, h, score, -1, -1, -1); ids made 1-based."""
    n = len(ids)
    if not n:
        return np.empty((0, 10))
    return np.column_stack(
        [np.full(n, frame), ids + 1, xyxy_to_tlwh(xyxy), scores, -np.ones((n, 3))]
    ).astype(np.float64)


class _Roboflow:
    """roboflow `trackers`: supervision Detections in, tracker_id out (-1 = not yet a track)."""

    def __init__(self, cls_name: str, ctx: SequenceContext, **kwargs: Any) -> None:
        import trackers

        self.sv = importlib.import_module("supervision")
        self.tracker = getattr(trackers, cls_name)(frame_rate=ctx.frame_rate, **kwargs)

    def update(self, frame: int, dets: np.ndarray, features: np.ndarray | None) -> np.ndarray:
        d = self.sv.Detections(
            xyxy=dets[:, :4].astype(np.float32).reshape(-1, 4),
            confidence=dets[:, 4].astype(np.float32),
            class_id=np.zeros(len(dets), dtype=int),
        )
        out = self.tracker.update(d)
        if out.tracker_id is None or not len(out):
            return np.empty((0, 10))
        keep = out.tracker_id >= 0
        conf = out.confidence if out.confidence is not None else np.ones(len(out))
        return _rows(frame, out.tracker_id[keep], out.xyxy[keep], conf[keep])


class _BoxMOT:
    """BoxMOT: its `Detections` with our features as embeddings; CMC off; no Re-ID weights."""

    def __init__(self, cls_name: str, ctx: SequenceContext, **kwargs: Any) -> None:
        logging.getLogger("boxmot").setLevel(logging.WARNING)
        import boxmot
        import torch

        self.torch = torch
        self.structures = importlib.import_module("boxmot.structures")
        self.tracker = getattr(boxmot, cls_name)(**kwargs)
        if getattr(self.tracker, "cmc", None) is not None:
            self.tracker.cmc = None  # StrongSORT always builds ECC; we give it no images
        # Trackers that insist on an image get a blank one of the sequence's size.
        self.blank = np.zeros((ctx.height, ctx.width, 3), dtype=np.uint8)

    def update(self, frame: int, dets: np.ndarray, features: np.ndarray | None) -> np.ndarray:
        torch, s = self.torch, self.structures
        ok = (dets[:, 2] > dets[:, 0]) & (dets[:, 3] > dets[:, 1])
        dets = dets[ok]
        emb = None
        if features is not None:
            emb = torch.from_numpy(np.ascontiguousarray(features[ok], dtype=np.float32))
        d = s.Detections(
            geometry=s.Boxes(torch.from_numpy(dets[:, :4].astype(np.float32).reshape(-1, 4))),
            scores=torch.from_numpy(np.clip(dets[:, 4], 0, 1).astype(np.float32)),
            class_ids=torch.zeros(len(dets), dtype=torch.int64),
            sample_id=str(frame),
            embeddings=emb,
        )
        out = self.tracker.update(d, self.blank)
        return _rows(
            frame,
            out.track_ids.numpy(),
            out.geometry.values.numpy().astype(np.float64),
            out.scores.numpy(),
        )


def _roboflow(cls_name: str, **kw: Any) -> Callable[[SequenceContext], FrameTracker]:
    return lambda ctx: _Roboflow(cls_name, ctx, **kw)


def _boxmot(cls_name: str, **kw: Any) -> Callable[[SequenceContext], FrameTracker]:
    def build(ctx: SequenceContext) -> FrameTracker:
        args = dict(kw)
        if cls_name in _BOXMOT_RATE:
            args["frame_rate"] = int(round(ctx.frame_rate))
        if not ctx.features and cls_name in _BOXMOT_OPTIONAL_EMB:
            args["use_embeddings"] = False  # else BoxMOT would load Re-ID weights
        return _BoxMOT(cls_name, ctx, **args)

    return build


_BOXMOT_RATE = {"ByteTrack", "BotSort"}
_BOXMOT_OPTIONAL_EMB = {"BotSort", "DeepOcSort"}

EXTERNAL: dict[str, External] = {
    "roboflow:sort": External("trackers", False, _roboflow("SORTTracker")),
    "roboflow:bytetrack": External("trackers", False, _roboflow("ByteTrackTracker")),
    "roboflow:ocsort": External("trackers", False, _roboflow("OCSORTTracker")),
    "roboflow:botsort": External("trackers", False, _roboflow("BoTSORTTracker", enable_cmc=False)),
    "boxmot:bytetrack": External("boxmot", False, _boxmot("ByteTrack")),
    "boxmot:botsort": External("boxmot", True, _boxmot("BotSort", use_cmc=False)),
    "boxmot:strongsort": External("boxmot", True, _boxmot("StrongSort"), needs_features=True),
    "boxmot:deepocsort": External("boxmot", True, _boxmot("DeepOcSort", cmc_off=True)),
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


def external_needs_features(name: str) -> bool:
    return EXTERNAL[name].needs_features


def make_external(name: str, ctx: SequenceContext) -> FrameTracker:
    """A fresh external tracker for one sequence."""
    check_external(name)
    if EXTERNAL[name].needs_features and not ctx.features:
        raise ConfigError(f"tracker {name!r} needs appearance features (not --embedder none)")
    return EXTERNAL[name].build(ctx)
