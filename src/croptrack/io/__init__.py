"""Data in and out: MOTChallenge files, frame sources, dataset converters."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from croptrack.io.convert import convert_named_class_gt
from croptrack.io.mot import (
    MotSequence,
    SeqInfo,
    blank_frame_size,
    check_frames,
    clip_boxes,
    find_duplicate_ids,
    frame_index,
    frames_without_images,
    load_sequence,
    read_det,
    read_features,
    read_gt,
    read_results,
    read_seqinfo,
    read_text,
    tlwh_to_xyxy,
    write_det,
    write_gt,
    write_results,
    write_seqinfo,
    xyxy_to_tlwh,
)
from croptrack.io.reannotated import Join, join_reannotated

__all__ = [
    "BlankFrames",
    "FrameSource",
    "Join",
    "MotSequence",
    "SeqInfo",
    "blank_frame_size",
    "check_frames",
    "clip_boxes",
    "convert_named_class_gt",
    "find_duplicate_ids",
    "frame_index",
    "frames_without_images",
    "join_reannotated",
    "load_sequence",
    "open_frames",
    "read_det",
    "read_features",
    "read_gt",
    "read_results",
    "read_seqinfo",
    "read_text",
    "tlwh_to_xyxy",
    "write_det",
    "write_gt",
    "write_results",
    "write_seqinfo",
    "xyxy_to_tlwh",
]

if TYPE_CHECKING:
    from croptrack.io.frames import BlankFrames, FrameSource, open_frames

# Frame sources need OpenCV: imported on first use, so that reading a det.txt does not load it.
_FRAMES = ("BlankFrames", "FrameSource", "open_frames")


def __getattr__(name: str) -> Any:
    if name in _FRAMES:
        return getattr(importlib.import_module("croptrack.io.frames"), name)
    raise AttributeError(f"module 'croptrack.io' has no attribute {name!r}")
